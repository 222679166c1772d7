"""Trust-region reflective via scipy.optimize.least_squares with our analytic Jacobian.

scipy already does bounded trust-region least squares well; we give it the exact Jacobian so it
never differences, and translate its status into ours. Up to :data:`DENSE_LIMIT` unknowns the
Jacobian is dense and the trust-region subproblem is solved exactly (``tr_solver="exact"``):
scipy's iterative lsmr subproblem on these small, often rank-deficient systems stalled (wiper
stage 1: 500 evaluations, ΦᵀΦ 6.5e-8; dense exact: 7). Larger problems keep the sparse Jacobian
with lsmr run to tight tolerances (``lsmr_tol``, more inner iterations), which converges there.
"""

from __future__ import annotations

import numpy as np

from .common import DENSE_LIMIT, Trace
from .result import RawResult

#: scipy's status → (ours, stop reason): 1 gtol (gradient vanished), 2 ftol (no cost decrease),
#: 3 xtol (step too small), 4 ftol and xtol; 0 max_nfev; -1 improper input
_SCIPY = {1: (2, "stationary"), 2: (2, "stationary"), 3: (3, "small_step"), 4: (3, "small_step"),
          0: (0, "max_iter"), -1: (-1, "failed")}


def trf(problem, x0: np.ndarray, *, max_iter: int = 500, ftol: float = 1e-14,
        xtol: float = 1e-14, gtol: float = 1e-14, cost_tol: float = 1e-24) -> RawResult:
    from scipy.optimize import least_squares  # deferred: importing scipy.optimize costs ~0.3 s

    lo, hi = problem.lower, problem.upper
    x0 = np.minimum(np.maximum(np.asarray(x0, float), lo), hi)
    trace = Trace()
    f0 = problem.cost(x0)
    trace.add(x0, f0)
    if not np.isfinite(f0):  # scipy would raise; a residual that is not finite is a failed start
        return RawResult(x=x0, status=-1, message=f"ΦᵀΦ = {f0} at the start", iterations=0,
                         trace=trace, method="trf", stop_reason="diverged")
    # keep strictly inside the bounds: trf requires it
    inside = x0.copy()
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    inside = np.where(inside <= lo, lo + 1e-10 * span, inside)
    inside = np.where(inside >= hi, hi - 1e-10 * span, inside)
    # small problems (and one unknown, where lsmr's 2-D subspace fails): dense, exact subproblem
    dense = problem.nx <= DENSE_LIMIT
    m = getattr(problem, "m", None)
    m = problem.residual(x0).size if m is None else m
    if dense:
        dense_jac = getattr(problem, "jacobian_dense", None) or (lambda x: problem.jacobian(x).toarray())

        def jac(x):
            return np.atleast_2d(dense_jac(x))
        # x_scale "jac" divides by the column norms; with fewer equations than unknowns the
        # weakly constrained directions then get huge steps (paper five-link: 282 evaluations
        # instead of 181, past the spec's max_iter 200), so unit scaling there
        solver_opts = {"tr_solver": "exact", "x_scale": "jac" if m >= problem.nx else 1.0}
    else:
        jac = problem.jacobian
        solver_opts = {"tr_solver": "lsmr", "x_scale": "jac", "tr_options": {"atol": 1e-14, "btol": 1e-14,
                                                           "maxiter": 4 * problem.nx}}
    try:
        sol = least_squares(problem.residual, inside, jac=jac, bounds=(lo, hi),
                            method="trf", ftol=ftol, xtol=xtol, gtol=gtol,
                            max_nfev=max_iter, **solver_opts)
    except ValueError as e:  # scipy refuses a Jacobian or residual that is not finite
        return RawResult(x=x0, status=-1, message=f"scipy least_squares: {e}", iterations=0,
                         trace=trace, method="trf", stop_reason="failed")
    f = problem.cost(sol.x)
    trace.add(sol.x, f)
    if f <= cost_tol:
        status, stop, message = 1, "solved", "ΦᵀΦ ≤ cost_tol"
    else:
        status, stop = _SCIPY.get(int(sol.status), (-1, "failed"))
        message = f"scipy least_squares: {sol.message}"
    return RawResult(x=sol.x, status=status, message=message, iterations=int(sol.nfev),
                     trace=trace, method="trf", stop_reason=stop)
