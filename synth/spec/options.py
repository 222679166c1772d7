"""Typed, defaulted options of ``[solver]``, ``[validate]`` and ``[analysis]``.

Callers use these instead of reading ``model.meta``; each re-checks its section, so a model built
in code gets the same one-line errors as a spec file. Keys, defaults and bounds: ``docs/spec.md``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.errors import SpecError
from ..core.model import Model
from .checks import as_table, boolean, check_keys, choice, model_size, number, pair

SOLVER_KEYS = {"method", "max_iter", "step_fraction", "line_search_points", "cost_tol", "ftol",
               "xtol", "gtol", "tau", "continuation", "goal"}
METHODS = ("gn", "lm", "trf", "motion")
GOALS = ("exact", "least_squares")
#: Bounds of the integer solver options (a line search of 10^9 points allocates 7 GiB).
SOLVER_INT_BOUNDS = {"max_iter": 100_000, "line_search_points": 1000}
#: Crank drive range ends, degrees (ten turns each way).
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


# -- [solver] -------------------------------------------------------------------------------------
def check_solver(model: Model) -> dict[str, Any]:
    """``[solver]`` checked and typed (every key it has, nothing defaulted)."""
    s = as_table(model.meta.get("solver", {}), "solver")
    check_keys(s, SOLVER_KEYS, "solver")
    return solver_values(s, "solver.")


def solver_values(s: dict[str, Any], prefix: str) -> dict[str, Any]:
    """The values of solver options ``s`` checked and typed; errors name ``prefix + key``
    (``solver.max_iter`` in a spec, ``synthesize.max_iter`` in the Python API)."""
    out: dict[str, Any] = {}
    for k, v in s.items():
        where = f"{prefix}{k}"
        if k == "method":
            if v not in METHODS:
                raise SpecError(where, f"expected gn, lm, trf or motion, got {v!r}")
            out[k] = v
        elif k == "goal":
            out[k] = choice(v, where, GOALS)
        elif k == "continuation":
            out[k] = boolean(v, where)
        elif k in SOLVER_INT_BOUNDS:
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= SOLVER_INT_BOUNDS[k]:
                raise SpecError(where, f"expected a positive whole number ≤ {SOLVER_INT_BOUNDS[k]}, got {v!r}")
            out[k] = v
        else:
            try:
                out[k] = number(v, where, lo=0.0)
            except SpecError:
                raise SpecError(where, f"expected a non-negative number, got {v!r}") from None
    return out


def solver_options(model: Model) -> dict[str, Any]:
    """The ``[solver]`` section as keyword arguments of :func:`synth.solvers.front.solve` (without
    ``goal`` and ``continuation``: see :func:`solver_goal`, :func:`solver_continuation`)."""
    opts = check_solver(model)
    opts.pop("continuation", None)
    opts.pop("goal", None)
    return opts


def solver_goal(model: Model) -> str:
    """``[solver] goal``: ``"exact"`` (default; every hard equation must hold) or
    ``"least_squares"`` (a compromise asked for on purpose)."""
    return check_solver(model).get("goal", "exact")


def solver_continuation(model: Model) -> bool:
    """``[solver] continuation`` (default false)."""
    return check_solver(model).get("continuation", False)


# -- [validate] -----------------------------------------------------------------------------------
def _rods(model: Model) -> int:
    return sum(1 for b in model.meta.get("body", []) if len(b["points"]) == 2)


def _target(t: Any, where: str, bound: bool) -> dict[str, Any]:
    if not isinstance(t, dict):
        raise SpecError(where, "expected a table {quantity, travel_mm, value, tolerance}")
    need = ("quantity", "tolerance") if bound else ("quantity", "travel_mm", "value", "tolerance")
    check_keys(t, {"quantity", "travel_mm", "value", "tolerance"}, where)
    for k in need:
        if k not in t:
            raise SpecError(f"{where}.{k}", "missing")
    out: dict[str, Any] = {"quantity": choice(t["quantity"], f"{where}.quantity", WHEEL_QUANTITIES)}
    if bound:
        if "travel_mm" in t:
            out["travel_mm"] = pair(t["travel_mm"], f"{where}.travel_mm", strict=False)
        out["value"] = number(t.get("value", 0.0), f"{where}.value")
    else:
        out["travel_mm"] = number(t["travel_mm"], f"{where}.travel_mm")
        out["value"] = number(t["value"], f"{where}.value")
    out["tolerance"] = number(t["tolerance"], f"{where}.tolerance", lo=0.0, lo_open=True)
    return out


def validate_options(model: Model) -> dict[str, Any]:
    """``[validate]``, typed and defaulted: ``position_tol_rel``, ``angle_tol_deg``,
    ``agreement_tol_rel``, ``agreement_tol_deg``, ``agreement_tol_mm`` (floats, default 1e-6),
    ``steps`` (int; 0 = the drive's default), ``margin_deg`` (10.0), ``min_rod_clearance``
    (float or None) and ``targets = {"point": [...], "bound": [...]}`` (each target a dict with
    ``quantity``, ``value``, ``tolerance`` and ``travel_mm``: a float for a point target; for a
    bound ``[lo, hi]``, absent = the whole sweep)."""
    v = as_table(model.meta.get("validate", {}), "validate")
    check_keys(v, VALIDATE_KEYS, "validate")
    out: dict[str, Any] = dict(VALIDATE_DEFAULTS)
    for k, hi in VALIDATE_TOL_MAX.items():
        if k in v:
            out[k] = number(v[k], f"validate.{k}", lo=0.0, hi=hi, lo_open=True)
    if "steps" in v:
        out["steps"] = number(v["steps"], "validate.steps", lo=2, hi=MAX_STEPS, integer=True)
    if "margin_deg" in v:
        out["margin_deg"] = number(v["margin_deg"], "validate.margin_deg", lo=0.0, hi=360.0)
    out["min_rod_clearance"] = None
    if "min_rod_clearance" in v:
        out["min_rod_clearance"] = number(v["min_rod_clearance"], "validate.min_rod_clearance", lo=0.0)
        # it is measured on the wheel sweep between two-point bodies: say so rather than skip it
        if "wheel" not in model.meta:
            raise SpecError("validate.min_rod_clearance", "is measured on the wheel sweep: needs [wheel]")
        if _rods(model) < 2:
            raise SpecError("validate.min_rod_clearance", "needs at least two rods ([[body]] with "
                            "two points) to measure between")
    targets = as_table(v.get("targets", {}), "validate.targets")
    check_keys(targets, {"point", "bound"}, "validate.targets")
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
    a = as_table(model.meta.get("analysis", {}), "analysis")
    check_keys(a, ANALYSIS_KEYS, "analysis")
    out = dict(ANALYSIS_DEFAULTS)
    if "reference" in a:
        ref = a["reference"]
        if isinstance(ref, bool) or not isinstance(ref, (str, int)) or str(ref) not in model.precision_points:
            raise SpecError("analysis.reference", f"unknown precision point {ref!r}; known: "
                            f"{', '.join(model.precision_points[:10])}"
                            + (", ..." if len(model.precision_points) > 10 else ""))
        out["reference"] = str(ref)
    if "start" in a:
        out["start"] = choice(a["start"], "analysis.start", ("spec", "kinematic"))
    if "poses" in a:
        out["poses"] = choice(a["poses"], "analysis.poses", ("unknowns", "analysis"))
    if "motion_check" in a:
        out["motion_check"] = boolean(a["motion_check"], "analysis.motion_check")
    if "camber_target_deg" in a:
        out["camber_target_deg"] = number(a["camber_target_deg"], "analysis.camber_target_deg", lo=-90, hi=90)
    if "camber_tolerance_deg" in a:
        out["camber_tolerance_deg"] = number(a["camber_tolerance_deg"], "analysis.camber_tolerance_deg",
                                           lo=0.0, hi=180.0, lo_open=True)
    for k in ("lateral_tolerance", "branch_tolerance"):
        if k in a:
            out[k] = number(a[k], f"analysis.{k}", lo=0.0, lo_open=True)
    if "min_rod_clearance" in a:
        out["min_rod_clearance"] = number(a["min_rod_clearance"], "analysis.min_rod_clearance", lo=0.0)
    if "rod_length_ratio" in a:
        lo, hi = pair(a["rod_length_ratio"], "analysis.rod_length_ratio", lo=0.0, strict=False)
        if lo <= 0:
            raise SpecError("analysis.rod_length_ratio", f"expected 0 < low ≤ high, got {a['rod_length_ratio']!r}")
        out["rod_length_ratio"] = [lo, hi]
    if "sweep_step" in a:
        step = number(a["sweep_step"], "analysis.sweep_step", lo=0.0, lo_open=True)
        drive = model.meta.get("drive") or {}
        span = max(model_size(model), float(np.ptp(drive["range"])) if "range" in drive else 0.0)
        if span / step > MAX_SWEEP_STATIONS:
            raise SpecError("analysis.sweep_step", f"{step:g} makes more than {MAX_SWEEP_STATIONS} sweep "
                            f"stations over {span:g}; at least {span / MAX_SWEEP_STATIONS:g}")
        out["sweep_step"] = step
    return out
