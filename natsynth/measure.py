"""Solver-side measurements along a sweep (lists of coordinate dicts), for comparison with what
``validate`` reads from MuJoCo. The wheel measures themselves are defined once, in
:mod:`synth.suspension.wheel`; this module only turns a sweep into arrays."""

from __future__ import annotations

import numpy as np

from natsynth.synth.suspension.wheel import as_xyz, segment_distance
from natsynth.synth.suspension.wheel import wheel_curves as _wheel_curves

__all__ = ["output_angle_deg", "segment_distance", "wheel_curves", "xyz"]


def xyz(coords: list[dict[str, list[float]]], name: str) -> np.ndarray:
    """Path of entity ``name`` as ``(K, 3)`` (planar mechanisms lie in z = 0)."""
    return as_xyz(np.array([c[name] for c in coords], float))


def output_angle_deg(o: dict, frm: np.ndarray, to: np.ndarray) -> np.ndarray:
    """An ``[[output]]`` angle along a sweep from the positions ``(K, 3)`` of its segment's ends:
    planar from +x, or about its joint's fixed axis from its reference (a spatial revolute)."""
    from natsynth.validate.geometry import axis_angle_deg, planar_angle_deg

    if "axis" in o:
        return axis_angle_deg(frm, to, np.asarray(o["axis"]), np.asarray(o["reference"]))
    return planar_angle_deg(frm, to)


def wheel_curves(coords: list[dict[str, list[float]]], centre: str, axis_point: str, side: str,
                 reference: np.ndarray, length_to_mm: float = 1000.0) -> dict[str, np.ndarray]:
    """:func:`synth.suspension.wheel.wheel_curves` along a solver sweep, each ``(K,)``."""
    return _wheel_curves(xyz(coords, centre), xyz(coords, axis_point), side, reference, length_to_mm)
