"""The one public front for synthesis: :func:`synthesize` (model) and :func:`solve` (problem)."""

from __future__ import annotations

import functools
import inspect
from typing import Any

import numpy as np

from .model import Model
from .outcome import DEFAULT_TOL, GOALS, assess
from .problem import Problem
from .result import STOP_OF_STATUS, RankReport, RawResult, SynthesisResult, rank_report
from .solvers import METHODS
from .solvers.constrained import MERIT, TRF_MERIT, Constrained, split_rows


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
        Relative tolerance of a hard row (see :mod:`synth.outcome`).
    options
        Passed to the method (e.g. ``step_fraction``, ``line_search_points``, ``max_iter``).
    """
    check_method(method, goal)
    x0 = problem.x0 if x0 is None else np.asarray(x0, float)
    return finish(problem, x0, run(problem, x0, method, options, goal), goal, tol)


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
    from .solvers.gauss_newton import gauss_newton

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
           rank: RankReport | None = None) -> SynthesisResult:
    """The :class:`SynthesisResult` of ``raw`` (an iterate of ``problem``) judged on ``problem``;
    ``rank``: computed here unless given (:mod:`synth.scaling` gives the scaled problem's)."""
    f0 = problem.cost(x0)
    x = _canonical_signs(problem, raw.x)
    report = problem.report(x)
    n_inst = len(problem.instances)
    rank = rank_report(problem, x) if rank is None else rank
    stop = raw.stop_reason or STOP_OF_STATUS.get(raw.status, "failed")
    return SynthesisResult(
        x=x, status=raw.status, message=raw.message, method=raw.method,
        iterations=raw.iterations, objective_initial=f0, objective_final=problem.cost(x),
        design_initial=problem.design_values(x0), design=problem.design_values(x),
        coordinates=problem.coordinates(x),
        # asdict's result without its recursive deep copy (the reports are flat; rows is copied:
        # it is the instance's own list)
        constraints=[dict(vars(c), rows=list(c.rows)) for c in report[:n_inst]],
        checks=[dict(vars(c), rows=list(c.rows)) for c in report[n_inst:]],
        rank=rank, history=raw.trace.x, cost_history=raw.trace.cost,
        stop_reason=stop, goal=goal, assessment=assess(problem, x, stop, goal, tol, rank))


def _canonical_signs(problem: Problem, x: np.ndarray) -> np.ndarray:
    """Squared-distance constraints define a length only up to its sign: report |L| for design
    variables that appear nowhere else (the objective is unchanged)."""
    x = x.copy()
    for i in _squared_only(problem):
        if x[i] < 0 and problem.lower[i] <= -x[i] <= problem.upper[i]:
            x[i] = -x[i]
    return x


def _squared_only(problem: Problem) -> list[int]:
    """Free design variables that appear only as a squared length: structure only, computed
    once per compiled problem."""
    cached = getattr(problem, "_squared_only", None)
    if cached is not None:
        return cached
    from .constraints import Distance

    uses: dict[int, bool] = {}
    for inst in problem.instances + problem.checks:
        for a, ix in enumerate(inst.index):
            for i in sorted(set(ix[ix < problem.nx].tolist())):  # not np.unique: it imports numpy.ma
                if i >= problem.layout.n_q:
                    ok = isinstance(inst.kind, Distance) and a == 2
                    uses[int(i)] = uses.get(int(i), True) and ok
    out = [i for i, only_sq in uses.items() if only_sq]
    problem._squared_only = out
    return out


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


def synthesize(model: Model | Problem, method: str | None = None, **options: Any) -> SynthesisResult:
    """The one entry point: compile ``model`` and solve it with the strategy its spec chooses.

    ``method``: ``None`` takes ``[solver] method`` from the spec, else ``"motion"`` when the spec
    switches the motion strategy on (``[analysis] start = "kinematic"``, ``poses = "analysis"``,
    ``motion_check``, ``[solver] continuation``; see :mod:`synth.motion`), else ``"gn"``. A
    simultaneous method (gn, lm, trf) on a spec with motion switches, or ``"motion"`` on one
    without, is refused (it would silently drop sections of the spec). ``options`` override the
    spec's ``[solver]`` options. gn, lm and trf solve a spec with units in characteristic units
    (:mod:`synth.scaling`); the result is in the model's own units either way. ``model`` may be a
    compiled :class:`Problem` (``model.compile()``) to solve it again without rebuilding it.
    """
    from .arguments import model_arg
    from .errors import SpecError
    from .motion import METHOD, switches, synthesize_on_motion
    from .spec_options import SOLVER_KEYS, solver_values

    model_arg(model, "synthesize.model", (Problem,))
    # the API's options get the spec's checks (max_iter="10" was a TypeError deep in the solver)
    options = {**options, **solver_values({k: v for k, v in options.items() if k in SOLVER_KEYS},
                                          "synthesize.")}

    # an already compiled problem is solved as it is (no rebuilding: compiling the paper
    # five-link costs a third of its solve)
    compiled = model if isinstance(model, Problem) else None
    model = compiled.model if compiled is not None else model
    spec_opts = dict(model.meta.get("solver", {}))
    spec_opts.pop("continuation", None)
    where = "--method" if method is not None else "solver.method"
    chosen = method or spec_opts.pop("method", None)
    spec_opts.pop("method", None)
    on = switches(model)
    chosen = chosen or (METHOD if on else "gn")
    if chosen == METHOD:
        if not on:
            raise SpecError(where, "'motion' needs a motion-strategy switch ([analysis] start = "
                            "\"kinematic\", poses = \"analysis\", motion_check, or [solver] "
                            "continuation) and a coordinate drive")
        return synthesize_on_motion(model, **{**spec_opts, **options})
    if chosen not in METHODS:
        raise SpecError(where, f"unknown method {chosen!r}; known: {', '.join([*METHODS, METHOD])}")
    if on:
        raise SpecError(where, f"{chosen!r} would ignore {', '.join(on)}: this spec is solved by the "
                        f"motion strategy (method \"motion\")")
    # solved in characteristic units (lengths ÷ the mechanism's size), answered in the model's own
    from .scaling import solve_model

    return solve_model(model, method=chosen, problem=compiled, **{**spec_opts, **options})
