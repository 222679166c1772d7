"""The one public front for synthesis: :func:`synthesize` (model) and :func:`solve` (problem)."""

from __future__ import annotations

import inspect
from dataclasses import asdict
from typing import Any

import numpy as np

from .model import Model
from .outcome import DEFAULT_TOL, GOALS, assess
from .problem import Problem
from .result import STOP_OF_STATUS, SynthesisResult, rank_report
from .solvers import METHODS


def solve(problem: Problem, x0: np.ndarray | None = None, method: str = "gn",
          goal: str = "exact", tol: float = DEFAULT_TOL, **options: Any) -> SynthesisResult:
    """Minimise ΦᵀΦ over all precision-point coordinates and free design variables at once.

    method
        ``"gn"`` (paper: Gauss-Newton, step limit, line search), ``"lm"``
        (Levenberg-Marquardt) or ``"trf"`` (scipy trust-region reflective, true bounds).
    goal
        ``"exact"`` (every hard equation must hold) or ``"least_squares"`` (a stationary
        compromise of more equations than unknowns is accepted, reported per target).
    tol
        Relative tolerance of a hard row (see :mod:`synth.outcome`).
    options
        Passed to the method (e.g. ``step_fraction``, ``line_search_points``, ``max_iter``).
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    if goal not in GOALS:
        raise ValueError(f"unknown goal {goal!r}; known: {', '.join(GOALS)}")
    x0 = problem.x0 if x0 is None else np.asarray(x0, float)
    f0 = problem.cost(x0)
    raw = METHODS[method](problem, x0, **_options_for(method, options))
    x = _canonical_signs(problem, raw.x)
    report = problem.report(x)
    n_inst = len(problem.instances)
    rank = rank_report(problem, x)
    stop = raw.stop_reason or STOP_OF_STATUS.get(raw.status, "failed")
    return SynthesisResult(
        x=x, status=raw.status, message=raw.message, method=raw.method,
        iterations=raw.iterations, objective_initial=f0, objective_final=problem.cost(x),
        design_initial=problem.design_values(x0), design=problem.design_values(x),
        coordinates=problem.coordinates(x),
        constraints=[asdict(c) for c in report[:n_inst]],
        checks=[asdict(c) for c in report[n_inst:]],
        rank=rank, history=raw.trace.x, cost_history=raw.trace.cost,
        stop_reason=stop, goal=goal, assessment=assess(problem, x, stop, goal, tol, rank))


def _canonical_signs(problem: Problem, x: np.ndarray) -> np.ndarray:
    """Squared-distance constraints define a length only up to its sign: report |L| for design
    variables that appear nowhere else (the objective is unchanged)."""
    from .constraints import Distance

    uses: dict[int, bool] = {}
    for inst in problem.instances + problem.checks:
        for a, ix in enumerate(inst.index):
            for i in np.unique(ix[ix < problem.nx]):
                if i >= problem.layout.n_q:
                    ok = isinstance(inst.kind, Distance) and a == 2
                    uses[int(i)] = uses.get(int(i), True) and ok
    x = x.copy()
    for i, only_sq in uses.items():
        if only_sq and x[i] < 0 and problem.lower[i] <= -x[i] <= problem.upper[i]:
            x[i] = -x[i]
    return x


def _options_for(method: str, options: dict[str, Any]) -> dict[str, Any]:
    """Options of ``method``; options that only another method knows (e.g. the Gauss-Newton step
    limit of a spec run with ``--method trf``) are dropped, unknown ones are an error."""
    accepted = set(inspect.signature(METHODS[method]).parameters)
    known = set().union(*(inspect.signature(f).parameters for f in METHODS.values()))
    unknown = set(options) - known
    if unknown:
        raise ValueError(f"unknown solver option(s): {', '.join(sorted(unknown))}")
    return {k: v for k, v in options.items() if k in accepted}


def synthesize(model: Model, method: str = "gn", **options: Any) -> SynthesisResult:
    """Compile ``model`` and :func:`solve` it from its initial values."""
    return solve(model.compile(), method=method, **options)
