"""Atlas checks of one real design: branch / circuit / order defects, Grashof type, transmission
angle (four-bars: the drive's crank A-1, a coupler body holding 1 and 2, a rocker 2-B)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..analysis.linkage import grashof as grashof_type
from ..core.model import Model


def fourbar_points(model: Model) -> tuple[str, str, str, str] | None:
    """(A, 1, 2, B) of a planar four-bar: A-1 the driven crank, 2 on the coupler with 1, B the
    fixed pivot of a body holding 2; None for other mechanisms."""
    drive = model.meta.get("drive") or {}
    if model.dim != 2 or drive.get("kind") != "crank":
        return None
    a, p1 = drive["pivot"], drive["point"]
    bodies = [list(b.get("points", [])) for b in model.meta.get("body", [])]
    ents = model.entities
    for body in bodies:
        if p1 not in body:
            continue
        for p2 in body:
            if p2 == p1 or ents.get(p2) is None or ents[p2].kind != "moving":
                continue
            for other in bodies:
                if p2 in other and p1 not in other:
                    fixed = [q for q in other if ents.get(q) is not None and ents[q].kind == "fixed" and q != a]
                    if fixed:
                        return a, p1, p2, fixed[0]
    return None


def grashof(model: Model, pose: dict[str, list[float]]) -> str | None:
    """Grashof type from the link lengths (s + l vs p + q) and which link is shortest."""
    fb = fourbar_points(model)
    if fb is None:
        return None
    a, p1, p2, b = (np.asarray(pose[n], float) for n in fb)
    return grashof_type({"ground": float(np.linalg.norm(b - a)), "input": float(np.linalg.norm(p1 - a)),
                         "coupler": float(np.linalg.norm(p2 - p1)), "output": float(np.linalg.norm(p2 - b))})


def transmission_angle_deg(model: Model, coordinates: dict[str, dict[str, list[float]]]) -> float | None:
    """Worst transmission angle over the precision points: min over i of min(μᵢ, 180° − μᵢ),
    μ the angle at 2 between the coupler 2→1 and the rocker 2→B."""
    fb = fourbar_points(model)
    if fb is None:
        return None
    worst = 90.0
    for pose in coordinates.values():
        _, p1, p2, b = (np.asarray(pose[n], float) for n in fb)
        u, v = p1 - p2, b - p2
        c = float(u @ v / max(np.linalg.norm(u) * np.linalg.norm(v), 1e-300))
        mu = math.degrees(math.acos(max(-1.0, min(1.0, c))))
        worst = min(worst, mu, 180.0 - mu)
    return worst


def atlas_flags(model: Model, design: dict[str, float],
                coordinates: dict[str, dict[str, list[float]]]) -> dict[str, Any]:
    """Defects from :func:`synth.analysis.branches.branch_report` (when the spec has a drive), Grashof
    type and worst transmission angle."""
    out: dict[str, Any] = {"defects": None, "defect_free": None,
                           "grashof": grashof(model, coordinates[model.precision_points[0]]),
                           "transmission_min_deg": transmission_angle_deg(model, coordinates)}
    drive = model.meta.get("drive")
    if drive:
        from ..analysis.branches import branch_report
        from ..analysis.kinematics import Drive

        try:
            rep = branch_report(model.with_design(design), design, coordinates, Drive.from_meta(drive))
            out["defects"] = list(rep["defects"])
            out["defect_free"] = bool(rep["ok"])
        except (np.linalg.LinAlgError, ValueError, RuntimeError, FloatingPointError) as e:
            out["defects"] = [f"not traced: {type(e).__name__}"]
    return out
