"""Newton corrector for many configurations at once (kinematic sweeps).

A sweep of K drive values solves K square systems Φ(q; drive) = 0 that differ only in one
constant. Sequentially, each Newton iteration is a handful of small NumPy calls per constraint
kind, so Python overhead, not arithmetic, sets the pace (~1 000 points/s on the five-link).
Here every iteration evaluates the residuals and Jacobians of all unconverged points as one
stacked call per kind (each row of ``Z`` carries its own constants) and takes the steps by one
batched LU solve (:func:`synth.solvers.common.lu_solve` on ``(T, n, n)``). Each point runs the
same iteration as :meth:`synth.analysis.kinematics.Analysis.solve` (stop when max |Φ| ≤ tol,
else a Newton step); a point
whose LU step is not trustworthy (singular or ill-conditioned J, near a limit position) takes the
rank-revealing least-squares step alone, as the sequential corrector does.

:func:`chord_many` is the cheaper corrector of a sweep whose anchors are already solved: every
point steps with the inverse (or, with redundant rows, pseudo-inverse) Jacobian of its nearest
anchor (a chord, or simplified Newton, iteration), so an iteration is one stacked residual
evaluation and one small matrix product per point: no Jacobians, no factorisations. Between
anchors of a smooth sweep it converges in a few iterations to the root Newton finds (the
five-link: 1e-15 apart).
"""

from __future__ import annotations

import numpy as np

from .common import lu_solve
from .newton import newton_batch

#: points per stacked evaluation (beyond, the gathers fall out of cache; measured on the five-link)
CHUNK = 512


def newton_many(problem, Q: np.ndarray, C: np.ndarray, tol_abs: float, max_iter: int = 30,
                rcond: float = 1e-12, extra: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton from the rows of ``Q (T, nx)`` with constants ``C (T, n_consts)`` on ``problem``:
    batched LU steps when it is square (m = nx), least-squares steps point by point when it has
    redundant rows (for a few points: the chord's leftovers). Returns (Q, converged (T,),
    max |Φ| at the returned Q (T,)).

    ``extra``: Newton steps taken after max |Φ| ≤ ``tol_abs`` (one batched iteration more for
    all points): the sequential corrector starts from the previous point and usually stops far
    below the tolerance (quadratic convergence overshoots it); these points start farther away
    and would stop just below it, 1e-10 apart in q. One more step puts them at round-off."""
    return _in_chunks(Q, lambda sl: _newton_chunk(problem, Q[sl], C[sl], tol_abs, max_iter, rcond, extra))


def _in_chunks(Q: np.ndarray, run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``run(slice)`` over the rows of ``Q`` in chunks of :data:`CHUNK`, joined."""
    out = [run(slice(a, a + CHUNK)) for a in range(0, Q.shape[0], CHUNK)]
    if not out:
        return Q.copy(), np.zeros(0, bool), np.zeros(0)
    return tuple(np.concatenate(part) for part in zip(*out))


def _newton_chunk(problem, Q: np.ndarray, C: np.ndarray, tol_abs: float, max_iter: int,
                  rcond: float, extra: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`newton_many` on one chunk: the batched iteration of :func:`synth.solvers.newton.newton_batch`
    on the rows ``Z = [q, c]`` (each row carries its own constants)."""
    Z = np.concatenate([Q, C], axis=1)
    n = Q.shape[1]

    def step(idx: np.ndarray, R: np.ndarray, rm: np.ndarray) -> np.ndarray:
        return _steps(problem.jacobians_z(Z[idx]), R, rm, rcond)
    ok, rmax = newton_batch(lambda idx: problem.residuals_z(Z[idx]), step, Z, n=n, tol=tol_abs,
                            max_iter=max_iter, extra=extra)
    return Z[:, :n], ok, rmax


def _steps(J: np.ndarray, R: np.ndarray, rn: np.ndarray, rcond: float) -> np.ndarray:
    """−J⁻¹r per point by batched LU where LU is trustworthy (the test of
    :func:`synth.analysis.kinematics._newton_step`), the least-squares step elsewhere."""
    T, m, n = J.shape
    if m != n:  # redundant rows: least-squares steps, point by point (below)
        dq, trust = np.zeros((T, n)), np.zeros(T, bool)
    else:
        dq = lu_solve(J, -R)              # a singular J gives a NaN row, not a failed batch
        trust = np.all(np.isfinite(dq), axis=1)
    norm1 = np.abs(J).sum(axis=1).max(axis=1)
    with np.errstate(invalid="ignore", over="ignore"):
        trust &= (rn == 0.0) | (norm1 * np.abs(dq).max(axis=1) <= 1e-3 / rcond * rn)
    for t in np.flatnonzero(~trust):
        dq[t] = np.linalg.lstsq(J[t], -R[t], rcond=rcond)[0]
    return dq


def chord_many(problem, Q: np.ndarray, C: np.ndarray, M: np.ndarray, which: np.ndarray, tol_abs: float,
               max_iter: int = 10, extra: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chord iterations ``q ← q − M[which] Φ(q)`` from the rows of ``Q (T, nx)`` with constants
    ``C (T, n_consts)`` on ``problem``; ``M (A, nx, m)``: the anchors' inverse Jacobians (their
    pseudo-inverses when the analysis has redundant rows), ``which (T,)``: each row's anchor.
    Returns (Q, converged (T,), max |Φ| at the returned Q (T,)); a row that has not converged in
    ``max_iter`` (a chord contracts only near its anchor) is left to the caller, e.g. for
    :func:`newton_many`.

    Stopping. A row has converged when max |Φ| ≤ ``tol_abs``; it then keeps stepping until its
    step is at round-off (max |Δq| ≤ 1e-14 (1 + max |q|)), at most ``extra`` steps more: a chord
    contracts linearly (by ~0.1–0.3 per step between anchors 50 values apart), so where Newton's
    one extra step reaches round-off a chord needs two to four (the five-link: 1e-15 from
    Newton's roots). The last, round-off step is applied without evaluating Φ again."""
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging row ends non-finite: not ok
        return _in_chunks(Q, lambda sl: _chord_chunk(problem, Q[sl], C[sl], M[which[sl]], tol_abs, max_iter,
                                                     extra))


def _chord_chunk(problem, Q: np.ndarray, C: np.ndarray, mw: np.ndarray, tol_abs: float, max_iter: int,
                 extra: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`chord_many` on one chunk (``mw``: each row's anchor matrix), by
    :func:`synth.solvers.newton.newton_batch` on the rows ``Z = [q, c]``, stepped in place."""
    Z = np.concatenate([Q, C], axis=1)
    T = Z.shape[0]

    def residuals(idx: np.ndarray) -> np.ndarray:
        if 2 * idx.size >= T:
            # most rows still active: evaluate them all (a batch of the same size keeps the
            # kernel's cached offsets; the finished rows are not stepped) and keep the active
            R = problem.residuals_z(Z)
            return R if idx.size == T else R[idx]
        return problem.residuals_z(Z[idx])

    def step(idx: np.ndarray, R: np.ndarray, rm: np.ndarray) -> np.ndarray:
        return -np.matmul(mw if idx.size == T else mw[idx], R[:, :, None])[:, :, 0]
    ok, rmax = newton_batch(residuals, step, Z, n=Q.shape[1], tol=tol_abs, max_iter=max_iter, extra=extra,
                            xtol=1e-14)
    return Z[:, :Q.shape[1]], ok, rmax


_sweep: dict = {"module": None, "error": None}


def sweep_kernel(problem, kernel: str | None = None):
    """The compiled sweep (:mod:`synth.solvers._sweep_kernels`) when the one selection rule
    (:func:`synth.solvers.compiled.selected` / ``wanted``: ``NATSYNTH_KERNEL``, or ``kernel``)
    says compiled and the analysis is one the kernel takes (``compiled.eligible``: every row
    fused, dense; at least as many rows as unknowns, as the batched sweep needs); else None, the
    numpy path. Under ``auto`` it follows the process's one decision (the kernels' cache warm:
    compiled for every sweep of the process; else numpy for all of them)."""
    from . import compiled

    choice = compiled.selected(kernel)
    if choice == "numpy" or problem.m < problem.nx or not compiled.eligible(problem):
        return None
    if not compiled.wanted(choice):
        return None
    return _sweep["module"] if load_sweep() else None


def load_sweep() -> bool:
    """Import the compiled sweep and run each kernel once on Φ(x; c) = x² − c, in the argument
    types a sweep passes, so that numba compiles (or loads from its cache) every specialisation
    here and not inside the first sweep (``python -m natsynth.build_kernel`` calls this); False
    when it cannot load (numba absent or broken)."""
    if _sweep["module"] is not None or _sweep["error"] is not None:
        return _sweep["module"] is not None
    try:
        from . import _sweep_kernels as k

        i, f = (lambda *a: np.array(a, np.int64)), (lambda *a: np.array(a, float))
        # forms y0 = x, y1 = c, y2 = 1; terms 1·y0·y0 and −1·y1·y2 into row 0; ∂/∂x: both y0 factors
        K = (i(0, 1), f(1.0, 1.0), i(0, 1), f(0.0, 0.0, 1.0), i(), i(), np.array([[0, 1], [0, 2]], np.int64),
             f(1.0, -1.0), i(0, 0), 1, i(0, 2), f(1.0, 1.0), i(), i(0, 0), True, i(0), i(0), f(1.0))
        c, q = f(2.0), f(2.0**0.5)
        k.solve(f(1.5), np.concatenate([q, c]), K, 1, 1e-24, 30)
        k.follow(f(2.0, 2.1), q, 2.0, c.copy(), K, 0, 1e-24, 2.0, 0.3, 1e-9)
        vals = np.linspace(2.05, 2.8, 16)
        idx = i(7, 15)
        k.correct(vals, q, 2.0, idx, np.sqrt(vals[idx])[:, None].copy(), c.copy(), K, 0, 1e-24, 2.0, 0.3, 1e8)
        _sweep["module"] = k
    except Exception as e:  # numba absent or broken: numpy
        _sweep["error"] = f"{type(e).__name__}: {e}"
    return _sweep["module"] is not None
