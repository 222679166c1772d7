"""The batched stepping of synth.homotopy.tracker (its module doc describes the method): the
predictor, the corrector through the one Newton core, the run of a set of paths to t = 1 and the
classification of their endpoints. Homotopies here take the paths' row numbers first,
``H(rows, x, t)``, so that per-path data (each path's own parameters) follows a subset of rows.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..solvers.newton import newton_batch

PRED_TOL = 1e-3      # first correction: the predictor's error (1e-2 lost paths on the five-point family)
CORR_TOL = 1e-8      # the corrector's last correction while tracking
COND_SINGULAR = 1e10
S_STOP = 1e-10       # 1 - t where a path that cannot reach t = 1 stops (singular or at infinity)
S_WATCH = 1e-5       # 1 - t where |x| is remembered for the growth test
H_MIN = 1e-14


@dataclass
class Tracked:
    """The endpoints of m paths (tasks/tracker_api.md); exactly one of ok / singular / diverged /
    failed holds per path."""

    x: np.ndarray        # (m, n) endpoints at t = 1 (NaN where diverged or failed)
    ok: np.ndarray       # (m,) reached t = 1, Newton-converged there, nonsingular
    singular: np.ndarray  # (m,) at t = 1 but singular (see the tracker's module doc)
    diverged: np.ndarray  # (m,) |x| past the bound or still growing: a solution at infinity
    failed: np.ndarray   # (m,) step-size underflow before the endgame / too many steps
    residual: np.ndarray  # (m,) relative |f| at the endpoint (rel_residual)
    cond: np.ndarray     # (m,) scaled condition number of f_x at the endpoint (scaled_cond)
    steps: np.ndarray    # (m,) accepted steps
    seconds: float

    @staticmethod
    def concat(parts: list[Tracked], seconds: float) -> Tracked:
        f = {k: np.concatenate([getattr(p, k) for p in parts]) for k in
             ("x", "ok", "singular", "diverged", "failed", "residual", "cond", "steps")}
        return Tracked(**f, seconds=seconds)


def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched A⁻¹ b (b (m, n)); NaN rows where a matrix is exactly singular."""
    try:
        return np.linalg.solve(A, b[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.full(b.shape, np.nan + 0j)
        for i in range(A.shape[0]):
            try:
                out[i] = np.linalg.solve(A[i], b[i])
            except np.linalg.LinAlgError:
                pass
        return out


def _scale(x: np.ndarray) -> np.ndarray:
    return 1.0 + np.abs(x).max(axis=1)


def scaled_cond(fx: np.ndarray, x: np.ndarray) -> np.ndarray:
    """σ_max / σ_min of f_x with its columns scaled by max(1, |x_j|) and its rows then to unit
    length: a far but regular root (a design with 1000-unit links) is not called singular for
    its size alone (seen: cond 3e11 unscaled at |x| = 3.7e3, a regular root)."""
    J = fx * np.maximum(1.0, np.abs(x))[:, None, :]
    J = J / np.maximum(np.linalg.norm(J, axis=2, keepdims=True), 1e-300)
    with np.errstate(all="ignore"):
        sv = np.linalg.svd(J, compute_uv=False)
    return sv[:, 0] / np.maximum(sv[:, -1], 1e-300)


def rel_residual(f: np.ndarray, fx: np.ndarray, x: np.ndarray) -> np.ndarray:
    """|f|∞ / (1 + ‖f_x‖∞ |x|∞) per row (the tracker's relative residual)."""
    return np.abs(f).max(axis=1) / (1 + np.abs(fx).sum(axis=2).max(axis=1) * np.abs(x).max(axis=1))


def _newton_h(H, rows: np.ndarray, x: np.ndarray, t: np.ndarray, tol: float,
              iters: int, extra: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton at fixed t on every row of x (the paths ``rows``; ``H(rows, x, t)``): (x, converged,
    first relative correction). Its measure: the relative correction |h_x⁻¹ h|∞ / (1 + |x|∞);
    ``extra``: corrections still applied once it is ≤ tol (a polish: to round-off)."""
    X = np.array(x, dtype=complex)
    first = np.full(X.shape[0], np.nan)
    seen = np.zeros(X.shape[0], bool)
    last: dict[str, np.ndarray] = {}

    def corrections(idx: np.ndarray) -> np.ndarray:
        h, hx, _ = H(rows[idx], X[idx], t[idx])
        c = _solve(hx, h)
        sc = _scale(X[idx])
        last["c"], last["sc"] = c, sc
        r = c / sc[:, None]
        fresh = idx[~seen[idx]]
        first[fresh] = np.abs(r[~seen[idx]]).max(axis=1)
        seen[idx] = True
        return r

    def step(idx: np.ndarray, R: np.ndarray, rm: np.ndarray) -> np.ndarray:
        return -R * _scale(X[idx])[:, None]

    ok, _ = newton_batch(corrections, step, X, tol=tol, max_iter=iters, extra=extra)
    return X, ok, first


def _rk4(H, rows: np.ndarray, x: np.ndarray, t: np.ndarray, dt: np.ndarray) -> np.ndarray:
    def v(y: np.ndarray, s: np.ndarray) -> np.ndarray:
        _, hx, ht = H(rows, y, s)
        return -_solve(hx, ht)

    d = dt[:, None]
    k1 = v(x, t)
    k2 = v(x + 0.5 * d * k1, t + 0.5 * dt)
    k3 = v(x + 0.5 * d * k2, t + 0.5 * dt)
    k4 = v(x + d * k3, t + dt)
    return x + d * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0


RUN, END, STOP, DIV, FAIL = range(5)


def _run(H, rows: np.ndarray, x0: np.ndarray, max_steps: int, bound: float,
         progress: Callable[[int], None] | None, pred_tol: float = PRED_TOL,
         h_max: float = 1.0, h0: float = 0.02) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Track every row of x0 from t = 0 towards t = 1: (x, state, accepted steps). ``pred_tol``
    (the predictor's error a step may have) and ``h_max`` (the largest step) are tightened for a
    re-track of a suspect path (path jumping: synth.homotopy.pathcheck); ``h0``: the first step."""
    m = x0.shape[0]
    x = np.array(x0, dtype=complex)
    t, h = np.zeros(m), np.full(m, min(h0, h_max))
    state, steps, tries, streak = np.full(m, RUN), np.zeros(m, int), np.zeros(m, int), np.zeros(m, int)
    big = bound * _scale(x)
    watch = np.full(m, np.nan)
    while (run := np.flatnonzero(state == RUN)).size:
        xi, ti = x[run], t[run]
        dt = np.minimum(h[run], 1.0 - ti)
        t1 = np.where(1.0 - (ti + dt) < 1e-15, 1.0, ti + dt)
        xp = _rk4(H, rows[run], xi, ti, t1 - ti)
        xc, conv, first = _newton_h(H, rows[run], xp, t1, CORR_TOL, 3)
        good = conv & (first <= pred_tol) & np.all(np.isfinite(xc), axis=1)
        tries[run] += 1
        acc, rej = run[good], run[~good]
        x[acc], t[acc] = xc[good], t1[good]
        steps[acc] += 1
        streak[acc] += 1
        grow = acc[streak[acc] >= 3]
        h[grow] = np.minimum(2.0 * h[grow], h_max)
        streak[grow] = 0
        h[rej] *= 0.5
        streak[rej] = 0
        s = 1.0 - t
        mark = acc[(s[acc] <= S_WATCH) & np.isnan(watch[acc])]
        watch[mark] = np.abs(x[mark]).max(axis=1)
        size = np.abs(x[run]).max(axis=1)
        state[run[t[run] >= 1.0]] = END
        state[run[(size > big[run]) | ~np.isfinite(size)]] = DIV
        near = run[(state[run] == RUN) & ((s[run] <= S_STOP) | (h[run] < H_MIN))]
        state[near] = np.where(s[near] <= S_WATCH, STOP, FAIL)
        state[run[(state[run] == RUN) & (tries[run] >= max_steps)]] = FAIL
        if progress is not None:
            progress(int((state != RUN).sum()))
    grown = (state == STOP) & (np.abs(x).max(axis=1) > 10.0 * np.maximum(watch, 1.0))
    state[grown] = DIV
    return x, state, steps


def _finish(H, rows: np.ndarray, x: np.ndarray, state: np.ndarray, steps: np.ndarray, tol: float,
            t0: float) -> Tracked:
    """Polish the paths that reached (or approached) t = 1 and classify every endpoint."""
    m = x.shape[0]
    one = np.ones(m)
    near = (state == END) | (state == STOP)
    xe = np.full(x.shape, np.nan + 0j)
    conv = np.zeros(m, bool)
    if near.any():
        xe[near], conv[near], _ = _newton_h(H, rows[near], x[near], one[near], tol, 8, extra=1)
    residual, cond = np.full(m, np.inf), np.full(m, np.inf)
    if near.any():
        h, hx, _ = H(rows[near], xe[near], one[near])
        residual[near] = rel_residual(h, hx, xe[near])
        cond[near] = scaled_cond(hx, xe[near])
    fin = near & np.all(np.isfinite(xe), axis=1)
    singular = fin & (~conv | (cond > COND_SINGULAR) | _shared(xe, fin))
    ok = fin & conv & ~singular
    diverged = state == DIV
    failed = ~(ok | singular | diverged)
    xe[~(ok | singular)] = np.nan
    return Tracked(xe, ok, singular, diverged, failed, residual, cond, steps, time.perf_counter() - t0)


def _shared(x: np.ndarray, mask: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Rows (among ``mask``) whose point another row of ``mask`` also reached."""
    out = np.zeros(x.shape[0], bool)
    idx = np.flatnonzero(mask)
    if idx.size < 2:
        return out
    y = x[idx]
    d = np.abs(y[:, None, :] - y[None, :, :]).max(axis=2) / np.maximum(_scale(y)[:, None], _scale(y)[None, :])
    np.fill_diagonal(d, np.inf)
    out[idx] = d.min(axis=1) <= tol
    return out


def _progress_every(progress, total: int, offset: int = 0, every: float = 1.0):
    if progress is None:
        return None
    last = [0.0]

    def tick(done: int) -> None:
        now = time.perf_counter()
        if now - last[0] >= every or done == total - offset:
            last[0] = now
            progress(offset + done, total)
    return tick
