"""Wheel measures from natural coordinates — the one solver-side definition.

Camber, toe and wheel-centre displacement (ISO 8855: x forward, y left, z up), and the closest
approach of two rods. Every function takes arrays of shape ``(..., 3)`` (or ``(..., 2)`` for
planar points, padded with z = 0) and is vectorised over configurations. ``validate`` measures
the same quantities from MuJoCo's state with its own code (``validate.geometry``): it never imports
synth, so the two stay independent witnesses of each other.

Spin axis a = centre − axis point (outboard). Camber = atan2(−a_z, |a_xy|), positive when the top
of the wheel leans outboard (either side). Toe = atan2(a_x, s·a_y), s = +1 on a left wheel and −1
on a right one: positive is toe-in. Lateral / longitudinal / vertical = wheel-centre Δy / Δx / Δz
from a reference configuration.
"""

from __future__ import annotations

import numpy as np

SIDES = ("left", "right")


def as_xyz(points: np.ndarray) -> np.ndarray:
    """``(..., 2)`` or ``(..., 3)`` → ``(..., 3)`` (planar points lie in z = 0)."""
    p = np.asarray(points, float)
    if p.shape[-1] == 2:
        p = np.concatenate([p, np.zeros(p.shape[:-1] + (1,))], axis=-1)
    return p


def wheel_angles(centre: np.ndarray, axis_point: np.ndarray,
                 side: str = "left") -> tuple[np.ndarray, np.ndarray]:
    """Camber and toe (rad) from the wheel centre and an inboard point of the spin axis."""
    if side not in SIDES:
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    a = as_xyz(centre) - as_xyz(axis_point)
    camber = np.arctan2(-a[..., 2], np.hypot(a[..., 0], a[..., 1]))
    toe = np.arctan2(a[..., 0], (1.0 if side == "left" else -1.0) * a[..., 1])
    return camber, toe


def wheel_curves(centre: np.ndarray, axis_point: np.ndarray, side: str, reference: np.ndarray,
                 length_to_mm: float = 1000.0) -> dict[str, np.ndarray]:
    """Camber, toe (deg) and wheel-centre displacements (mm) from the ``reference`` centre
    position (model length unit) along a sweep: ``centre``, ``axis_point`` ``(K, 3)`` → ``(K,)``
    each. ``length_to_mm`` converts the model's length unit to mm (1000 for metres)."""
    camber, toe = wheel_angles(centre, axis_point, side)
    d = (as_xyz(centre) - as_xyz(reference)) * length_to_mm
    return {"camber_deg": np.degrees(camber), "toe_deg": np.degrees(toe), "lateral_mm": d[..., 1],
            "longitudinal_mm": d[..., 0], "vertical_mm": d[..., 2]}


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray,
                     q1: np.ndarray) -> np.ndarray:
    """Shortest distance between segments p0-p1 and q0-q1 (arrays ``(..., 3)``, broadcast).

    Closest points by the clamped parametric solution (Ericson, Real-Time Collision Detection,
    §5.1.9), vectorised; segments are assumed to have non-zero length (rods do).
    """
    p0, p1, q0, q1 = (as_xyz(v) for v in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    b = np.einsum("...i,...i->...", d1, d2)
    c = np.einsum("...i,...i->...", d1, r)
    f = np.einsum("...i,...i->...", d2, r)
    den = a * e - b * b
    # parallel segments (den = 0): any s works; take s = 0 and let the clamps below fix t
    s = np.where(den > 1e-14 * a * e, np.clip((b * f - c * e) / np.where(den > 0, den, 1.0), 0, 1),
                 0.0)
    t = (b * s + f) / e
    s = np.where(t < 0, np.clip(-c / a, 0, 1), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = np.clip(t, 0, 1)
    d = (p0 + s[..., None] * d1) - (q0 + t[..., None] * d2)
    return np.sqrt(np.einsum("...i,...i->...", d, d))
