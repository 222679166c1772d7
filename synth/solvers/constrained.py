"""Least squares that keeps the mechanism exact: minimise ‖W f(x)‖² subject to g(x) = 0.

Why. A least-squares compromise (``goal = "least_squares"``) of more requirements than a mechanism
can meet must trade *requirements* against each other, never the mechanism: the geometric rows g
(rigid lengths, joints, guards) are facts of the design, the fitted rows f (functional rows, rows
with a tolerance of their own, soft rows) are what it may miss. Minimising ΦᵀΦ of both with
weights makes the trade a matter of weight scales (the README's ``[[joint]]`` form took no weight,
so a fit gave geometry away and the design no longer assembled); here it is not a weight at all.

How. Gauss-Newton on the linearised problem (the paper's §3.4 iteration, the same loop and
stopping rules in :mod:`.gauss_newton` and :mod:`.levenberg_marquardt`): each step solves

    min ‖f + F Δx‖²   subject to   g + G Δx = 0,

by the null space of G = ∂g/∂x (its SVD; redundant geometric rows such as sin/cos pairs only lower
its rank): Δx = Δx_g + N y with Δx_g = −G⁺g the least-norm step onto the linearised constraints and
y from the fitted rows' normal equations on the null space N, (NᵀFᵀFN + μD + εI) y = −NᵀFᵀ(f + FΔx_g)
(μ: Levenberg-Marquardt's damping; Marquardt's D and the floor ε as :func:`.common.dense_solve`).
At a stationary point g = 0 (each step meets the linearised constraints: Newton's rate on g) and
the fitted rows' gradient is orthogonal to the constraint manifold — the KKT point of the
constrained problem, whatever the weights of the geometric rows.

The line search (and LM's gain ratio) reads a merit ΦᵀΦ in which the geometric rows are weighted
:data:`MERIT` × the heaviest weight of any row, so a trial point that gives geometry away never
looks better than one that keeps it; the weight scales only the merit, never the step.

Which rows are geometric is the verdict's own rule (:func:`synth.outcome.instance_roles`: the
rows judged as hard rows), so the rows the fit keeps exact are the rows the verdict requires.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .common import dense_solve

#: weight of a geometric row in the merit, relative to the heaviest weight of any row
MERIT = 1e3
#: an unknown this close to a bound (relative to max(1, |x|)) is at it (trf stops a rounding off)
AT_BOUND = 1e-12
#: singular values of G below this fraction of the largest are redundancy, not constraints
RANK_RTOL = 1e-10


def split_rows(problem: Any) -> np.ndarray | None:
    """Mask of ``problem``'s residual rows that stay exact (the verdict's hard rows), or None when
    there is nothing to split (no row is fitted, or none is hard): then least squares is plain."""
    from ..outcome import instance_roles

    hard = np.zeros(problem.m, bool)
    fitted = False
    for sl, (_, role, _, _) in zip(problem.slices, instance_roles(problem)):
        if role == "hard":
            hard[sl] = True
        else:
            fitted = True
    return hard if fitted and hard.any() else None


class Constrained:
    """``problem`` as the methods see it in a constrained least squares: the residual and Jacobian
    with the geometric rows weighted for the merit (see the module docstring), ``hard_rows`` (the
    mask that tells a method to take :meth:`step` instead of the normal equations), and
    :meth:`restore`, which brings trial points back onto the constraints. Everything else is the
    problem's."""

    def __init__(self, problem: Any, hard: np.ndarray) -> None:
        self.problem = problem
        self.hard_rows = hard
        w = np.asarray(problem._weights, float)
        self.scale = np.where(hard, MERIT * float(w.max()) / w, 1.0)
        self.nx, self.m = problem.nx, problem.m
        self.lower, self.upper, self.x0 = problem.lower, problem.upper, problem.x0
        self._pinv: tuple[np.ndarray, np.ndarray] | None = None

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
        """:func:`constrained_step` at the iterate ``x``; keeps G⁺ for :meth:`restore`. An unknown
        at a bound (within :data:`AT_BOUND`) that the step would push past it is held there and
        the step solved again on the rest (projecting it instead would leave the constraints the
        step was solved for)."""
        dx, g, self._pinv = constrained_step(J, r, self.hard_rows, damping)
        self._r = r
        near = AT_BOUND * np.maximum(1.0, np.abs(x))
        held = ((x - self.lower <= near) & (dx < 0)) | ((self.upper - x <= near) & (dx > 0))
        if held.any():
            free = ~held
            Jd = np.asarray(J) if isinstance(J, np.ndarray) else J.toarray()
            dxf, _, (V, UtS) = constrained_step(Jd[:, free], r, self.hard_rows, damping)
            dx = np.zeros_like(dx)
            dx[free] = dxf
            Vfull = np.zeros((dx.size, V.shape[1]))
            Vfull[free] = V
            self._pinv = (Vfull, UtS)
        return dx, g

    def predicted_reduction(self, J: Any, g: np.ndarray, dx: np.ndarray) -> float:
        """What the linear model of the last :meth:`step` predicts for ``dx``: the violation of the
        geometric rows it removes plus the decrease of the fitted rows along the constraints
        (from the least-norm step onto them, so a fit that must give ground to reach the
        constraints is not read as having nothing left to gain, as the merit's own model would)."""
        Jd = np.asarray(J) if isinstance(J, np.ndarray) else J.toarray()
        r, h = self._r, self.hard_rows
        V, UtS = self._pinv
        dxg = -(V @ (UtS @ r[h]))
        rg, rf = r[h] + Jd[h] @ dx, r[~h] + Jd[~h] @ dxg
        rd = r[~h] + Jd[~h] @ dx
        return float(r[h] @ r[h] - rg @ rg + rf @ rf - rd @ rd)

    def restore(self, X: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trial points ``X (T, nx)`` (residuals ``R``) moved by −G⁺g(X), G of the last step: the
        curvature of the constraints along a step otherwise reads as a loss of geometry, which the
        merit refuses (a long step along the manifold looks worse than a short one)."""
        if self._pinv is None:
            return X, R
        V, UtS = self._pinv
        X = X - (R[:, self.hard_rows] @ UtS.T) @ V.T
        X = np.minimum(np.maximum(X, self.lower), self.upper)
        return X, self.residuals(X)

    def settle(self, x: np.ndarray, iterations: int = 8) -> np.ndarray:
        """``x`` moved onto the constraints by least-norm Newton steps on the geometric rows alone
        (a method's last iterate meets them to its own stopping rule; the verdict wants them to
        rounding): it stops when a step no longer shrinks them."""
        r = self.residual(x)
        gn = float(np.linalg.norm(r[self.hard_rows]))
        for _ in range(iterations):
            G = self.jacobian_dense(x)[self.hard_rows]
            u, s, vt = np.linalg.svd(G, full_matrices=False)
            k = int(np.count_nonzero(s > RANK_RTOL * s[0])) if s.size and s[0] > 0 else 0
            xt = x - vt[:k].T @ ((u[:, :k].T @ r[self.hard_rows]) / s[:k])
            xt = np.minimum(np.maximum(xt, self.lower), self.upper)
            rt = self.residual(xt)
            gt = float(np.linalg.norm(rt[self.hard_rows]))
            if not gt < gn:
                break
            x, r, gn = xt, rt, gt
        return x


def constrained_step(J: Any, r: np.ndarray, hard: np.ndarray, damping: float = 0.0,
                     floor: float = 1e-12) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Δx of min ‖r_f + J_f Δx‖² (+ μ‖D Δx‖² on the null space) subject to r_g + J_g Δx = 0, with
    g the ``hard`` rows; returns (Δx, Jᵀr of the merit, G⁺ as the factors (V_k, Σ_k⁻¹U_kᵀ))."""
    Jd = np.asarray(J) if isinstance(J, np.ndarray) else J.toarray()
    G, F = Jd[hard], Jd[~hard]
    rg, rf = r[hard], r[~hard]
    u, s, vt = np.linalg.svd(G, full_matrices=True)
    k = int(np.count_nonzero(s > RANK_RTOL * s[0])) if s.size and s[0] > 0 else 0
    pinv = (vt[:k].T, u[:, :k].T / s[:k, None])
    dx = -(pinv[0] @ (pinv[1] @ rg))
    N = vt[k:].T
    if N.shape[1]:
        FN = F @ N
        y = dense_solve(FN.T @ FN, FN.T @ (rf + F @ dx), damping, floor, overwrite=True)
        dx = dx + N @ y
    if not np.all(np.isfinite(dx)):
        raise np.linalg.LinAlgError("constrained least-squares step is not finite")
    return dx, Jd.T @ r, pinv
