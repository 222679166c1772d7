"""Trust-region reflective via scipy.optimize.least_squares with our sparse analytic Jacobian.

scipy already does bounded trust-region least squares well; we give it the exact sparse Jacobian
so it never differences, and translate its status into ours.
"""

from __future__ import annotations

import numpy as np

from ..result import RawResult
from .common import Trace


def trf(problem, x0: np.ndarray, *, max_iter: int = 500, ftol: float = 1e-14,
        xtol: float = 1e-14, gtol: float = 1e-14, cost_tol: float = 1e-24) -> RawResult:
    from scipy.optimize import least_squares  # deferred: importing scipy.optimize costs ~0.3 s

    lo, hi = problem.lower, problem.upper
    x0 = np.minimum(np.maximum(np.asarray(x0, float), lo), hi)
    trace = Trace()
    trace.add(x0, problem.cost(x0))
    # keep strictly inside the bounds: trf requires it
    inside = x0.copy()
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    inside = np.where(inside <= lo, lo + 1e-10 * span, inside)
    inside = np.where(inside >= hi, hi - 1e-10 * span, inside)
    sol = least_squares(problem.residual, inside, jac=problem.jacobian, bounds=(lo, hi),
                        method="trf", x_scale="jac", ftol=ftol, xtol=xtol, gtol=gtol,
                        max_nfev=max_iter, tr_solver="lsmr")
    f = problem.cost(sol.x)
    trace.add(sol.x, f)
    if f <= cost_tol:
        status, message = 1, f"ΦᵀΦ = {f:.3g} ≤ cost_tol"
    elif sol.status > 0:
        status, message = 2, f"scipy least_squares: {sol.message}"
    elif sol.status == 0:
        status, message = 0, f"scipy least_squares: {sol.message}"
    else:
        status, message = -1, f"scipy least_squares: {sol.message}"
    return RawResult(x=sol.x, status=status, message=message, iterations=int(sol.nfev),
                     trace=trace, method="trf")
