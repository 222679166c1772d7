"""Gauss-Newton as in the paper (eqs 30-33, §3.4).

Each increment solves the normal equations; its norm is limited to a fraction of the norm of the
initial solution vector (the paper's 10 %), and Fig. 7's line search evaluates ΦᵀΦ at equally spaced
points along the increment and keeps the best. Bounds are kept by projection.
"""

from __future__ import annotations

import numpy as np

from . import blocks, compiled
from .common import DENSE_LIMIT, Trace, normal_step, predicted_reduction, project
from .newton import Stop, newton, norm2, sum_squares
from .result import RawResult


def gauss_newton(problem, x0: np.ndarray, *, max_iter: int = 200, step_fraction: float = 0.1,
                 line_search_points: int = 10, cost_tol: float = 1e-24, ftol: float = 1e-12,
                 xtol: float = 1e-12, kernel: str | None = None) -> RawResult:
    """Minimise ΦᵀΦ of ``problem`` from ``x0`` (the iteration and its stopping rules:
    :func:`synth.solvers.newton.newton`).

    step_fraction
        Cap on ‖Δx‖ as a fraction of ‖x₀‖ (0 or None: no cap).
    line_search_points
        Trial points t = k/n, k = 1..n along the increment (1: plain Gauss-Newton).
    cost_tol
        ΦᵀΦ at or below this ends the iteration as solved.
    ftol
        Converged when the full Gauss-Newton step predicts a relative decrease below ftol
        (a least-squares minimum that is not zero).
    xtol
        Converged when the step taken is below xtol·(xtol + ‖x‖).
    kernel
        ``"numpy"``, ``"compiled"`` or ``"auto"`` (default: ``NATSYNTH_KERNEL``, else numpy): the
        compiled twin of this iteration (:mod:`synth.solvers.compiled`) for a fully fused dense
        problem; the result's ``kernel`` says which ran.

    A ``problem`` with ``hard_rows`` (:class:`synth.solvers.constrained.Constrained`) takes its
    constrained step (those rows exact, the rest fitted) in place of the normal equations, and
    restores its trial points onto the constraints before the line search compares them.
    """
    x = project(np.asarray(x0, float).copy(), problem.lower, problem.upper)
    cap = step_fraction * max(norm2(x), 1e-300) if step_fraction else np.inf
    choice = compiled.selected(kernel)
    fast = compiled.eligible(problem)
    if fast and compiled.wanted(choice):
        out = compiled.run_gn(problem, x, max_iter=max_iter, line_search_points=line_search_points,
                              cost_tol=cost_tol, ftol=ftol, xtol=xtol, cap=cap)
        if out is not None:
            xf, status, message, iterations, tr, stop = out
            return RawResult(x=xf, status=status, message=message, iterations=iterations, trace=tr,
                             method="gn", stop_reason=stop, kernel="compiled")
    loop = blocks.view(problem, choice)  # a large fused problem's Φ and J compiled, when selected
    out = blocks.run_gn(loop, x, max_iter=max_iter, line_search_points=line_search_points,
                        cost_tol=cost_tol, ftol=ftol, xtol=xtol, cap=cap)  # its whole loop compiled
    if out is not None:
        xf, status, message, iterations, tr, stop = out
        return RawResult(x=xf, status=status, message=message, iterations=iterations, trace=tr,
                         method="gn", stop_reason=stop, kernel="compiled")
    trace = Trace()
    res = newton(loop.residual, x, gn_step(loop, choice), search=_LineSearch(loop, line_search_points),
                 measure=sum_squares, tol=cost_tol, max_iter=max_iter, ftol=ftol, xtol=xtol, cap=cap,
                 record=trace.add)
    return RawResult(x=res.x, status=res.status, message=res.message, iterations=res.iterations,
                     trace=trace, method="gn", stop_reason=res.stop,
                     kernel="numpy" if loop is problem else "compiled")


def dense_jacobian(problem):
    """The problem's Jacobian function: dense for small systems (normal_step solves them dense:
    building a sparse matrix for them is wasted), sparse else."""
    return problem.jacobian_dense if hasattr(problem, "jacobian_dense") \
        and problem.nx <= DENSE_LIMIT else problem.jacobian


def gn_step(problem, kernel: str | None = None):
    """The Gauss-Newton step rule: the normal equations (block elimination when the problem has
    the structure, by numpy or the compiled kernel as ``kernel`` selects: :mod:`.blocks`), or a
    constrained problem's own step; the prediction is the linear model's."""
    jac = dense_jacobian(problem)
    structure = blocks.structure_for(problem, kernel)
    hard = getattr(problem, "hard_rows", None)
    predict = getattr(problem, "predicted_reduction", predicted_reduction)

    def step(x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, float]:
        J = jac(x)
        dx, g = normal_step(J, r, structure=structure) if hard is None else problem.step(x, J, r)
        return dx, predict(J, g, dx)
    return step


class _LineSearch:
    """Fig. 7: ΦᵀΦ at n equally spaced points along the increment, the best kept; the span is
    shrunk (÷ n, up to four times) when none decreased it."""

    def __init__(self, problem, line_search_points: int) -> None:
        self.problem = problem
        lo, hi = problem.lower, problem.upper
        self.n = n = max(int(line_search_points), 1)
        self.batched = batched = hasattr(problem, "residuals")
        # projection onto unbounded limits is the identity: skip its two array passes per trial
        self.bounded = bounded = bool(np.isfinite(lo).any() or np.isfinite(hi).any())
        # along a line (no bounds to project on) the trial residuals of a polynomial kernel come
        # from one polynomial in t; otherwise the trial points are evaluated (and the best kept)
        self.along = problem.residuals_along if batched and not bounded \
            and getattr(problem, "polynomial_line", False) else None
        self.hard = getattr(problem, "hard_rows", None)
        self.ts = np.arange(1, n + 1)[:, None] / n

    def __call__(self, x: np.ndarray, r: np.ndarray, f: float, dx: np.ndarray):
        best = (f, None, None)
        span = 1.0
        for _ in range(4):  # shrink the span if no trial point decreased ΦᵀΦ
            best = self._batched(x, dx, span, best) if self.batched else self._each(x, dx, span, best)
            if best[1] is not None:
                return best[1], best[2], best[0]
            span /= self.n
        return Stop("line_search_failed", "no trial point along the increment decreased ΦᵀΦ")

    def _batched(self, x: np.ndarray, dx: np.ndarray, span: float, best: tuple) -> tuple:
        """All n trial points in one vectorised evaluation."""
        p, ts = self.problem, self.ts
        if self.along is None:
            XT = x + (ts * span) * dx
            if self.bounded:
                XT = project(XT, p.lower, p.upper)
            RT = p.residuals(XT)
            if self.hard is not None:
                XT, RT = p.restore(XT, RT)
        else:
            RT = self.along(x, dx, (ts * span).ravel())
        FT = np.einsum("ij,ij->i", RT, RT)
        FT[~np.isfinite(FT)] = np.inf
        k = int(np.argmin(FT))  # first of the smallest, as the loop of _each keeps
        if FT[k] >= best[0]:
            return best
        if self.along is None:
            return float(FT[k]), XT[k], RT[k]
        # the accepted point's residual evaluated directly, not from the polynomial
        xb = x + (ts[k, 0] * span) * dx
        rb = p.residual(xb)
        return float(rb @ rb), xb, rb

    def _each(self, x: np.ndarray, dx: np.ndarray, span: float, best: tuple) -> tuple:
        p, n = self.problem, self.n
        for k in range(1, n + 1):
            xt = project(x + (k / n) * span * dx, p.lower, p.upper)
            rt = p.residual(xt)
            ft = float(rt @ rt)
            if np.isfinite(ft) and ft < best[0]:
                best = (ft, xt, rt)
        return best
