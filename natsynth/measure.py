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
                 reference: np.ndarray, length_to_mm: float = 1000.0) -> dict[str, np.ndarray]:
    """Camber, toe (deg) and wheel-centre displacements (mm) from the ``reference`` centre
    position (length unit, ``(3,)``) along a sweep, each ``(K,)``."""
    c = xyz(coords, centre)
    a = c - xyz(coords, axis_point)
    s = 1.0 if side == "left" else -1.0
    camber = np.degrees(np.arctan2(-a[:, 2], np.hypot(a[:, 0], a[:, 1])))
    toe = np.degrees(np.arctan2(a[:, 0], s * a[:, 1]))
    ref = np.pad(np.asarray(reference, float), (0, 3 - len(reference)))
    d = (c - ref[None, :]) * length_to_mm
    return {"camber_deg": camber, "toe_deg": toe, "lateral_mm": d[:, 1],
            "longitudinal_mm": d[:, 0], "vertical_mm": d[:, 2]}


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Closest distance between segments p0-p1 and q0-q1, row-wise over ``(K, 3)`` arrays."""
    u, v, w = p1 - p0, q1 - q0, p0 - q0
    a, b, c = (u * u).sum(1), (u * v).sum(1), (v * v).sum(1)
    d, e = (u * w).sum(1), (v * w).sum(1)
    den = np.maximum(a * c - b * b, 1e-300)
    s = np.clip((b * e - c * d) / den, 0.0, 1.0)
    t = np.clip((b * s + e) / np.maximum(c, 1e-300), 0.0, 1.0)
    s = np.clip((b * t - d) / np.maximum(a, 1e-300), 0.0, 1.0)
    return np.linalg.norm(w + s[:, None] * u - t[:, None] * v, axis=1)
