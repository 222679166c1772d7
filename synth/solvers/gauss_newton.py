"""Gauss-Newton as in the paper (eqs 30-33, §3.4).

Each increment solves the normal equations; its norm is limited to a fraction of the norm of the
initial solution vector (the paper's 10 %), and Fig. 7's line search evaluates ΦᵀΦ at equally spaced
points along the increment and keeps the best. Bounds are kept by projection.
"""

from __future__ import annotations

import math

import numpy as np

from .common import DENSE_LIMIT, Trace, normal_step, predicted_reduction, project
from .result import RawResult


def _norm(v: np.ndarray) -> float:
    """‖v‖₂ as numpy.linalg.norm computes it for a vector (√(v·v)), without its dispatch."""
    return math.sqrt(float(v @ v))


def gauss_newton(problem, x0: np.ndarray, *, max_iter: int = 200, step_fraction: float = 0.1,
                 line_search_points: int = 10, cost_tol: float = 1e-24, ftol: float = 1e-12,
                 xtol: float = 1e-12) -> RawResult:
    """Minimise ΦᵀΦ of ``problem`` from ``x0``.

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

    A ``problem`` with ``hard_rows`` (:class:`synth.solvers.constrained.Constrained`) takes its
    constrained step (those rows exact, the rest fitted) in place of the normal equations, and
    restores its trial points onto the constraints before the line search compares them.
    """
    lo, hi = problem.lower, problem.upper
    x = project(np.asarray(x0, float).copy(), lo, hi)
    r = problem.residual(x)
    f = float(r @ r)
    trace = Trace()
    trace.add(x, f)
    if not np.isfinite(f):
        return RawResult(x=x, status=-1, message=f"ΦᵀΦ = {f} at the start", iterations=0,
                         trace=trace, method="gn", stop_reason="diverged")
    cap = step_fraction * max(_norm(x), 1e-300) if step_fraction else np.inf
    n = max(int(line_search_points), 1)
    status, message, stop = 0, f"not converged in {max_iter} iterations", "max_iter"
    it = 0
    structure = getattr(problem, "block_structure", None)
    hard = getattr(problem, "hard_rows", None)
    predict = getattr(problem, "predicted_reduction", predicted_reduction)
    batched = hasattr(problem, "residuals")
    # projection onto unbounded limits is the identity: skip its two array passes per trial
    bounded = bool(np.isfinite(lo).any() or np.isfinite(hi).any())
    # along a line (no bounds to project on) the trial residuals of a polynomial kernel come
    # from one polynomial in t; otherwise the trial points are evaluated (and the best kept)
    along = problem.residuals_along if batched and not bounded and getattr(problem, "polynomial_line", False) \
        else None
    ts = np.arange(1, n + 1)[:, None] / n
    # small systems are solved dense (normal_step): skip building a sparse matrix for them
    jac = problem.jacobian_dense if hasattr(problem, "jacobian_dense") \
        and problem.nx <= DENSE_LIMIT else problem.jacobian
    for it in range(1, max_iter + 1):
        if f <= cost_tol:
            status, message, stop, it = 1, "ΦᵀΦ ≤ cost_tol", "solved", it - 1
            break
        J = jac(x)
        try:
            dx, g = normal_step(J, r, structure=structure) if hard is None else problem.step(x, J, r)
        except np.linalg.LinAlgError as e:
            status, message, stop = -1, f"iteration {it}: {e}", "singular"
            break
        pred = predict(J, g, dx)
        if pred <= ftol * f:
            status, message, stop, it = 2, (f"stationary: Gauss-Newton step predicts a relative "
                                            f"decrease of {pred / f:.2g}"), "stationary", it - 1
            break
        norm = _norm(dx)
        if norm > cap:
            dx *= cap / norm
        best_f, best_x, best_r = f, None, None
        span = 1.0
        for _ in range(4):  # shrink the span if no trial point decreased ΦᵀΦ
            if batched:  # all n trial points in one vectorised evaluation
                if along is None:
                    XT = x + (ts * span) * dx
                    if bounded:
                        XT = project(XT, lo, hi)
                    RT = problem.residuals(XT)
                    if hard is not None:
                        XT, RT = problem.restore(XT, RT)
                else:
                    RT = along(x, dx, (ts * span).ravel())
                FT = np.einsum("ij,ij->i", RT, RT)
                FT[~np.isfinite(FT)] = np.inf
                k = int(np.argmin(FT))  # first of the smallest, as the loop below keeps
                if FT[k] < best_f:
                    if along is None:
                        best_f, best_x, best_r = float(FT[k]), XT[k], RT[k]
                    else:  # the accepted point's residual evaluated directly, not from the polynomial
                        best_x = x + (ts[k, 0] * span) * dx
                        best_r = problem.residual(best_x)
                        best_f = float(best_r @ best_r)
            else:
                for k in range(1, n + 1):
                    xt = project(x + (k / n) * span * dx, lo, hi)
                    rt = problem.residual(xt)
                    ft = float(rt @ rt)
                    if np.isfinite(ft) and ft < best_f:
                        best_f, best_x, best_r = ft, xt, rt
            if best_x is not None:
                break
            span /= n
        if best_x is None:
            status, message, stop = -1, (f"iteration {it}: no trial point along the increment "
                                         "decreased ΦᵀΦ"), "line_search_failed"
            break
        d = best_x - x
        step = _norm(d)
        x, r, f = best_x, best_r, best_f
        trace.add(x, f)
        if step <= xtol * (xtol + _norm(x)):
            status, message, stop = 3, f"step {step:.2g} below xtol", "small_step"
            break
    return RawResult(x=x, status=status, message=message, iterations=it, trace=trace,
                     method="gn", stop_reason=stop)
