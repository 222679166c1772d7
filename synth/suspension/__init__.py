"""Wheel suspensions: hardpoint tables, their checks, metrics (camber, toe, kingpin...), the motion check and tuning."""
