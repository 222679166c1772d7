"""The one public front for synthesis: :func:`synthesize` (model) and :func:`solve` (problem)."""

from __future__ import annotations

import functools
import inspect
from typing import Any

import numpy as np

from ..core.batch import sorted_unique
from ..core.problem import Problem
from . import METHODS, compiled
from . import history as _history
from .constrained import MERIT, TRF_MERIT, Constrained, split_rows
from .outcome import DEFAULT_TOL, GOALS, _plan, assess
from .result import STOP_OF_STATUS, Deferred, RankOnRead, RankReport, RawResult, SynthesisResult, rank_report
from .verdict import flat_errors, kernels, refused


def solve(problem: Problem, x0: np.ndarray | None = None, method: str = "gn",
          goal: str = "exact", tol: float = DEFAULT_TOL, **options: Any) -> SynthesisResult:
    """Minimise ΦᵀΦ over all precision-point coordinates and free design variables at once.

    method
        ``"gn"`` (paper: Gauss-Newton, step limit, line search), ``"lm"``
        (Levenberg-Marquardt) or ``"trf"`` (scipy trust-region reflective, true bounds).
    goal
        ``"exact"`` (every hard equation must hold) or ``"least_squares"`` (a stationary
        compromise of more equations than unknowns is accepted, reported per target; the
        geometric rows are kept exact and only the requirements fitted, see
        :mod:`synth.solvers.constrained`).
    tol
        Relative tolerance of a hard row (see :mod:`synth.solvers.outcome`).
    options
        Passed to the method (e.g. ``step_fraction``, ``line_search_points``, ``max_iter``), but
        ``keep_history`` (:mod:`synth.solvers.history`: ``"auto"``, every iterate while they fit
        the budget; ``"full"``, every iterate at any size).
    """
    check_method(method, goal)
    keep = _history.check_keep(options.pop("keep_history", "auto"))
    x0 = problem.x0 if x0 is None else np.asarray(x0, float)
    return finish(problem, x0, run(problem, x0, method, options, goal), goal, tol, keep_history=keep)


def check_method(method: str, goal: str) -> None:
    """ValueError unless ``method`` and ``goal`` are known."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    if goal not in GOALS:
        raise ValueError(f"unknown goal {goal!r}; known: {', '.join(GOALS)}")


def run(problem: Problem, x0: np.ndarray, method: str, options: dict[str, Any],
        goal: str = "exact") -> RawResult:
    """The method's own answer from ``x0`` (options another method knows are dropped). With
    ``goal = "least_squares"`` the method solves the constrained problem (geometric rows exact,
    requirements fitted; :mod:`synth.solvers.constrained`) whenever the problem has both; its
    trace's ΦᵀΦ is then the problem's own, not the merit the method read."""
    opts = _options_for(method, options)
    hard = split_rows(problem) if goal == "least_squares" else None
    if hard is None:
        return METHODS[method](problem, x0, **opts)
    view = Constrained(problem, hard, merit=TRF_MERIT if method == "trf" else MERIT)
    raw = METHODS[method](view, x0, **opts)
    if method == "trf" and raw.status >= 0:
        view = Constrained(problem, hard)
        raw = _polish(view, raw)
    x = view.settle(raw.x)
    if not np.array_equal(x, raw.x):
        raw.x = x
        raw.trace.x.append(x.copy())
    raw.trace.cost = [problem.cost(x) for x in raw.trace.x]
    return raw


def _polish(view: Constrained, raw: RawResult) -> RawResult:
    """scipy's trust region knows no equality constraints: its minimum of the merit (geometric rows
    heavily weighted, not exact) is finished by the constrained Gauss-Newton iteration, from the
    nearest point that meets them, to the constrained minimum nearby."""
    from .gauss_newton import gauss_newton

    # from the constraints (scipy's point minimises the merit itself: from there no step that
    # keeps the geometry looks better on it)
    gn = gauss_newton(view, view.settle(raw.x))
    raw.trace.x += gn.trace.x
    raw.trace.cost += gn.trace.cost
    return RawResult(x=gn.x, status=gn.status, message=f"{raw.message}; geometric rows made exact by "
                     f"{gn.iterations} constrained Gauss-Newton step(s): {gn.message}",
                     iterations=raw.iterations + gn.iterations, trace=raw.trace, method="trf",
                     stop_reason=gn.stop_reason)


def finish(problem: Problem, x0: np.ndarray, raw: RawResult, goal: str, tol: float,
           rank: RankReport | None = None, keep_history: str = "auto") -> SynthesisResult:
    """The :class:`SynthesisResult` of ``raw`` (an iterate of ``problem``) judged on ``problem``;
    ``rank``: computed here unless given (:mod:`synth.solvers.scaling` gives the scaled problem's);
    ``keep_history``: :func:`synth.solvers.history.kept`'s."""
    history = _history.kept(problem, raw.trace.x, keep_history)
    f0 = _initial_cost(problem, x0)
    x = _canonical_signs(problem, raw.x)
    n_inst = len(problem.instances)
    if hasattr(problem, "report_dicts"):  # one reduction over the flat error vector
        report = problem.report_dicts(x)
    else:  # asdict's result without its recursive deep copy (the reports are flat; rows is
        # copied: it is the instance's own list)
        report = [dict(vars(c), rows=list(c.rows)) for c in problem.report(x)]
    rank = rank_report(problem, x) if rank is None else rank
    stop = raw.stop_reason or STOP_OF_STATUS.get(raw.status, "failed")
    return SynthesisResult(
        x=x, status=raw.status, message=raw.message, method=raw.method,
        iterations=raw.iterations, objective_initial=f0, objective_final=problem.cost(x),
        design_initial=problem.design_values(x0), design=problem.design_values(x),
        coordinates=_coordinates(problem, x),
        constraints=report[:n_inst], checks=report[n_inst:],
        rank=rank, history=history, cost_history=raw.trace.cost,
        stop_reason=stop, goal=goal, assessment=assess(problem, x, stop, goal, tol, rank),
        kernel=getattr(raw, "kernel", "numpy"))


def _coordinates(problem: Problem, x: np.ndarray):
    """The coordinates of ``x``, built on first read from a copy of the point (at N = 10,000 the
    dicts are 17 MiB and 0.1 s that a caller reading only the design never needs)."""
    if not hasattr(problem, "coordinates_of"):
        return problem.coordinates(x)
    z = problem.z(x)
    return Deferred(lambda: problem.coordinates_of(z))


def finish_compiled(po: Problem, ps: Problem, raw: RawResult, xs: np.ndarray, f: np.ndarray, goal: str,
                    tol: float, keep_history: str = "auto") -> SynthesisResult | None:
    """:func:`finish` of a compiled Gauss-Newton solve of ``ps`` (``po``'s model in characteristic
    units, ``f`` the factor back, ``xs`` the iterate with canonical signs): the numbers of the
    verdict from one compiled pass (:mod:`synth.solvers._verdict_kernels`: J for the rank report,
    ΦᵀΦ along the history and at the result, size, scaled errors, worst hard row), the records
    in Python, the presentation (coordinates, per-constraint reports) and the rank report of that J
    on first read. The same
    result as the numpy finish, :func:`synth.solvers.scaling.finish_numpy` (tests/test_compiled_verdict.py);
    None (nothing changed) when the pass does not take the problem."""
    vk = kernels()
    stack = raw.trace.stack
    if vk is None or stack is None or len(stack) != len(raw.trace.x) or not takes_compiled(po, ps):
        return None
    stop = raw.stop_reason or STOP_OF_STATUS.get(raw.status, "failed")
    return compiled_result(vk, po, ps, _plan(po), compiled.arrays(ps.kernel),
                           (raw.status, raw.message, raw.method, raw.iterations, stop), stack, xs,
                           _canonical_signs(po, xs * f), f, (_consts(ps), _consts(po)), goal, tol,
                           keep_history)


def takes_compiled(po: Problem, ps: Problem) -> bool:
    """Whether the compiled verdict pass takes a solve of ``ps`` judged on ``po`` (structure only:
    both eligible, points of one dimension, one set of kernel arrays for both)."""
    return (compiled.eligible(po) and compiled.eligible(ps) and _plan(po).point_ix is not None
            and _same_arrays(ps, po, compiled.arrays(ps.kernel)))


def compiled_result(vk, po: Problem, ps: Problem, plan, K: tuple, head: tuple, stack: np.ndarray,
                    xs: np.ndarray, x: np.ndarray, f: np.ndarray, consts: tuple, goal: str,
                    tol: float, keep_history: str = "auto") -> SynthesisResult | None:
    """:func:`finish_compiled` once it is known to take the problem (:func:`takes_compiled`):
    ``vk`` the verdict pass, ``plan`` ``po``'s, ``K`` ``ps``'s kernel arrays, ``head`` (status,
    message, method, iterations, stop reason), ``stack`` the iterates of ``ps``, ``xs`` the last
    with canonical signs and ``x`` it in ``po``'s units with ``po``'s canonical signs, ``consts``
    (``ps``'s, ``po``'s) as :func:`_consts` gives them. None when the pass refuses its arguments
    (the numpy finish then)."""
    X = stack * f
    errs = flat_errors(po, x)
    try:
        numbers = vk.post(xs, K, consts[0], X, x, consts[1], errs[0], plan.point_ix, plan.powers, plan.power_of,
                          plan.hard, plan.joint, float(tol), plan.t_el, plan.t_ptr)
    except refused():  # numba did not type / compile the pass for these arguments, or met a
        # float division by zero (its Python error model; numpy answers inf): the numpy finish,
        # which reads the same numbers. Anything else is a fault and raises.
        return None
    return result_of(po, ps, plan, head, X, x, errs, numbers, goal, tol, keep_history)


def result_of(po: Problem, ps: Problem, plan, head: tuple, X: np.ndarray, x: np.ndarray, errs: tuple,
              numbers: tuple, goal: str, tol: float, keep_history: str = "auto",
              full: int | None = None) -> SynthesisResult:
    """The result of a compiled solve from the compiled pass's ``numbers`` (J of ``ps``, its rank
    proven, ΦᵀΦ along the history ``X`` and at ``x``, size, the scaled errors, limits, the worst
    hard element, hard and joint rows hold, per target row held and its largest |error|) and
    ``errs`` (:func:`flat_errors` of ``po`` at ``x``): the records in Python, the presentation
    (coordinates, per-constraint reports) and the rank report of J (the warnings' only reader) on
    first read. ``head``: (status, message or a Deferred of it, method, iterations, stop reason);
    ``keep_history``: :func:`synth.solvers.history.kept`'s, ``full`` its
    :func:`synth.solvers.history.full_rows` for ``po`` (the lean path keeps it: no call; None:
    computed here). Up to that many iterates the history is ``list(X)``, as kept() gives it."""
    if full is None:
        full = _history.full_rows(po.nx, keep_history)
    J, proven, costs, size, *judged = numbers
    e, errors, check_errors = errs
    rank = RankOnRead()
    rank.args = (ps, J, proven)
    v = plan.judged(e, *judged)
    status, message, method, iterations, stop = head
    z = po.z(x)  # a fresh array: the coordinates are of this point whatever later happens to x
    a = assess(po, x, stop, goal, tol, rank, judged=(size, v, errors, check_errors, z))
    n_inst = len(po.instances)
    every = [*errors, *check_errors]
    kept: list = []

    def report() -> list[dict]:
        if not kept:
            kept.append(po.report_of(every, e))
        return kept[0]
    history = costs.tolist()
    final = history.pop()
    f0, d0 = _initial(po, copy=False)
    return SynthesisResult(
        x=x, status=status, message=message, method=method, iterations=iterations,
        objective_initial=f0, objective_final=final, design_initial=Deferred(lambda: dict(d0)),
        design=Deferred(lambda: po.design_values(x, z)),
        coordinates=Deferred(lambda: po.coordinates_of(z)),
        constraints=Deferred(lambda: report()[:n_inst]), checks=Deferred(lambda: report()[n_inst:]),
        rank=Deferred(rank.value), history=list(X) if X.shape[0] <= full else _history.kept(po, X, keep_history),
        cost_history=history, stop_reason=stop, goal=goal, assessment=a, kernel="compiled")


def _same_arrays(ps: Problem, po: Problem, K: tuple) -> bool:
    """Whether the two problems' kernel arrays are equal (the scaled copy of a model differs from
    it in its constants only, which z carries), so one set serves both; kept on ``ps`` for ``po``."""
    kept = getattr(ps, "_same_arrays_as", None)
    if kept is None or kept[0] is not po:
        Ko = compiled.arrays(po.kernel)
        same = all(np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b for a, b in zip(K, Ko))
        kept = ps._same_arrays_as = (po, same)
    return kept[1]


def _consts(problem: Problem) -> np.ndarray:
    """The problem's constants, contiguous float (the compiled pass's type)."""
    c = problem.consts
    return c if c.dtype == np.float64 and c.flags.c_contiguous else np.ascontiguousarray(c, float)


def _initial(problem: Problem, copy: bool = True) -> tuple[float, dict[str, float]]:
    """(ΦᵀΦ, the design) at the problem's own start, kept with :func:`_initial_cost`'s key (the
    design a copy unless ``copy`` is False: the kept dictionary, for a caller that copies it)."""
    f0 = _initial_cost(problem, problem.x0)
    kept = getattr(problem, "_initial_design", None)
    if kept is None or kept[0] is not problem._initial_cost:
        kept = problem._initial_design = (problem._initial_cost, problem.design_values(problem.x0))
    return f0, dict(kept[1]) if copy else kept[1]


def _initial_cost(problem: Problem, x0: np.ndarray) -> float:
    """ΦᵀΦ at the start, kept on the problem for its own start (a repeated solve of one compiled
    problem starts from the same x0 with the same constants)."""
    key = np.asarray(x0, float).tobytes() + np.asarray(problem.consts).tobytes()
    kept = getattr(problem, "_initial_cost", None)
    if kept is not None and kept[0] == key:
        return kept[1]
    f0 = problem.cost(x0)
    try:
        problem._initial_cost = (key, f0)
    except AttributeError:  # a problem-like object without attributes
        pass
    return f0


def _canonical_signs(problem: Problem, x: np.ndarray) -> np.ndarray:
    """Squared-distance constraints define a length only up to its sign: report |L| for design
    variables that appear nowhere else (the objective is unchanged)."""
    x = x.copy()
    for i in _squared_only(problem):
        if x[i] < 0 and problem.lower[i] <= -x[i] <= problem.upper[i]:
            x[i] = -x[i]
    return x


def _squared_only(problem: Problem) -> tuple[int, ...]:
    """Free design variables that appear only as a squared length: structure only (the kinds,
    their argument indices and the split of x), computed once per set-up (an explore start's two
    problems, its own and its scaled one, both take kept set-ups: 0.5 ms a start on Example 1)."""
    cached = getattr(problem, "_squared_only", None)
    if cached is not None:
        return cached
    lo, hi = problem.layout.n_q, problem.nx
    shared = getattr(problem, "by_structure", {})  # (a problem-like object without a set-up: its own)
    out = shared.get(("squared_only", lo))
    if out is None:
        out = shared[("squared_only", lo)] = _squared_only_of(problem, lo, hi)
    problem._squared_only = out
    return out


def _squared_only_of(problem: Problem, lo: int, hi: int) -> tuple[int, ...]:
    from ..core.constraints import Distance

    uses: dict[int, bool] = {}
    for inst in problem.instances + problem.checks:
        for a, ix in enumerate(inst.index):
            ok = isinstance(inst.kind, Distance) and a == 2
            # the design variables it reads, by one sort (the set of every row's index was
            # 0.2 s of the finish at 10,000 precision points)
            for i in sorted_unique(ix[(ix >= lo) & (ix < hi)]).tolist():
                uses[i] = uses.get(i, True) and ok
    return tuple(i for i, only_sq in uses.items() if only_sq)


def _options_for(method: str, options: dict[str, Any]) -> dict[str, Any]:
    """Options of ``method``; options that only another method knows (e.g. the Gauss-Newton step
    limit of a spec run with ``--method trf``) are dropped, unknown ones are an error."""
    accepted, known = _parameters(method)
    unknown = set(options) - known
    if unknown:
        raise ValueError(f"unknown solver option(s): {', '.join(sorted(unknown))}")
    return {k: v for k, v in options.items() if k in accepted}


@functools.cache
def _parameters(method: str) -> tuple[frozenset[str], frozenset[str]]:
    """(options of ``method``, options of any method): ``inspect.signature`` once, not per solve."""
    accepted = frozenset(inspect.signature(METHODS[method]).parameters)
    known = frozenset().union(*(inspect.signature(f).parameters for f in METHODS.values()))
    return accepted, known
