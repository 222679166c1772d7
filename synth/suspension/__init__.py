"""Wheel suspensions: hardpoint tables, their checks, metrics (camber, toe, kingpin...), axles (two corners,
springs, anti-roll bar), the motion check, tuning and table sensitivities."""
