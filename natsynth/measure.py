"""Solver-side measurements from natural coordinates: the same quantities ``validate`` reads from
MuJoCo, computed here from synth's kinematic analysis so the two can be compared.

Conventions (ISO 8855: x forward, y left, z up). Spin axis a = centre − axis point (outboard).
Camber = atan2(−a_z, |a_xy|), positive when the wheel top leans outboard (either side).
Toe = atan2(a_x, s·a_y) with s = +1 for a left wheel, −1 for a right one: positive is toe-in.
Lateral / longitudinal / vertical = wheel-centre Δy / Δx / Δz from the reference configuration.
"""

from __future__ import annotations

import numpy as np


def xyz(coords: list[dict[str, list[float]]], name: str) -> np.ndarray:
    """Path of entity ``name`` as ``(K, 3)`` (planar mechanisms lie in z = 0)."""
    p = np.array([c[name] for c in coords], float)
    if p.shape[1] == 2:
        p = np.hstack([p, np.zeros((p.shape[0], 1))])
    return p


def segment_angle_deg(coords: list[dict[str, list[float]]], frm: str, to: str) -> np.ndarray:
    """Planar angle of ``to − from`` from +x, degrees, unwrapped along the sweep, shape ``(K,)``."""
    d = xyz(coords, to) - xyz(coords, frm)
    return np.degrees(np.unwrap(np.arctan2(d[:, 1], d[:, 0])))


def wheel_curves(coords: list[dict[str, list[float]]], centre: str, axis_point: str, side: str,
                 reference: int, length_to_mm: float = 1000.0) -> dict[str, np.ndarray]:
    """Camber, toe (deg) and wheel-centre displacements (mm) along a sweep, each ``(K,)``."""
    c = xyz(coords, centre)
    a = c - xyz(coords, axis_point)
    s = 1.0 if side == "left" else -1.0
    camber = np.degrees(np.arctan2(-a[:, 2], np.hypot(a[:, 0], a[:, 1])))
    toe = np.degrees(np.arctan2(a[:, 0], s * a[:, 1]))
    d = (c - c[reference]) * length_to_mm
    return {"camber_deg": camber, "toe_deg": toe, "lateral_mm": d[:, 1],
            "longitudinal_mm": d[:, 0], "vertical_mm": d[:, 2]}
