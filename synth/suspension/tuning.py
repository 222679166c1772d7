"""Hardpoint synthesis: move chosen hardpoints (bounded, in mm around the baseline) so that metric
curves over wheel travel meet their targets, with the smallest change.

Every evaluation sweeps the candidate design continuously from its design position (the poses lie on
the design's own motion: the motion strategy's principle, so no pose can sit on another assembly
mode), measures the target metrics with :mod:`synth.suspension.metrics` and returns weighted residuals; a
minimum-change term (weight per mm) keeps the moves small. Two routes: :func:`solve`, scipy's
bounded least squares (trust-region reflective, finite differences over whole sweeps; any metric),
and :func:`solve_motion`, the same task as a natural-coordinate synthesis by the motion strategy
(:mod:`synth.strategies.motion`: poses by kinematic analysis at every station,
implicit derivatives; toe 0 and camber targets, architectures whose pose equations are square —
not yet the MacPherson, whose strut ``collinear`` has a redundant row). A file (every key:
docs/hardpoints.md, checked by :func:`synth.suspension.schema.check_task`;
examples/suspensions/double_wishbone_bump_steer.toml)::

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

from ..core.errors import SpecError
from ..spec.files import read_toml
from .hardpoints import CENTRE, Hardpoints, load_hardpoints
from .metrics import TravelNotReached, solver_curves
from .schema import (
    DEFAULT_BOUND_MM,
    DEFAULT_TARGET_STEPS,
    DEFAULT_TRAVEL_MM,
    available_metrics,
    check_task,
)

MM = 1000.0


@dataclass
class HardpointTask:
    base: Hardpoints
    variables: list[tuple[str, int, float]]       # (point, axis index, bound m)
    targets: list[dict[str, Any]]                 # metric, travel (m array), value, tolerance, weight
    change_weight: float                          # per mm


def load_task(path: str | Path) -> HardpointTask:
    """Read and check a tune task (:func:`synth.suspension.schema.check_task`, then its points and
    metrics against the hardpoint file it names); SpecError names the file and the field."""
    path = Path(path)
    doc = read_toml(path)
    try:
        t = check_task(doc)
    except SpecError as e:
        raise e.in_file(str(path)) from None
    base = load_hardpoints(path.parent / t["hardpoints"])   # its own errors name the hardpoint file
    try:
        return HardpointTask(base, _variables(t["variable"], base), _targets(t["target"], base),
                             t["change_weight"])
    except SpecError as e:
        raise e.in_file(str(path)) from None


def _variables(entries: list[dict[str, Any]], base: Hardpoints) -> list[tuple[str, int, float]]:
    movable = base.chassis_points + [p for p in base.upright_points if p != CENTRE]
    out, seen = [], {}
    for i, v in enumerate(entries):
        if v["point"] not in movable:
            raise SpecError(f"variable[{i}].point", f"not a movable point of this {base.architecture}: "
                            f"{v['point']!r} (one of {', '.join(movable)})")
        for ax in v.get("axes", "xyz"):
            key = (v["point"], ax)
            if key in seen:
                raise SpecError(f"variable[{i}].axes", f"{v['point']}.{ax} is already a variable "
                                f"(variable[{seen[key]}])")
            seen[key] = i
            out.append((v["point"], "xyz".index(ax), v.get("bound_mm", DEFAULT_BOUND_MM) / MM))
    return out


def _targets(entries: list[dict[str, Any]], base: Hardpoints) -> list[dict[str, Any]]:
    known = available_metrics(base)
    out = []
    for i, t in enumerate(entries):
        if t["metric"] not in known:
            raise SpecError(f"target[{i}].metric", f"unknown metric {t['metric']!r} for this corner; "
                            f"one of {', '.join(known)}")
        lo, hi = t.get("travel_mm", DEFAULT_TRAVEL_MM)
        out.append({"metric": t["metric"], "travel": np.linspace(lo, hi, t.get("steps", DEFAULT_TARGET_STEPS)) / MM,
                    "value": t.get("value", 0.0), "tolerance": t.get("tolerance", 0.0),
                    "weight": t.get("weight", 1.0)})
    return out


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


# ---------------------------------------------------------------------------------------------
# the motion strategy: the same task as a natural-coordinate synthesis (synth.solvers.front, method "motion")
# ---------------------------------------------------------------------------------------------
#: metrics the motion model writes as exact rows on the upright's unit spin vector s (wheel_angles:
#: toe = atan2(s_x, ±s_y), camber = atan2(-s_z, |s_xy|)): toe 0 is s_x = 0, camber c is s_z = -sin c
MOTION_METRICS = ("toe_deg", "camber_deg")
PIN_WEIGHT = 1e3  # per m of the design position rows: 1 um of miss weighs like 0.001 deg of a target
RTOL = 1e-8  # Gauss-Newton stops when PhiTPhi falls by less than this (relative): the pins converge slowly


def motion_refusal(task: HardpointTask) -> str | None:
    """Why the task cannot go through the motion strategy (one line), or None if it can."""
    for i, t in enumerate(task.targets):
        if t["metric"] not in MOTION_METRICS or (t["metric"] == "toe_deg" and t["value"] != 0.0):
            return (f"target[{i}]: the motion strategy takes toe_deg (value 0) and camber_deg targets, "
                    f"not {t['metric']} = {t['value']:g}")
    return None


def motion_model(task: HardpointTask):
    """The task as a :class:`synth.core.model.Model` for the motion strategy (metres).

    Precision points: ``design`` (the reference, travel 0) and one per target station. Design
    variables: each chosen hardpoint coordinate (a chassis point's fixed coordinate, or an upright
    point's offset in the upright frame, which is the vehicle frame at design), bounded; the length
    of every rod with a moved end (free: the design position rows fix it). Rows: the upright pinned
    at design (wheel centre, frame = vehicle axes), the targets on the spin vector at their
    stations (weight per degree), minimum change on the moves (weight per mm).
    """
    from ..spec.load import model_from_dict
    from .hardpoints import AXIS_POINT, CENTRE, model_dict

    h = task.base
    doc = model_dict(h)
    des, pts, cons = doc["design"], doc["points"], doc["constraint"]
    stations = sorted({round(float(s), 12) for t in task.targets for s in t["travel"]} - {0.0})
    names = {s: f"s{k}" for k, s in enumerate(stations)}
    pps = ["design", *names.values()]
    doc["mechanism"]["precision_points"] = pps
    moved, change = set(), []
    for p, i, bound in task.variables:
        ax = "xyz"[i]
        if p in h.chassis_points:
            name = f"hp_{p}_{ax}"
            base = float(h.points[p][i])
            coords = pts[p]["fixed"]
            coords[i] = name
        else:
            name = f"{p}_{ax}"
            base = float(des[name]["value"])
        des[name] = {"value": base, "lower": base - bound, "upper": base + bound}
        moved.add(p)
        change.append(name)
    for rod, c, u in h.rods:
        if {c, u} & moved:
            L = des[f"L_{rod}"]["value"]
            des[f"L_{rod}"] = {"value": L, "lower": 0.5 * L, "upper": 2.0 * L}
    s = h.points[CENTRE] - h.points[AXIS_POINT]
    s = s / np.linalg.norm(s)
    doc["vectors"]["spin"] = {"initial": [float(x) for x in s]}
    for k, v in zip(("kx", "ky", "kz"), s):  # s = s_x kx + s_y ky + s_z kz: rigid in the upright
        cons.append({"kind": "dot", "label": f"spin_{k}", "a": "spin", "b": k, "value": float(v)})
    wc = [float(x) for x in h.points[CENTRE]]
    cons += [
        {"kind": "position", "label": "travel", "point": CENTRE, "components": ["z"],
         "target": {names[st]: [wc[2] + st] for st in stations}, "at": list(names.values())},
        {"kind": "position", "label": "design_centre", "point": CENTRE, "target": wc, "at": ["design"],
         "weight": PIN_WEIGHT},
        {"kind": "position", "label": "design_frame_ky", "point": "ky", "components": ["x", "z"],
         "target": [0.0, 0.0], "at": ["design"], "weight": PIN_WEIGHT},
        {"kind": "position", "label": "design_frame_kx", "point": "kx", "components": ["z"], "target": [0.0],
         "at": ["design"], "weight": PIN_WEIGHT}]
    for j, t in enumerate(task.targets):
        comp = "x" if t["metric"] == "toe_deg" else "z"
        value = 0.0 if comp == "x" else -np.sin(np.radians(t["value"]))
        at = [names[round(float(st), 12)] if round(float(st), 12) else "design" for st in t["travel"]]
        # s_x, s_z are sines of the angles: x 180/pi weighs a row like the degrees of the trf route
        cons.append({"kind": "position", "label": f"target_{j}_{t['metric']}", "point": "spin", "components": [comp],
                     "target": {pp: [value] for pp in at}, "at": at, "weight": t["weight"] * 180.0 / np.pi})
    for name in change:
        cons.append({"kind": "anchor", "label": f"keep_{name}", "design": name, "weight": task.change_weight * MM})
    doc["solver"] = {"method": "motion", "goal": "least_squares"}
    doc["analysis"] = {"reference": "design", "poses": "analysis", "start": "kinematic"}
    return model_from_dict(doc), change


def solve_motion(task: HardpointTask) -> dict[str, Any]:
    """The task solved by the motion strategy (:func:`synth.strategies.motion.synthesize_on_motion`):
    the poses at every station are kinematic analyses of each candidate design (its own motion),
    Gauss-Newton on the design variables with the implicit derivative of the poses. Same result
    dictionary as :func:`solve` (``iterations`` of Gauss-Newton instead of ``nfev``), plus ``method`` and
    ``pin_residual_mm`` (how far the solved rod
    lengths are from the moved hardpoints: the design position is met when this is ~0)."""
    from ..strategies.motion import synthesize_on_motion
    from .hardpoints import build_model
    from .motion_check import motion_check

    why = motion_refusal(task)
    if why is not None:
        raise SpecError("--method motion", why)
    model, change = motion_model(task)
    res = synthesize_on_motion(model, motion_check=motion_check, rtol=RTOL)
    x = np.array([res.design[n] - model.design[n].value for n in change])
    h = moved(task, x)
    built = build_model(h)
    pin = max(abs(res.design[n] - built.design[n].value) for n in res.design if n.startswith("L_"))
    moves = {f"{p}.{'xyz'[i]}": float(dx * MM) for (p, i, _), dx in zip(task.variables, x)}
    return {"x": x, "moves_mm": moves, "iterations": int(res.iterations), "cost": float(res.objective_final),
            "status": f"motion strategy: {res.status_name} ({res.message})", "hardpoints": h,
            "method": "motion", "pin_residual_mm": float(pin * MM)}
