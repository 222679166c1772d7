"""Levenberg-Marquardt with Marquardt scaling and Nielsen's damping update; bounds by projection."""

from __future__ import annotations

import numpy as np

from .common import DENSE_LIMIT, Trace, dense_normal, dense_solve, normal_step, predicted_reduction, project
from .newton import Stop, newton, sum_squares
from .result import RawResult


def levenberg_marquardt(problem, x0: np.ndarray, *, max_iter: int = 500, tau: float = 1e-3,
                        cost_tol: float = 1e-24, ftol: float = 1e-12,
                        xtol: float = 1e-12) -> RawResult:
    """Minimise ΦᵀΦ; ``tau`` sets the initial damping relative to diag(JᵀJ). A ``problem`` with
    ``hard_rows`` takes the damped constrained step and restores its trial point onto the
    constraints (:mod:`synth.solvers.constrained`). The iteration and its stopping rules:
    :func:`synth.solvers.newton.newton`; the damping is this module's step rule."""
    x = project(np.asarray(x0, float).copy(), problem.lower, problem.upper)
    trace = Trace()
    rule = _Damped(problem, tau)
    res = newton(problem.residual, x, rule.step, search=rule.search, measure=sum_squares, tol=cost_tol,
                 max_iter=max_iter, ftol=ftol, xtol=xtol, record=trace.add,
                 messages={"stationary": "stationary: Gauss-Newton step predicts no decrease"})
    return RawResult(x=res.x, status=res.status, message=res.message, iterations=res.iterations,
                     trace=trace, method="lm", stop_reason=res.stop)


class _Damped:
    """The damped step (JᵀJ + μD) Δx = −Jᵀr and Nielsen's update of μ from the ratio ρ of the
    actual to the predicted decrease; a refused step (ρ ≤ 0) raises μ and is tried again."""

    def __init__(self, problem, tau: float) -> None:
        self.problem = problem
        self.mu, self.nu = tau, 2.0
        # small systems are solved dense (normal_step): skip building a sparse matrix for them
        self.jac = problem.jacobian_dense if hasattr(problem, "jacobian_dense") \
            and problem.nx <= DENSE_LIMIT else problem.jacobian
        self.structure = getattr(problem, "block_structure", None)
        self.dense = problem.nx <= DENSE_LIMIT
        self.hard = getattr(problem, "hard_rows", None)
        self.predict = getattr(problem, "predicted_reduction", predicted_reduction)
        self.J = None
        self.normal = None  # (JᵀJ, Jᵀr, Gauss-Newton step, its predicted decrease) at the current x

    def step(self, x: np.ndarray, r: np.ndarray):
        """The damped step (deferred) and the Gauss-Newton step's prediction, the stationarity test."""
        # J and r change only when a step is accepted: a refused step re-uses the normal
        # equations and the Gauss-Newton test (the same numbers as forming them again)
        if self.normal is None:
            p, J = self.problem, self.jac(x)
            if self.hard is not None:
                A = None
                dx_gn, g = p.step(x, J, r)
            elif self.dense:
                A, g = dense_normal(J, r)
                dx_gn = dense_solve(A, g)
            else:
                A = None
                dx_gn, g = normal_step(J, r, structure=self.structure)
            self.J, self.normal = J, (A, g, dx_gn, self.predict(J, g, dx_gn))
        return (lambda: self._damped(x, r)), self.normal[3]

    def _damped(self, x: np.ndarray, r: np.ndarray) -> np.ndarray:
        A, g = self.normal[:2]
        if self.hard is not None:
            return self.problem.step(x, self.J, r, damping=self.mu)[0]
        if self.dense:
            return dense_solve(A, g, damping=self.mu)
        return normal_step(self.J, r, damping=self.mu, structure=self.structure)[0]

    def search(self, x: np.ndarray, r: np.ndarray, f: float, dx: np.ndarray):
        p = self.problem
        xt = project(x + dx, p.lower, p.upper)
        rt = p.residual(xt)
        # the model's decrease for the step itself: a restoration onto the constraints is a
        # correction of second order, which the linear model cannot predict
        pred = self.predict(self.J, self.normal[1], xt - x)
        if self.hard is not None:
            XT, RT = p.restore(xt[None], rt[None])
            FT = np.einsum("ij,ij->i", RT, RT)
            FT[~np.isfinite(FT)] = np.inf
            k = int(np.argmin(FT))
            xt, rt = XT[k], RT[k]
        ft = float(rt @ rt)
        rho = (f - ft) / pred if pred > 0 else -1.0
        if np.isfinite(ft) and rho > 0:
            self.mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            self.nu = 2.0
            self.normal = None
            return xt, rt, ft
        self.mu *= self.nu
        self.nu *= 2.0
        if self.mu > 1e16:
            return Stop("damping_limit", "damping grew past 1e16 without a decrease")
        return None
