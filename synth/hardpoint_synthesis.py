"""Hardpoint synthesis: move chosen hardpoints (bounded, in mm around the baseline) so that metric
curves over wheel travel meet their targets, with the smallest change.

Every evaluation sweeps the candidate design continuously from its design position (the poses lie on
the design's own motion: the motion strategy's principle, so no pose can sit on another assembly
mode), measures the target metrics with :mod:`synth.metrics` and returns weighted residuals; a
minimum-change term (weight per mm) keeps the moves small. Solved by scipy's bounded least squares
(trust-region reflective). A file (examples/suspensions/double_wishbone_bump_steer.toml)::

    hardpoints = "double_wishbone.toml"          # relative to this file
    [[variable]]  point = "trackrod_inboard", axes = "xyz", bound_mm = 40
    [[target]]    metric = "toe_deg", travel_mm = [-80, 80], steps = 17, value = 0.0,
                  tolerance = 0.02, weight = 1.0
    [minimum_change]  weight = 1e-3              # residual per mm of move
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from .errors import SpecError
from .hardpoints import Hardpoints, load_hardpoints
from .metrics import TravelNotReached, solver_curves

MM = 1000.0


@dataclass
class HardpointTask:
    base: Hardpoints
    variables: list[tuple[str, int, float]]       # (point, axis index, bound m)
    targets: list[dict[str, Any]]                 # metric, travel (m array), value, tolerance, weight
    change_weight: float                          # per mm


def load_task(path: str | Path) -> HardpointTask:
    path = Path(path)
    with open(path, "rb") as f:
        doc = tomllib.load(f)
    try:
        if "hardpoints" not in doc:
            raise SpecError("hardpoints", "missing: the hardpoint file to start from")
        base = load_hardpoints(path.parent / str(doc["hardpoints"]))
        var = []
        for i, v in enumerate(doc.get("variable", [])):
            if v.get("point") not in base.points:
                raise SpecError(f"variable[{i}].point", f"unknown hardpoint {v.get('point')!r}")
            for ax in str(v.get("axes", "xyz")):
                if ax not in "xyz":
                    raise SpecError(f"variable[{i}].axes", f"expected letters of xyz, got {v.get('axes')!r}")
                var.append((v["point"], "xyz".index(ax), float(v.get("bound_mm", 20.0)) / MM))
        if not var:
            raise SpecError("variable", "no design variables")
        tg = []
        for t in doc.get("target", []):
            lo, hi = t.get("travel_mm", [-80, 80])
            tg.append({"metric": str(t["metric"]), "travel": np.linspace(lo, hi, int(t.get("steps", 17))) / MM,
                       "value": float(t.get("value", 0.0)), "tolerance": float(t.get("tolerance", 0.0)),
                       "weight": float(t.get("weight", 1.0))})
        if not tg:
            raise SpecError("target", "no targets")
        cw = float(doc.get("minimum_change", {}).get("weight", 0.0))
    except SpecError as e:
        raise e.in_file(str(path)) from None
    except (KeyError, TypeError, ValueError) as e:
        raise SpecError("file", f"malformed task: {e}", str(path)) from None
    return HardpointTask(base, var, tg, cw)


def moved(task: HardpointTask, x: np.ndarray) -> Hardpoints:
    moves: dict[str, np.ndarray] = {}
    for (p, i, _), dx in zip(task.variables, x):
        moves.setdefault(p, np.zeros(3))[i] += dx
    return task.base.moved(moves)


def _angle_curve(h: Hardpoints, travel: np.ndarray, metric: str) -> np.ndarray:
    """Toe or camber only (no velocity stations): one continuous sweep."""
    from .hardpoints import AXIS_POINT, CENTRE
    from .metrics import _sweep
    from .wheel import wheel_angles

    c = _sweep(h, np.asarray(travel, float))
    cam, toe = wheel_angles(c[CENTRE], c[AXIS_POINT], h.side)
    return np.degrees(toe if metric == "toe_deg" else cam)


def residuals(task: HardpointTask, x: np.ndarray) -> np.ndarray:
    h = moved(task, x)
    out = []
    for t in task.targets:
        try:
            c = _angle_curve(h, t["travel"], t["metric"]) if t["metric"] in ("toe_deg", "camber_deg") \
                else solver_curves(h, t["travel"])[t["metric"]]
        except (TravelNotReached, ValueError):
            c = np.full(len(t["travel"]), 1e3)     # a candidate whose motion does not reach the travel
        out.append(t["weight"] * (c - t["value"]))
    out.append(task.change_weight * np.asarray(x) * MM)
    return np.concatenate(out)


def solve(task: HardpointTask) -> dict[str, Any]:
    """Bounded least squares from the baseline; the moves (mm) and the target curves before/after."""
    from scipy.optimize import least_squares

    b = np.array([v[2] for v in task.variables])
    r = least_squares(lambda x: residuals(task, x), np.zeros(len(b)), bounds=(-b, b), method="trf",
                      x_scale=b, diff_step=1e-6, xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
    moves = {f"{p}.{'xyz'[i]}": float(dx * MM) for (p, i, _), dx in zip(task.variables, r.x)}
    return {"x": r.x, "moves_mm": moves, "nfev": int(r.nfev), "cost": float(r.cost), "status": r.message,
            "hardpoints": moved(task, r.x)}
