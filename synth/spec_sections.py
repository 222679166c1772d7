"""Schemas of the spec sections that synthesis itself does not solve: ``[solver]``, ``[drive]``,
``[[body]]``, ``[[output]]``, ``[wheel]``, ``[validate]``, ``[analysis]``.

Each is checked when the spec loads (:func:`check_sections`), before anything is solved, so a typo
or an out-of-range count is one line and exit status 2 instead of a traceback after minutes of
work. The public ``*_options`` functions return the typed, defaulted options; callers use them
instead of reading ``model.meta`` (they re-check, so a model built in code gets the same errors).
Every key, type, default and bound is listed in ``docs/spec.md``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import SpecError
from .model import Model, check_name

SOLVER_KEYS = {"method", "max_iter", "step_fraction", "line_search_points", "cost_tol", "ftol",
               "xtol", "gtol", "tau", "continuation", "goal"}
METHODS = ("gn", "lm", "trf")
GOALS = ("exact", "least_squares")
#: Bounds of the integer solver options (a line search of 10^9 points allocates 7 GiB).
SOLVER_INT_BOUNDS = {"max_iter": 100_000, "line_search_points": 1000}
#: Crank drive range ends, degrees (ten turns each way).
MAX_CRANK_DEG = 3600.0
#: Coordinate drive range ends: at most this many times the mechanism's size.
MAX_RANGE_SIZES = 1000.0
VALIDATE_DEFAULTS: dict[str, float | int] = {
    "position_tol_rel": 1e-6, "angle_tol_deg": 1e-6, "agreement_tol_rel": 1e-6,
    "agreement_tol_deg": 1e-6, "agreement_tol_mm": 1e-6, "steps": 0, "margin_deg": 10.0}
#: Upper bounds of the [validate] tolerances: a tolerance above them makes every check pass.
VALIDATE_TOL_MAX = {"position_tol_rel": 1.0, "agreement_tol_rel": 1.0, "angle_tol_deg": 180.0,
                    "agreement_tol_deg": 180.0, "agreement_tol_mm": 1e6}
VALIDATE_KEYS = set(VALIDATE_DEFAULTS) | {"min_rod_clearance", "targets"}
MAX_STEPS = 100_000
#: Wheel quantities a [validate] target may name (validate.sweep curves with lengths in mm).
WHEEL_QUANTITIES = ("camber_deg", "toe_deg", "lateral_mm", "longitudinal_mm", "vertical_mm")
ANALYSIS_DEFAULTS: dict[str, Any] = {
    "reference": None, "start": "spec", "motion_check": False, "camber_target_deg": 0.0,
    "camber_tolerance_deg": 0.05, "lateral_tolerance": 0.0005, "min_rod_clearance": 0.005,
    "rod_length_ratio": [0.5, 2.0], "branch_tolerance": 1e-3, "sweep_step": 0.005,
    "poses": "unknowns"}
ANALYSIS_KEYS = set(ANALYSIS_DEFAULTS)
#: A motion sweep has at most this many stations (travel / sweep_step).
MAX_SWEEP_STATIONS = 100_000
BIG = 1e12  # largest magnitude of any number in a spec (as for coordinates)
NOT_READ = {
    "drive.steps": "is not read by natsynth; the sweep density is [validate] steps (or --steps)",
    "wheel.targets": "is not read by natsynth; wheel targets go in [validate] targets.point / "
                     "targets.bound",
}


# -- small checks ---------------------------------------------------------------------------------
def _keys(d: dict, allowed: set[str], where: str) -> None:
    for k in d:
        if k not in allowed:
            key = f"{where}.{k}"
            raise SpecError(key, NOT_READ.get(key, f"unknown field; allowed: {', '.join(sorted(allowed))}"))


def _table(v: Any, where: str) -> dict:
    if not isinstance(v, dict):
        raise SpecError(where, f"expected a table, got {type(v).__name__}")
    return v


def _num(v: Any, where: str, *, lo: float = -BIG, hi: float = BIG, lo_open: bool = False,
         integer: bool = False) -> Any:
    """A finite number in [lo, hi] (or (lo, hi] with ``lo_open``); a whole number if ``integer``."""
    ok = not isinstance(v, bool) and isinstance(v, int if integer else (int, float))
    if ok:
        try:
            x = float(v)
        except OverflowError:
            ok = False
        else:
            ok = math.isfinite(x) and (lo < x if lo_open else lo <= x) and x <= hi
    if not ok:
        what = "a whole number" if integer else "a finite number"
        if lo <= -BIG and hi >= BIG:
            rng = f"(|value| ≤ {BIG:g})"
        elif hi >= BIG:
            rng = f"{'>' if lo_open else '≥'} {lo:g}"
        else:
            rng = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise SpecError(where, f"expected {what} {rng}, got {v!r}")
    return int(v) if integer else float(v)


def _bool(v: Any, where: str) -> bool:
    if not isinstance(v, bool):
        raise SpecError(where, f"expected true or false, got {v!r}")
    return v


def _choice(v: Any, where: str, options: tuple[str, ...]) -> str:
    if v not in options:
        raise SpecError(where, f"expected {' or '.join(repr(o) for o in options)}, got {v!r}")
    return v


def _names(v: Any, where: str, model: Model, points_only: bool = True) -> list[str]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v:
        raise SpecError(where, f"expected point names, got {v!r}")
    for n in v:
        if not isinstance(n, str) or n not in model.entities:
            raise SpecError(where, f"unknown point {n!r}")
        if points_only and model.entities[n].vector:
            raise SpecError(where, f"{n!r} is a vector, expected a point")
    return v


def _name(v: Any, where: str, model: Model) -> str:
    """One point name (not a list)."""
    if not isinstance(v, str):
        raise SpecError(where, f"expected one point name, got {v!r}")
    return _names(v, where, model)[0]


def _pair(v: Any, where: str, lo: float = -BIG, hi: float = BIG, strict: bool = True) -> list[float]:
    if not isinstance(v, list) or len(v) != 2:
        raise SpecError(where, f"expected [low, high], got {v!r}")
    a, b = (_num(x, f"{where}[{i}]", lo=lo, hi=hi) for i, x in enumerate(v))
    if a > b or (strict and a == b):
        raise SpecError(where, f"expected [low, high] with low {'<' if strict else '≤'} high, got {v!r}")
    return [a, b]


def model_size(model: Model) -> float:
    """Size of the mechanism for bounds: the largest coordinate extent or magnitude of any numeric
    fixed, initial or prescribed point coordinate (at least 1e-9)."""
    rows = []
    for e in model.entities.values():
        if e.vector:
            continue
        if e.kind == "fixed":
            if all(not isinstance(v, str) for v in e.value or []):
                rows.append(np.asarray(e.value, float))
        else:
            rows.extend(np.asarray(c, float) for c in e.initial.values())
    if not rows:
        return 1.0
    p = np.array(rows)
    return max(float(np.ptp(p, axis=0).max()), float(np.abs(p).max()), 1e-9)


# -- [solver] -------------------------------------------------------------------------------------
def _solver(model: Model) -> dict[str, Any]:
    s = _table(model.meta.get("solver", {}), "solver")
    _keys(s, SOLVER_KEYS, "solver")
    out: dict[str, Any] = {}
    for k, v in s.items():
        where = f"solver.{k}"
        if k == "method":
            if v not in METHODS:
                raise SpecError(where, f"expected gn, lm or trf, got {v!r}")
            out[k] = v
        elif k == "goal":
            out[k] = _choice(v, where, GOALS)
        elif k == "continuation":
            out[k] = _bool(v, where)
        elif k in SOLVER_INT_BOUNDS:
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= SOLVER_INT_BOUNDS[k]:
                raise SpecError(where, f"expected a positive whole number ≤ {SOLVER_INT_BOUNDS[k]}, got {v!r}")
            out[k] = v
        else:
            try:
                out[k] = _num(v, where, lo=0.0)
            except SpecError:
                raise SpecError(where, f"expected a non-negative number, got {v!r}") from None
    return out


def solver_options(model: Model) -> dict[str, Any]:
    """The ``[solver]`` section as keyword arguments of :func:`synth.solve.solve` (without
    ``goal`` and ``continuation``: see :func:`solver_goal`, :func:`solver_continuation`)."""
    opts = _solver(model)
    opts.pop("continuation", None)
    opts.pop("goal", None)
    return opts


def solver_goal(model: Model) -> str:
    """``[solver] goal``: ``"exact"`` (default; every hard equation must hold) or
    ``"least_squares"`` (a compromise asked for on purpose)."""
    return _solver(model).get("goal", "exact")


def solver_continuation(model: Model) -> bool:
    """``[solver] continuation`` (default false)."""
    return _solver(model).get("continuation", False)


# -- [drive], [[body]], [[output]], [wheel] -------------------------------------------------------
def _check_bodies(model: Model) -> None:
    bodies = model.meta.get("body", [])
    if not isinstance(bodies, list):
        raise SpecError("body", "expected [[body]] entries")
    seen = set()
    for i, b in enumerate(bodies):
        where = f"body[{i}]"
        if not isinstance(b, dict) or "name" not in b or "points" not in b:
            raise SpecError(where, "needs 'name' and 'points'")
        _keys(b, {"name", "points", "vectors", "description"}, where)
        check_name(b["name"], f"{where}.name", "body name")
        if b["name"] in seen:
            raise SpecError(f"{where}.name", f"body {b['name']!r} is declared twice")
        seen.add(b["name"])
        pts = _names(b["points"], f"{where}.points", model)
        if len(pts) < 2:
            raise SpecError(f"{where}.points", "a body needs at least two points")
        if len(set(pts)) != len(pts):
            raise SpecError(f"{where}.points", "names a point twice")
        if "vectors" in b:
            for n in _names(b["vectors"], f"{where}.vectors", model, points_only=False):
                if not model.entities[n].vector:
                    raise SpecError(f"{where}.vectors", f"{n!r} is a point, expected a vector")


def _check_drive(model: Model) -> None:
    drive = model.meta.get("drive")
    if drive is None:
        return
    _table(drive, "drive")
    kind = drive.get("kind")
    if kind == "crank":
        _keys(drive, {"kind", "pivot", "point", "range_deg"}, "drive")
        for k in ("pivot", "point"):
            if k not in drive:
                raise SpecError(f"drive.{k}", "missing")
            _name(drive[k], f"drive.{k}", model)
        if model.dim != 2:
            raise SpecError("drive.kind", "a crank drive needs a planar mechanism")
        if model.entities[drive["pivot"]].kind != "fixed":
            raise SpecError("drive.pivot", f"{drive['pivot']!r} must be a fixed point")
        if drive["pivot"] == drive["point"]:
            raise SpecError("drive.point", "is the pivot: the crank has zero length")
        if "range_deg" in drive:
            _pair(drive["range_deg"], "drive.range_deg", -MAX_CRANK_DEG, MAX_CRANK_DEG)
    elif kind == "coordinate":
        _keys(drive, {"kind", "point", "axis", "range"}, "drive")
        if "point" not in drive:
            raise SpecError("drive.point", "missing")
        _name(drive["point"], "drive.point", model)
        if drive.get("axis") not in ("x", "y", "z")[:model.dim]:
            raise SpecError("drive.axis", f"expected an axis, got {drive.get('axis')!r}")
        if "range" in drive:
            lim = MAX_RANGE_SIZES * model_size(model)
            try:
                _pair(drive["range"], "drive.range", -lim, lim)
            except SpecError as e:
                raise SpecError(e.field, f"{e.problem} (the bound is {MAX_RANGE_SIZES:g} × the "
                                f"mechanism size {lim / MAX_RANGE_SIZES:g})") from None
    else:
        raise SpecError("drive.kind", f"expected 'crank' or 'coordinate', got {kind!r}")
    if model.entities[drive["point"]].kind == "fixed":
        raise SpecError("drive.point", f"{drive['point']!r} is a fixed point: it cannot be driven")


def _check_outputs(model: Model) -> None:
    outputs = model.meta.get("output", [])
    if not isinstance(outputs, list):
        raise SpecError("output", "expected [[output]] entries")
    names: set[str] = set()
    for i, o in enumerate(outputs):
        where = f"output[{i}]"
        if not isinstance(o, dict) or "name" not in o or "kind" not in o:
            raise SpecError(where, "needs 'name' and 'kind'")
        check_name(o["name"], f"{where}.name", "output name")
        if o["name"] in names:
            raise SpecError(f"{where}.name", f"output {o['name']!r} is declared twice")
        names.add(o["name"])
        if o["kind"] == "point":
            _keys(o, {"name", "kind", "point"}, where)
            _name(o.get("point"), f"{where}.point", model)
        elif o["kind"] == "angle":
            _keys(o, {"name", "kind", "segment", "target_deg", "tolerance_deg"}, where)
            seg = _names(o.get("segment"), f"{where}.segment", model)
            if len(seg) != 2:
                raise SpecError(f"{where}.segment", "expected [from, to]")
            if seg[0] == seg[1]:
                raise SpecError(f"{where}.segment", f"segment {seg!r} has zero length")
            # a target without a tolerance can never be checked, a tolerance without a target is
            # about nothing: both or neither
            for k, other in (("target_deg", "tolerance_deg"), ("tolerance_deg", "target_deg")):
                if k in o and other not in o:
                    raise SpecError(f"{where}.{other}", f"missing: '{k}' needs '{other}'")
            if "target_deg" in o:
                _num(o["target_deg"], f"{where}.target_deg", lo=-MAX_CRANK_DEG, hi=MAX_CRANK_DEG)
                _num(o["tolerance_deg"], f"{where}.tolerance_deg", lo=0.0, hi=180.0, lo_open=True)
        else:
            raise SpecError(f"{where}.kind", f"expected 'point' or 'angle', got {o['kind']!r}")


def _check_wheel(model: Model) -> None:
    wheel = model.meta.get("wheel")
    if wheel is None:
        return
    _table(wheel, "wheel")
    _keys(wheel, {"centre", "axis_point", "side", "radius", "width"}, "wheel")
    if model.dim != 3:
        raise SpecError("wheel", "a wheel needs a spatial mechanism (dim = 3)")
    for k in ("centre", "axis_point"):
        if k not in wheel:
            raise SpecError(f"wheel.{k}", "missing")
        _name(wheel[k], f"wheel.{k}", model)
    if wheel["centre"] == wheel["axis_point"]:
        raise SpecError("wheel.axis_point", "is the wheel centre: the axis has zero length")
    if wheel.get("side", "left") not in ("left", "right"):
        raise SpecError("wheel.side", f"expected 'left' or 'right', got {wheel['side']!r}")
    for k in ("radius", "width"):
        if k in wheel:
            _num(wheel[k], f"wheel.{k}", lo=0.0, lo_open=True)


# -- [validate] -----------------------------------------------------------------------------------
def _rods(model: Model) -> int:
    return sum(1 for b in model.meta.get("body", []) if len(b["points"]) == 2)


def _target(t: Any, where: str, bound: bool) -> dict[str, Any]:
    if not isinstance(t, dict):
        raise SpecError(where, "expected a table {quantity, travel_mm, value, tolerance}")
    need = ("quantity", "tolerance") if bound else ("quantity", "travel_mm", "value", "tolerance")
    _keys(t, {"quantity", "travel_mm", "value", "tolerance"}, where)
    for k in need:
        if k not in t:
            raise SpecError(f"{where}.{k}", "missing")
    out: dict[str, Any] = {"quantity": _choice(t["quantity"], f"{where}.quantity", WHEEL_QUANTITIES)}
    if bound:
        if "travel_mm" in t:
            out["travel_mm"] = _pair(t["travel_mm"], f"{where}.travel_mm", strict=False)
        out["value"] = _num(t.get("value", 0.0), f"{where}.value")
    else:
        out["travel_mm"] = _num(t["travel_mm"], f"{where}.travel_mm")
        out["value"] = _num(t["value"], f"{where}.value")
    out["tolerance"] = _num(t["tolerance"], f"{where}.tolerance", lo=0.0, lo_open=True)
    return out


def validate_options(model: Model) -> dict[str, Any]:
    """``[validate]``, typed and defaulted: ``position_tol_rel``, ``angle_tol_deg``,
    ``agreement_tol_rel``, ``agreement_tol_deg``, ``agreement_tol_mm`` (floats, default 1e-6),
    ``steps`` (int; 0 = the drive's default), ``margin_deg`` (10.0), ``min_rod_clearance``
    (float or None) and ``targets = {"point": [...], "bound": [...]}`` (each target a dict with
    ``quantity``, ``value``, ``tolerance`` and ``travel_mm``: a float for a point target; for a
    bound ``[lo, hi]``, absent = the whole sweep)."""
    v = _table(model.meta.get("validate", {}), "validate")
    _keys(v, VALIDATE_KEYS, "validate")
    out: dict[str, Any] = dict(VALIDATE_DEFAULTS)
    for k, hi in VALIDATE_TOL_MAX.items():
        if k in v:
            out[k] = _num(v[k], f"validate.{k}", lo=0.0, hi=hi, lo_open=True)
    if "steps" in v:
        out["steps"] = _num(v["steps"], "validate.steps", lo=2, hi=MAX_STEPS, integer=True)
    if "margin_deg" in v:
        out["margin_deg"] = _num(v["margin_deg"], "validate.margin_deg", lo=0.0, hi=360.0)
    out["min_rod_clearance"] = None
    if "min_rod_clearance" in v:
        out["min_rod_clearance"] = _num(v["min_rod_clearance"], "validate.min_rod_clearance", lo=0.0)
        # it is measured on the wheel sweep between two-point bodies: say so rather than skip it
        if "wheel" not in model.meta:
            raise SpecError("validate.min_rod_clearance", "is measured on the wheel sweep: needs [wheel]")
        if _rods(model) < 2:
            raise SpecError("validate.min_rod_clearance", "needs at least two rods ([[body]] with "
                            "two points) to measure between")
    targets = _table(v.get("targets", {}), "validate.targets")
    _keys(targets, {"point", "bound"}, "validate.targets")
    out["targets"] = {}
    for kind in ("point", "bound"):
        lst = targets.get(kind, [])
        if not isinstance(lst, list):
            raise SpecError(f"validate.targets.{kind}", "expected a list of tables")
        out["targets"][kind] = [_target(t, f"validate.targets.{kind}[{i}]", kind == "bound")
                                for i, t in enumerate(lst)]
    if (out["targets"]["point"] or out["targets"]["bound"]) and "wheel" not in model.meta:
        raise SpecError("validate.targets", "wheel targets are measured on the wheel curves: "
                        "needs [wheel]")
    return out


# -- [analysis] -----------------------------------------------------------------------------------
def analysis_options(model: Model) -> dict[str, Any]:
    """``[analysis]``, typed and defaulted (keys :data:`ANALYSIS_KEYS`, defaults
    :data:`ANALYSIS_DEFAULTS`; ``reference`` a precision-point name or None)."""
    a = _table(model.meta.get("analysis", {}), "analysis")
    _keys(a, ANALYSIS_KEYS, "analysis")
    out = dict(ANALYSIS_DEFAULTS)
    if "reference" in a:
        ref = a["reference"]
        if isinstance(ref, bool) or not isinstance(ref, (str, int)) or str(ref) not in model.precision_points:
            raise SpecError("analysis.reference", f"unknown precision point {ref!r}; known: "
                            f"{', '.join(model.precision_points[:10])}"
                            + (", ..." if len(model.precision_points) > 10 else ""))
        out["reference"] = str(ref)
    if "start" in a:
        out["start"] = _choice(a["start"], "analysis.start", ("spec", "kinematic"))
    if "poses" in a:
        out["poses"] = _choice(a["poses"], "analysis.poses", ("unknowns", "analysis"))
    if "motion_check" in a:
        out["motion_check"] = _bool(a["motion_check"], "analysis.motion_check")
    if "camber_target_deg" in a:
        out["camber_target_deg"] = _num(a["camber_target_deg"], "analysis.camber_target_deg", lo=-90, hi=90)
    if "camber_tolerance_deg" in a:
        out["camber_tolerance_deg"] = _num(a["camber_tolerance_deg"], "analysis.camber_tolerance_deg",
                                           lo=0.0, hi=180.0, lo_open=True)
    for k in ("lateral_tolerance", "branch_tolerance"):
        if k in a:
            out[k] = _num(a[k], f"analysis.{k}", lo=0.0, lo_open=True)
    if "min_rod_clearance" in a:
        out["min_rod_clearance"] = _num(a["min_rod_clearance"], "analysis.min_rod_clearance", lo=0.0)
    if "rod_length_ratio" in a:
        lo, hi = _pair(a["rod_length_ratio"], "analysis.rod_length_ratio", lo=0.0, strict=False)
        if lo <= 0:
            raise SpecError("analysis.rod_length_ratio", f"expected 0 < low ≤ high, got {a['rod_length_ratio']!r}")
        out["rod_length_ratio"] = [lo, hi]
    if "sweep_step" in a:
        step = _num(a["sweep_step"], "analysis.sweep_step", lo=0.0, lo_open=True)
        drive = model.meta.get("drive") or {}
        span = max(model_size(model), float(np.ptp(drive["range"])) if "range" in drive else 0.0)
        if span / step > MAX_SWEEP_STATIONS:
            raise SpecError("analysis.sweep_step", f"{step:g} makes more than {MAX_SWEEP_STATIONS} sweep "
                            f"stations over {span:g}; at least {span / MAX_SWEEP_STATIONS:g}")
        out["sweep_step"] = step
    return out


def _check_motion_strategy(model: Model, analysis: dict[str, Any]) -> None:
    """The motion strategy sweeps the wheel travel: its switches need a coordinate drive and a wheel."""
    switches = [("analysis.start", analysis["start"] == "kinematic"),
                ("analysis.motion_check", analysis["motion_check"]),
                ("analysis.poses", analysis["poses"] == "analysis"),
                ("solver.continuation", solver_continuation(model))]
    for where, on in switches:
        if on:
            if (model.meta.get("drive") or {}).get("kind") != "coordinate":
                raise SpecError(where, "switches on the motion strategy, which needs a 'coordinate' "
                                "[drive] (the wheel-centre height)")
            if "wheel" not in model.meta:
                raise SpecError(where, "switches on the motion strategy, which needs a [wheel] "
                                "(centre, axis_point)")


def check_sections(model: Model) -> None:
    """Check every non-solving section of ``model.meta``; raises SpecError (no file name)."""
    _solver(model)
    _check_bodies(model)
    _check_drive(model)
    _check_outputs(model)
    _check_wheel(model)
    validate_options(model)
    _check_motion_strategy(model, analysis_options(model))
