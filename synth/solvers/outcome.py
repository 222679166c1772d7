"""What a synthesis reached, judged by the equations themselves rather than by the method's flag.

Rule (also written into ``result.json`` as ``tolerance.rule``):

* **size** — the diagonal of the bounding box of every point (fixed, moving, prescribed; not the
  unit vectors) over all precision points at the result, in the model's length unit (1 if the
  points coincide).
* **hard rows** — every row of a geometric, functional or guard constraint. A row whose residual
  has length dimension k (distance rows length², angle2d / unit / cos-sin rows dimensionless,
  positions length; the kind's ``length_power``) holds when ``|residual| ≤ tol · size**k``, with
  ``tol`` = :data:`DEFAULT_TOL` unless given.
* **targets** — functional constraints (``position``, ``angle2d``), every constraint that carries a
  ``tolerance`` and every constraint tied across precision points (``name@pp``). Each row is
  measured in the target's own unit (position → length and % of size, angle2d / angle → degrees,
  distance → length; other kinds → their residual in length**k). A target row is *met* when it is
  within its ``tolerance`` (angle2d: the angle within it and the radius within the same arc,
  L·tolerance in rad), or, without a tolerance, when its rows hold as hard rows.
* **soft rows** — ``anchor`` (minimum change) and any kind whose role is ``soft``: reported apart,
  never required.
* ``solved`` — every non-target hard row holds and every target is met.
* ``outcome`` — ``"solved"``; else ``"least_squares_minimum"`` when ``goal = "least_squares"`` and
  the method stopped at a stationary point or on a small step; else ``"not_solved"``.
* accepted (:attr:`Assessment.acceptable`) — solved, or a least-squares minimum whose targets
  with a tolerance of their own are all within it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from .verdict import Plan, flat_errors, plan_of

#: relative tolerance of a hard row: |residual| ≤ DEFAULT_TOL · size**k
DEFAULT_TOL = 1e-8
#: a link shorter than this fraction of the mechanism size is degenerate
SHORT_LINK = 0.01
#: a design variable this close to a bound (relative to max(|bound|, size)) sits at it
AT_BOUND = 1e-6
GOALS = ("exact", "least_squares")
LEAST_SQUARES_STOPS = ("stationary", "small_step")
RULE = ("hard row holds when |residual| <= tol * size**k (k: the row's length dimension; size: "
        "bounding-box diagonal of all points at the result); a target is met within its tolerance "
        "(own unit), else as a hard row; soft rows (anchor) do not count")


class Deferred:
    """A value of a result computed on its first read (``fn()``, of numbers captured when the
    result was made: nothing a later change of the problem can move)."""

    __slots__ = ("fn",)

    def __init__(self, fn) -> None:
        self.fn = fn


class _OnFirstRead:
    """A field of a result (:class:`synth.solvers.result.SynthesisResult`, :class:`Assessment`)
    that may be given as a :class:`Deferred`: computed on the first read and kept, so
    ``to_dict()``, ``repr`` and every reader see the one value."""

    def __set_name__(self, owner, name: str) -> None:
        self.key = f"_{name}_value"

    def __get__(self, obj, owner=None):
        if obj is None:
            raise AttributeError  # no default: dataclasses reads the class attribute
        v = obj.__dict__[self.key]
        if type(v) is Deferred:
            v = obj.__dict__[self.key] = v.fn()
        return v

    def __set__(self, obj, value) -> None:
        obj.__dict__[self.key] = value


@dataclass
class Assessment:
    """The verdict on one synthesis result (see the module docstring for the rule)."""

    solved: bool
    goal: str
    outcome: str
    stop_reason: str
    tol: float
    size: float
    unit: str
    hard_ok: bool
    worst_hard: dict[str, Any] | None
    targets: list[dict[str, Any]] = field(default_factory=list)
    soft: list[dict[str, Any]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    basis: str = "equations"

    def __getstate__(self) -> dict[str, Any]:
        """The state with the deferred records computed (a pickle or copy carries numbers)."""
        self.targets, self.warnings  # noqa: B018 (computed and kept on read)
        return dict(self.__dict__)

    def _flags(self) -> tuple[bool, bool] | None:
        """(every target met, every target with a tolerance met) as :func:`assess` computed them
        while the target records are still deferred (the records say the same: they are built
        from the same comparisons), else None."""
        return self.__dict__.get("_met") if type(self.__dict__.get("_targets_value")) is Deferred else None

    @property
    def targets_met(self) -> bool:
        flags = self._flags()
        return flags[0] if flags is not None else all(t["met"] for t in self.targets)

    @property
    def acceptable(self) -> bool:
        """Whether the outcome is one to accept: solved, or a least-squares minimum that meets every
        target that carries a tolerance of its own (a tolerance is the spec's own limit on the
        compromise; rows without one are only fitted). A minimum whose hard rows do not hold is
        said in a warning, not refused: gn, lm and trf keep them exact by construction
        (:mod:`synth.solvers.constrained`), the motion strategy's reduced method to its analysis
        tolerance (its guard rows are fitted: examples/five_link_motion.toml's linedet guard ends
        2.4e-8 off, 4 × the 1e-8 relative tolerance)."""
        if self.outcome == "solved":
            return True
        if self.outcome != "least_squares_minimum":
            return False
        flags = self._flags()
        return flags[1] if flags is not None else all(t["met"] for t in self.targets if t["tolerance"] is not None)

    def missed(self) -> list[dict[str, Any]]:
        return [t for t in self.targets if not t["met"]]

    def to_dict(self) -> dict[str, Any]:
        # asdict's result without its recursive deep copy: every record is a flat dictionary of
        # numbers, strings and None (copied one level, as asdict would give new containers)
        d = {f.name: _copied(getattr(self, f.name)) for f in fields(self)}
        d["targets_met"] = self.targets_met
        d["tolerance"] = {"rule": RULE, "tol": d.pop("tol"), "size": d.pop("size"),
                          "unit": d.pop("unit")}
        return d


# the target records and the warnings may be given as a Deferred (built on first read: most
# callers of a solve in a loop read the verdict's flags, not its sentences); the dataclass keeps
# their defaults and positions, the descriptor stands in for the plain attribute
for _name in ("targets", "warnings"):
    _field = _OnFirstRead()
    _field.__set_name__(Assessment, _name)
    setattr(Assessment, _name, _field)


def _copied(v: Any) -> Any:
    """A copy of ``v`` as ``dataclasses.asdict`` makes it, for lists and dictionaries of atoms."""
    if isinstance(v, list):
        return [_copied(a) for a in v]
    if isinstance(v, dict):
        return {k: _copied(a) for k, a in v.items()}
    return v


def outcome_of(solved: bool, goal: str, stop_reason: str) -> str:
    if solved:
        return "solved"
    if goal == "least_squares" and stop_reason in LEAST_SQUARES_STOPS:
        return "least_squares_minimum"
    return "not_solved"


def mechanism_size(problem, x: np.ndarray) -> float:
    """Bounding-box diagonal of every point over all precision points (1 when degenerate)."""
    ents = problem.model.entities
    try:  # the same values as coordinates(x) gives, without its dictionaries of lists
        ix = _plan(problem).point_ix
        if ix is None:
            raise ValueError("no points, or points of different dimensions")
        a = problem.z(x)[ix]
    except (AttributeError, ValueError, TypeError):  # a problem-like object, or no / mixed points
        pts = [c for per in problem.coordinates(x).values() for n, c in per.items()
               if n in ents and not ents[n].vector]
        a = np.asarray(pts, float) if pts else np.zeros((0, 0))
    return _diagonal(a)


def _diagonal(a: np.ndarray) -> float:
    if not a.size:
        return 1.0
    t = np.ascontiguousarray(a.T)  # (the reductions along contiguous rows: over axis 0 of a
    # (points, dimension) array numpy walks rows of three values, 9 ms at 10,000 precision points)
    d = float(np.linalg.norm(t.max(axis=1) - t.min(axis=1)))
    return d if d > 0 and math.isfinite(d) else 1.0


def _plan(problem) -> Plan:
    return plan_of(problem, instance_roles(problem), _length_fields)


def prepare_verdict(problem) -> None:
    """Build the structure :func:`assess` reads of ``problem`` now (its roles and plan, kept on
    it), so that problems made from its set-up and its bound constraints, with other start values
    only (explore's starts: ``natsynth.explore.work.start_problem``), take it instead of building
    their own (measured in process on Example 1: 0.1 ms a start)."""
    _plan(problem)


def assess(problem, x: np.ndarray, stop_reason: str, goal: str = "exact", tol: float = DEFAULT_TOL,
           rank=None, judged: tuple | None = None) -> Assessment:
    """Judge ``x`` against every row of ``problem`` (see the module docstring for the rule): one
    vectorised pass over the flat error vector with the structure kept on the problem
    (:mod:`synth.solvers.verdict`); Python per instance only for targets and soft rows.
    ``judged``: (size, :meth:`Plan.judged`'s answer, the instances' and the checks' errors, z) of
    the compiled pass at ``x`` (:mod:`synth.solvers._verdict_kernels`), the same numbers."""
    if goal not in GOALS:
        raise ValueError(f"unknown goal {goal!r}; known: {', '.join(GOALS)}")
    plan = _plan(problem)
    if judged is not None:
        size, v, errors, check_errors, z = judged
    else:
        z = problem.z(x)
        size = _diagonal(z[plan.point_ix]) if plan.point_ix is not None else mechanism_size(problem, x)
        e, errors, check_errors = flat_errors(problem, x)
        v = plan.judge(e, size, tol)
    unit = str(problem.model.meta.get("units", "") or "")
    soft = [{"label": plan.roles[i][0].label, "kind": plan.roles[i][0].kind.name,
             "max_abs": float(np.abs(errors[i]).max()) if errors[i].size else 0.0} for i in plan.soft]
    # whether the targets are met: one measure and one comparison per kind; their records (and
    # the warnings' sentences) are built on first read, from these numbers
    numbers, met, tol_met = plan.target_numbers(z, v["e"], v["scaled"], v.get("rows"))
    hard_ok, worst = v["hard_ok"], v["worst"]
    solved = hard_ok and met
    a = Assessment(solved, goal, outcome_of(solved, goal, stop_reason), stop_reason, tol, size,
                   unit, hard_ok, worst, Deferred(lambda: plan.target_records(numbers, size)), soft)
    a._met = (met, tol_met)
    bounds = _Bounds(np.array(problem.lower, float), np.array(problem.upper, float))  # as they are now
    lsq = (a.outcome, worst, hard_ok, v["joints_ok"])
    a.warnings = Deferred(lambda: _warnings(plan, problem, bounds, z, size, rank, check_errors, tol, lsq))
    return a


class _Bounds:
    """A problem's bounds as they were at an assessment (what ``Plan.design_warnings`` reads)."""

    __slots__ = ("lower", "upper")

    def __init__(self, lower: np.ndarray, upper: np.ndarray) -> None:
        self.lower, self.upper = lower, upper


def _warnings(plan: Plan, problem, bounds: _Bounds, z: np.ndarray, size: float, rank, check_errors: list,
              tol: float, lsq: tuple) -> list[str]:
    """:func:`assess`'s warnings (design variables at a bound, degenerate links, unused design
    variables, rank, target checks, and a least-squares minimum's hard row: ``lsq`` = (outcome,
    worst hard row, hard rows hold, joint rows hold)), in that order."""
    out = (plan.design_warnings(bounds, z, size, AT_BOUND, SHORT_LINK) + _unused(problem)
           + _rank_warning(rank) + plan.check_warnings(check_errors, tol, size))
    outcome, worst, hard_ok, joints_ok = lsq
    if outcome == "least_squares_minimum" and not hard_ok and worst is not None:
        if worst.get("role") == "guard":
            # a one-sided guard (keep away from a singularity) past its bound: a margin the
            # compromise gave up, not a joint that fails to close
            out.append(f"least-squares minimum: guard row {worst['label']} at {worst['row']} is "
                       f"{abs(worst['residual']):.3g} past its bound ({worst['scaled']:.3g} × its "
                       "tolerance): the compromise gives up that much of the guard's margin"
                       + ("; every other geometric row is within its tolerance" if joints_ok else ""))
        else:
            out.append(f"least-squares minimum: geometric row {worst['label']} at {worst['row']} "
                       f"is off by {abs(worst['residual']):.3g} ({worst['scaled']:.3g} × its "
                       "tolerance): the design does not assemble exactly")
    return out


def hard_rows_off(problem, x: np.ndarray, tol: float) -> dict[str, tuple[float, str]]:
    """Per row (a precision point), the worst hard row outside its tolerance by the rule of
    :func:`assess` (|residual| > tol × size to the row's length power): (|residual| / size^power,
    instance label). Empty when every hard row holds."""
    size = float(mechanism_size(problem, x))
    out: dict[str, tuple[float, str]] = {}
    for (inst, role, powers, _), err in zip(instance_roles(problem), problem.instance_errors(x)):
        if role != "hard" or not err.size:
            continue
        rel = np.abs(err) / size ** powers
        rel[~np.isfinite(rel)] = np.inf
        for row, r in zip(inst.rows, rel.max(axis=1)):
            if r > tol and r > out.get(row, (0.0, ""))[0]:
                out[row] = (float(r), inst.label)
    return out


def instance_roles(problem) -> list[tuple[Any, str, np.ndarray, float | None]]:
    """(instance, "soft" | "target" | "hard", row length powers, tolerance) per instance:
    structure only, computed once per compiled problem (a repeated solve does not pay it). The
    "hard" rows are also the rows a least-squares fit keeps exact (:mod:`synth.solvers.constrained`)."""
    cached = getattr(problem, "_instance_roles", None)
    if cached is not None:
        return cached
    decls = {d.label: d for d in problem.model.constraints}
    out = []
    for inst in problem.instances:
        tolerance = getattr(decls.get(inst.label), "tolerance", None)
        if not inst.kind.hard:
            role = "soft"
        elif inst.kind.role == "functional" or tolerance is not None or "&" in "".join(inst.rows):
            # (a row of several precision points names them with "&"; one join, not a Python
            # test per row: 130,000 of them were 0.1 s of the verdict at 10,000 points)
            role = "target"
        else:
            role = "hard"
        out.append((inst, role, inst.kind.row_powers().astype(float), tolerance))
    try:
        problem._instance_roles = out
    except AttributeError:  # a problem-like object without attributes: recompute each time
        pass
    return out


def _used_slots(problem) -> frozenset[int]:
    """Slots of z some equation reads: structure only, so computed once per compiled problem
    (a repeated solve of the same problem must not pay it again)."""
    used = getattr(problem, "_used_slots", None)
    if used is None:
        # a set, not np.unique: np.unique without return arrays imports numpy.ma (~30 ms of
        # every `natsynth synthesize`)
        used = frozenset(np.concatenate(
            [ix.ravel() for inst in problem.instances + problem.checks for ix in inst.index]
            or [np.zeros(0, np.int64)]).tolist())
        try:
            problem._used_slots = used
        except AttributeError:  # a problem-like object without attributes: recompute each time
            pass
    return used


def design_warnings(problem, x: np.ndarray, size: float, rank=None) -> list[str]:
    """Design variables at a bound, short links, design variables no equation sees, rank."""
    return (_plan(problem).design_warnings(problem, problem.z(x), size, AT_BOUND, SHORT_LINK)
            + _unused(problem) + _rank_warning(rank))


def _unused(problem) -> list[str]:
    """Design variables no equation reads (structure only: kept with the used slots)."""
    kept = getattr(problem, "_unused_warnings", None)
    if kept is None:
        used = _used_slots(problem)
        kept = [f"design variable {name} is used by no equation: the result does not determine it"
                for name, i in problem.layout.design_index.items() if i not in used]
        try:
            problem._unused_warnings = kept
        except AttributeError:
            pass
    return list(kept)


def _rank_warning(rank) -> list[str]:
    if rank is not None and rank.rank is not None and rank.rank < rank.n_unknowns:
        und = f": {', '.join(rank.undetermined_design)}" if rank.undetermined_design else ""
        return [f"rank deficient: rank of J {rank.rank} < {rank.n_unknowns} unknowns "
                f"({rank.n_unknowns - rank.rank} direction(s) undetermined){und}"]
    return []


@functools.cache
def _length_fields(kind: str) -> tuple[str, ...]:
    from ..core.constraints import KINDS

    cls = KINDS.get(kind)
    return tuple(getattr(cls, "lengths", ())) if cls is not None else ()


def assess_from_report(constraints: list[dict[str, Any]], coordinates: dict, status: int,
                       stop_reason: str, goal: str = "exact", tol: float = DEFAULT_TOL) -> Assessment:
    """A coarser verdict when only the per-constraint report is at hand (a result built without
    its problem): each instance's largest residual against tol · size**k with the kind's default
    length power; the size counts every entity (unit vectors too). Targets are not measured."""
    from ..core.constraints import KINDS

    pts = [c for per in coordinates.values() for c in per.values()]
    size = 1.0
    if pts:
        a = np.asarray(pts, float)
        d = float(np.linalg.norm(a.max(axis=0) - a.min(axis=0)))
        size = d if d > 0 and math.isfinite(d) else 1.0
    hard_ok, worst, soft = True, None, []
    for c in constraints:
        cls = KINDS.get(c["kind"])
        if cls is not None and cls.role == "soft":
            soft.append({"label": c["label"], "kind": c["kind"], "max_abs": c["max_abs"]})
            continue
        limit = tol * size ** float(getattr(cls, "length_power", 0))
        scaled = c["max_abs"] / limit
        if worst is None or scaled > worst["scaled"]:
            worst = {"label": c["label"], "kind": c["kind"], "row": "", "residual": c["max_abs"],
                     "limit": limit, "scaled": scaled}
        hard_ok = hard_ok and bool(scaled <= 1.0)
    a = Assessment(hard_ok, goal, outcome_of(hard_ok, goal, stop_reason), stop_reason, tol, size,
                   "", hard_ok, worst, [], soft, basis="constraint report")
    return a
