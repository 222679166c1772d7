"""Levenberg-Marquardt with Marquardt scaling and Nielsen's damping update; bounds by projection."""

from __future__ import annotations

import numpy as np

from .common import DENSE_LIMIT, Trace, dense_normal, dense_solve, normal_step, predicted_reduction, project
from .result import RawResult


def levenberg_marquardt(problem, x0: np.ndarray, *, max_iter: int = 500, tau: float = 1e-3,
                        cost_tol: float = 1e-24, ftol: float = 1e-12,
                        xtol: float = 1e-12) -> RawResult:
    """Minimise ΦᵀΦ; ``tau`` sets the initial damping relative to diag(JᵀJ). A ``problem`` with
    ``hard_rows`` takes the damped constrained step and restores its trial point onto the
    constraints (:mod:`synth.solvers.constrained`)."""
    lo, hi = problem.lower, problem.upper
    x = project(np.asarray(x0, float).copy(), lo, hi)
    r = problem.residual(x)
    f = float(r @ r)
    trace = Trace()
    trace.add(x, f)
    if not np.isfinite(f):
        return RawResult(x=x, status=-1, message=f"ΦᵀΦ = {f} at the start", iterations=0,
                         trace=trace, method="lm", stop_reason="diverged")
    mu, nu = tau, 2.0
    status, message, stop = 0, f"not converged in {max_iter} iterations", "max_iter"
    it = 0
    # small systems are solved dense (normal_step): skip building a sparse matrix for them
    jac = problem.jacobian_dense if hasattr(problem, "jacobian_dense") \
        and problem.nx <= DENSE_LIMIT else problem.jacobian
    J = jac(x)
    structure = getattr(problem, "block_structure", None)
    dense = problem.nx <= DENSE_LIMIT
    hard = getattr(problem, "hard_rows", None)
    predict = getattr(problem, "predicted_reduction", predicted_reduction)
    normal = None  # (JᵀJ, Jᵀr, Gauss-Newton step, its predicted decrease) at the current x
    for it in range(1, max_iter + 1):
        if f <= cost_tol:
            status, message, stop, it = 1, "ΦᵀΦ ≤ cost_tol", "solved", it - 1
            break
        # J and r change only when a step is accepted: a refused step re-uses the normal
        # equations and the Gauss-Newton test (the same numbers as forming them again)
        if normal is None:
            try:
                if hard is not None:
                    A = None
                    dx_gn, g = problem.step(x, J, r)
                elif dense:
                    A, g = dense_normal(J, r)
                    dx_gn = dense_solve(A, g)
                else:
                    A = None
                    dx_gn, g = normal_step(J, r, structure=structure)
            except np.linalg.LinAlgError as e:
                status, message, stop = -1, f"iteration {it}: {e}", "singular"
                break
            normal = (A, g, dx_gn, predict(J, g, dx_gn))
        A, g, dx_gn, pred_gn = normal
        if pred_gn <= ftol * f:
            status, message, stop, it = (2, "stationary: Gauss-Newton step predicts no decrease",
                                         "stationary", it - 1)
            break
        try:
            if hard is not None:
                dx = problem.step(x, J, r, damping=mu)[0]
            elif dense:
                dx = dense_solve(A, g, damping=mu)
            else:
                dx = normal_step(J, r, damping=mu, structure=structure)[0]
        except np.linalg.LinAlgError as e:
            status, message, stop = -1, f"iteration {it}: {e}", "singular"
            break
        xt = project(x + dx, lo, hi)
        rt = problem.residual(xt)
        # the model's decrease for the step itself: a restoration onto the constraints is a
        # correction of second order, which the linear model cannot predict
        pred = predict(J, g, xt - x)
        if hard is not None:
            XT, RT = problem.restore(xt[None], rt[None])
            FT = np.einsum("ij,ij->i", RT, RT)
            FT[~np.isfinite(FT)] = np.inf
            k = int(np.argmin(FT))
            xt, rt = XT[k], RT[k]
        ft = float(rt @ rt)
        rho = (f - ft) / pred if pred > 0 else -1.0
        if np.isfinite(ft) and rho > 0:
            step = np.linalg.norm(xt - x)
            x, r, f = xt, rt, ft
            trace.add(x, f)
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if step <= xtol * (xtol + np.linalg.norm(x)):
                status, message, stop = 3, f"step {step:.2g} below xtol", "small_step"
                break
            J = jac(x)
            normal = None
        else:
            mu *= nu
            nu *= 2.0
            if mu > 1e16:
                status, message, stop = (-1, f"iteration {it}: damping grew past 1e16 without a decrease",
                                         "damping_limit")
                break
    return RawResult(x=x, status=status, message=message, iterations=it, trace=trace,
                     method="lm", stop_reason=stop)
