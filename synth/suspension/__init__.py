"""Wheel suspensions: hardpoint tables, their checks, metrics (camber, toe...), motion check, tuning, sensitivities."""
