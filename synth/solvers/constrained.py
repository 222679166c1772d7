"""Least squares that keeps the mechanism exact: minimise ‖W f(x)‖² subject to g(x) = 0.

Why. A least-squares compromise (``goal = "least_squares"``) of more requirements than a mechanism
can meet must trade *requirements* against each other, never the mechanism: the geometric rows g
(rigid lengths, joints, guards) are facts of the design, the fitted rows f (functional rows, rows
with a tolerance of their own, soft rows) are what it may miss. Minimising ΦᵀΦ of both with
weights makes the trade a matter of weight scales (the README's ``[[joint]]`` form took no weight,
so a fit gave geometry away and the design no longer assembled); here it is not a weight at all.

How. Gauss-Newton on the linearised problem (the paper's §3.4 iteration: the one loop and its
stopping rules, :func:`.newton.newton`, with the step rules of :mod:`.gauss_newton` and
:mod:`.levenberg_marquardt`): each step solves

    min ‖f + F Δx‖²   subject to   g + G Δx = 0,

by the null space of G = ∂g/∂x (its SVD; redundant geometric rows such as sin/cos pairs only lower
its rank): Δx = Δx_g + N y with Δx_g = −G⁺g the least-norm step onto the linearised constraints and
y from the fitted rows' normal equations on the null space N, (NᵀFᵀFN + μD + εI) y = −NᵀFᵀ(f + FΔx_g)
(μ: Levenberg-Marquardt's damping; Marquardt's D and the floor ε as :func:`.common.dense_solve`).
At a stationary point g = 0 (each step meets the linearised constraints: Newton's rate on g) and
the fitted rows' gradient is orthogonal to the constraint manifold — the KKT point of the
constrained problem, whatever the weights of the geometric rows.

The path stays on the constraints: every trial point of the line search (and LM's trial step) is
corrected (:meth:`Constrained.restore`: onto the constraints, and by SQP's second-order
correction) and brought onto them by Newton steps on the geometric rows alone, so the methods
compare mechanisms that assemble by their fit. The merit they read is ΦᵀΦ with the geometric rows
weighted :data:`MERIT` × the heaviest weight of any row; it matters only for the start, which
need not assemble. The stationarity test reads the constrained model's own predicted decrease
(:meth:`Constrained.predicted_reduction`), and the last iterate is settled onto the constraints
to rounding. Without the corrections the curvature of the rows along a step reads as a loss and
the line search cuts every step to a fraction.

Which rows are exact: the verdict's hard rows (:func:`synth.solvers.outcome.instance_roles`, so the rows
the fit keeps exact are the rows the verdict requires) and the drive's own rows without a
tolerance (:func:`synth.core.drive.input_instances`: a function generator's input angles are the
function's argument; fitted with a heavy weight instead, they made the problem so stiff that
Gauss-Newton crawled, 171 iterations for the six-pair four-bar at weight 1e3, 6 exact).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .common import lu_solve, regularised
from .newton import Stop, newton

#: weight of a geometric row in the merit, relative to the heaviest weight of any row: it matters
#: only until the first accepted step (the start need not assemble; every later iterate does)
MERIT = 1.0
#: the same for scipy's trf, which minimises the merit itself before the constrained iteration
#: finishes: a light weight keeps its problem well scaled (measured on the two textbook fits, the
#: 5-pair four-bar and the collapsing one: 15-31 evaluations and finishing steps at 1e-3, 14-505
#: at 1, its 500 limit hit twice), the finish makes the rows exact anyway
TRF_MERIT = 1e-3
#: Newton steps of a point onto the constraints (it converges quadratically from a trial point)
SETTLE_ITERATIONS = 6
#: an unknown this close to a bound (relative to max(1, |x|)) is at it (trf stops a rounding off)
AT_BOUND = 1e-12
#: singular values of G below this fraction of the largest are redundancy, not constraints
RANK_RTOL = 1e-10


def split_rows(problem: Any) -> np.ndarray | None:
    """Mask of ``problem``'s residual rows that stay exact, or None when there is nothing to split
    (no row is fitted, or none is exact): then least squares is plain. Exact: the verdict's hard
    rows, and the drive's own rows without a tolerance of their own (a function generator's
    input angles: the function's argument, not a requirement to trade)."""
    from ..core.drive import input_instances
    from .outcome import instance_roles

    hard = np.zeros(problem.m, bool)
    fitted = False
    for sl, (_, role, _, tolerance), given in zip(problem.slices, instance_roles(problem),
                                                  input_instances(problem)):
        if role == "hard" or (given and tolerance is None):
            hard[sl] = True
        else:
            fitted = True
    return hard if fitted and hard.any() else None


class Constrained:
    """``problem`` as the methods see it in a constrained least squares: the residual and Jacobian
    with the geometric rows weighted for the merit (see the module docstring), ``hard_rows`` (the
    mask that tells a method to take :meth:`step` instead of the normal equations), and
    :meth:`restore`, the correction of trial points; bounds, sizes and the start are the
    problem's (the methods read nothing else)."""

    def __init__(self, problem: Any, hard: np.ndarray, merit: float = MERIT) -> None:
        self.problem = problem
        self.hard_rows = hard
        w = np.asarray(problem._weights, float)
        self.scale = np.where(hard, merit * float(w.max()) / w, 1.0)
        self.nx, self.m = problem.nx, problem.m
        self.lower, self.upper, self.x0 = problem.lower, problem.upper, problem.x0
        self._lin: Linearised | None = None

    def residual(self, x: np.ndarray) -> np.ndarray:
        return self.problem.residual(x) * self.scale

    def residuals(self, X: np.ndarray) -> np.ndarray:
        return self.problem.residuals(X) * self.scale

    def jacobian_dense(self, x: np.ndarray) -> np.ndarray:
        return self.problem.jacobian_dense(x) * self.scale[:, None]

    def jacobian(self, x: np.ndarray):
        import scipy.sparse as sp  # deferred: only a method that asks for a sparse J

        return sp.diags(self.scale) @ self.problem.jacobian(x)

    def cost(self, x: np.ndarray) -> float:
        r = self.residual(x)
        return float(r @ r)

    def step(self, x: np.ndarray, J: Any, r: np.ndarray, damping: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The constrained step at the iterate ``x`` (and Jᵀr of the merit, as
        :func:`.common.normal_step` returns). An unknown at a bound (within :data:`AT_BOUND`) that
        the step would push past it is held there and the step solved again on the rest
        (projecting it instead would leave the constraints the step was solved for)."""
        Jd = np.asarray(J) if isinstance(J, np.ndarray) else J.toarray()
        lin = Linearised(Jd, self.hard_rows, damping)
        dx = lin.solve(r)
        near = AT_BOUND * np.maximum(1.0, np.abs(x))
        held = ((x - self.lower <= near) & (dx < 0)) | ((self.upper - x <= near) & (dx > 0))
        if held.any():
            lin = Linearised(Jd, self.hard_rows, damping, free=~held)
            dx = lin.solve(r)
        if not np.all(np.isfinite(dx)):
            raise np.linalg.LinAlgError("constrained least-squares step is not finite")
        self._lin, self._r = lin, r
        return dx, Jd.T @ r

    def predicted_reduction(self, J: Any, g: np.ndarray, dx: np.ndarray) -> float:
        """What the linear model of the last :meth:`step` predicts for ``dx``: the violation of the
        geometric rows it removes plus the decrease of the fitted rows along the constraints
        (from the least-norm step onto them, so a fit that must give ground to reach the
        constraints is not read as having nothing left to gain, as the merit's own model would)."""
        Jd = np.asarray(J) if isinstance(J, np.ndarray) else J.toarray()
        r, h = self._r, self.hard_rows
        dxg = self._lin.onto_constraints(r)
        rg, rf = r[h] + Jd[h] @ dx, r[~h] + Jd[~h] @ dxg
        rd = r[~h] + Jd[~h] @ dx
        return float(r[h] @ r[h] - rg @ rg + rf @ rf - rd @ rd)

    def restore(self, X: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trial points ``X (T, nx)`` (residuals ``R``) as ``2T`` candidates on the constraints for
        the caller to pick the best of: each moved by the last step's −G⁺g, and each moved by
        that linearisation's whole step for its own residual (SQP's second-order correction),
        then each brought onto the constraints (:meth:`settle`). The line search so compares
        mechanisms that assemble, by their fit alone; without the corrections the curvature of
        the rows along a step — the geometric rows, and fitted rows whose weight makes them
        nearly exact (a function generator's input) — reads as a loss the merit refuses, and the
        line search cuts every step to a fraction. The first kind is safe far from the minimum,
        the second converges near it."""
        if self._lin is None:
            return X, R
        D = np.concatenate([self._lin.onto_constraints(R), self._lin.solve(R)])
        X = np.minimum(np.maximum(np.concatenate([X, X]) + D, self.lower), self.upper)
        R = self.residuals(X)
        out = [self._settled(x, r) for x, r in zip(X, R)]
        return np.array([o[0] for o in out]), np.array([o[1] for o in out])

    def settle(self, x: np.ndarray) -> np.ndarray:
        """``x`` moved onto the constraints (see :meth:`_settled`)."""
        return self._settled(x, self.residual(x))[0]

    def _settled(self, x: np.ndarray, r: np.ndarray, iterations: int = SETTLE_ITERATIONS
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(x, r) moved onto the constraints by least-norm Newton steps on the geometric rows alone
        (G⁺ at each point), until a step no longer shrinks them."""
        h = self.hard_rows

        def step(x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, None]:
            # a Jacobian that is not finite raises LinAlgError: x stays as it is
            return Linearised(self.jacobian_dense(x), h, fit=False).onto_constraints(r), None

        def search(x: np.ndarray, r: np.ndarray, gn: float, dx: np.ndarray):
            xt = np.minimum(np.maximum(x + dx, self.lower), self.upper)
            rt = self.residual(xt)
            gt = float(np.linalg.norm(rt[h]))
            return (xt, rt, gt) if gt < gn else Stop("no_decrease", "the step does not shrink the rows")
        res = newton(self.residual, x, step, search=search, r0=r, max_iter=iterations,
                     measure=lambda r: float(np.linalg.norm(r[h])))
        return res.x, res.r


class Linearised:
    """The constrained least squares of one linearisation J (rows ``hard`` kept, the rest fitted,
    only the unknowns ``free`` moved), factorised once and solved for any residual:

        min ‖r_f + F Δx‖² (+ μ‖D Δx‖² on the null space)   subject to   r_g + G Δx = 0.
    """

    def __init__(self, J: np.ndarray, hard: np.ndarray, damping: float = 0.0, floor: float = 1e-12,
                 free: np.ndarray | None = None, fit: bool = True) -> None:
        self.hard = hard
        self.n = J.shape[1]
        self.free = np.ones(self.n, bool) if free is None else free
        Jf = J[:, self.free]
        G, self.F = Jf[hard], Jf[~hard]
        u, s, vt = np.linalg.svd(G, full_matrices=fit)
        k = int(np.count_nonzero(s > RANK_RTOL * s[0])) if s.size and s[0] > 0 else 0
        self.V, self.UtS = vt[:k].T, u[:, :k].T / s[:k, None]   # G⁺ = V · UtS
        if fit:  # the null space and the fit on it (not needed to step onto the constraints)
            self.N = vt[k:].T
            self.FN = self.F @ self.N
            self.A = regularised(self.FN.T @ self.FN, damping, floor, overwrite=True)

    def _full(self, d: np.ndarray) -> np.ndarray:
        out = np.zeros(d.shape[:-1] + (self.n,))
        out[..., self.free] = d
        return out

    def onto_constraints(self, R: np.ndarray) -> np.ndarray:
        """−G⁺ r_g: the least-norm step onto the linearised constraints, for ``R (..., m)``."""
        return self._full(-(R[..., self.hard] @ self.UtS.T) @ self.V.T)

    def solve(self, R: np.ndarray) -> np.ndarray:
        """Δx for residuals ``R (..., m)`` (the step onto the constraints, then the fit on N)."""
        d = -(R[..., self.hard] @ self.UtS.T) @ self.V.T
        if self.N.shape[1]:
            rhs = (R[..., ~self.hard] + d @ self.F.T) @ self.FN
            d = d - lu_solve(self.A, rhs) @ self.N.T
        return self._full(d)
