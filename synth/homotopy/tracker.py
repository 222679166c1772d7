"""A vectorised path tracker (numpy only): many homotopy paths step together, each with its own
step size, so a family's 36 or 96 paths cost a few hundred batched linear solves instead of a
Bertini process per path set.

A homotopy is ``H(x, t) -> (h, h_x, h_t)`` batched over paths (x (m, n) complex, t (m,)); a
parameter homotopy of a square ``System`` ``F(x, p) -> (f, f_x, f_p)`` is the gamma-trick path
p(s) = (1 − τ) p0 + τ p1, τ(s) = γ s / (1 + (γ − 1) s), whose τ avoids the (complex, codimension
one) discriminant with probability one for a random unit γ.

Each step: a Runge-Kutta 4 predictor on dx/dt = −h_x⁻¹ h_t, then Newton at the new t (the one
core, :func:`synth.solvers.newton.newton_batch`: at most three corrections). A step is taken when
the first correction (the predictor's error) is ≤ 1e-3 and the corrector's last one ≤ 1e-8,
both relative to 1 + |x|∞; then after three taken steps in a row the step doubles, after a
refused one it halves. A step never passes t = 1.

Endgame (a pole-aware check, not a power series): a path with a nonsingular endpoint reaches
t = 1 in a step and is polished there. A path whose steps shrink with 1 − t (a singular endpoint
or one at infinity: x is analytic in (1 − t)^(1/c), steps must stay a fraction of 1 − t) stops
at 1 − t ≤ 1e-10; it is *diverged* when |x|∞ passed ``bound`` (1 + |x0|∞) or grew tenfold since
1 − t = 1e-5 (|x| ~ (1 − t)^(−1/c), c ≤ 4 tenfold over five decades), else it is polished at
t = 1 and is *singular* when the polish does not converge to ``tol`` (Newton converges only
linearly at a singular root), its (scaled) condition number exceeds 1e10, or another path ends at the
same point (a nonsingular root is the end of exactly one path).

Relative residual: |f|∞ / (1 + ‖f_x‖∞ |x|∞), the residual against the size of the terms of a
polynomial of degree ≥ 1 at x. Condition number: σ_max / σ_min of f_x with columns scaled by
max(1, |x_j|) and rows to unit length (stepping.scaled_cond).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..solvers.newton import newton
from .stepping import Tracked, _finish, _newton_h, _progress_every, _run, _scale, rel_residual

System = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
Homotopy = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]

__all__ = ["Homotopy", "System", "Tracked", "dedupe", "monodromy", "newton_polish", "random_gamma",
           "relative_residual", "start_pair", "total_degree", "track_homotopy", "track_parameter",
           "track_parameter_dask"]


def track_homotopy(H: Homotopy, x0: np.ndarray, *, tol: float = 1e-10, max_steps: int = 2000,
                   batch: int | None = None, bound: float = 1e8,
                   progress: Callable[[int, int], None] | None = None, **_ignored) -> Tracked:
    """Track x0 (m, n), the solutions of H(·, 0) = 0, to t = 1 (see the module doc). ``batch``:
    paths stepped together at most (memory); ``progress(done, total)`` about once a second.
    Keywords of :func:`track_parameter` that mean nothing here (gamma, seed) are ignored."""
    return _track(lambda rows, x, t: H(x, t), x0, tol=tol, max_steps=max_steps, batch=batch,
                  bound=bound, progress=progress)


def _track(H, x0: np.ndarray, *, tol: float, max_steps: int, batch: int | None, bound: float,
           progress: Callable[[int, int], None] | None, tight: tuple[float, float] | None = None) -> Tracked:
    t0 = time.perf_counter()
    x0 = np.atleast_2d(np.asarray(x0, complex))
    m = x0.shape[0]
    size = m if not batch else int(batch)
    parts = []
    with np.errstate(all="ignore"):
        for a in range(0, max(m, 1), max(size, 1)):
            xb = x0[a:a + size]
            if not xb.shape[0]:
                break
            rows = np.arange(a, a + xb.shape[0])
            x, state, steps = _run(H, rows, xb, max_steps, bound, _progress_every(progress, m, a), *(tight or ()))
            parts.append(_finish(H, rows, x, state, steps, tol, t0))
    if not parts:
        return _finish(H, np.zeros(0, int), x0, np.zeros(0, int), np.zeros(0, int), tol, t0)
    return Tracked.concat(parts, time.perf_counter() - t0)


class _ParameterPath:
    """H(rows, x, s) = F(x, p(τ(s))) of the gamma trick, h_t by the chain rule; p0, p1 per path."""

    def __init__(self, F: System, p0: np.ndarray, p1: np.ndarray, gamma: complex, m: int) -> None:
        self.F, self.gamma = F, complex(gamma)
        self.p0 = np.broadcast_to(np.asarray(p0, complex), (m, np.shape(p0)[-1]))
        self.p1 = np.broadcast_to(np.asarray(p1, complex), (m, np.shape(p1)[-1]))

    def __call__(self, rows: np.ndarray, x: np.ndarray, s: np.ndarray):
        g, s = self.gamma, np.asarray(s, dtype=complex)
        den = 1.0 + (g - 1.0) * s
        tau, dtau = g * s / den, g / den**2
        p0, p1 = self.p0[rows], self.p1[rows]
        f, fx, fp = self.F(x, (1.0 - tau)[:, None] * p0 + tau[:, None] * p1)
        return f, fx, np.einsum("mnk,mk->mn", fp, dtau[:, None] * (p1 - p0))


def random_gamma(seed: int) -> complex:
    return complex(np.exp(2j * np.pi * np.random.default_rng([seed, 7]).random()))


def track_parameter(F: System, x0: np.ndarray, p0: np.ndarray, p1: np.ndarray, *,
                    gamma: complex | None = None, seed: int = 0, tol: float = 1e-10,
                    max_steps: int = 2000, batch: int | None = None, bound: float = 1e8,
                    progress: Callable[[int, int], None] | None = None,
                    tight: tuple[float, float] | None = None) -> Tracked:
    """Track the solutions x0 (m, n) of F(x, p0) = 0 to F(x, p1) = 0 along the gamma-trick
    parameter path (module doc); γ random from ``seed`` unless given. p0, p1: (k,) or (m, k).
    ``tight`` = (predictor tolerance, largest step): a stricter step rule for re-tracking a path
    suspected of jumping (default 1e-3 and 1)."""
    x0 = np.atleast_2d(np.asarray(x0, complex))
    g = random_gamma(seed) if gamma is None else gamma
    return _track(_ParameterPath(F, p0, p1, g, x0.shape[0]), x0, tol=tol, max_steps=max_steps,
                  batch=batch, bound=bound, progress=progress, tight=tight)


def newton_polish(F: System, x: np.ndarray, p: np.ndarray, iters: int = 5,
                  tol: float = 1e-14) -> tuple[np.ndarray, np.ndarray]:
    """Batched complex Newton at fixed p: (x, relative residual)."""
    x = np.atleast_2d(np.asarray(x, complex))
    m = x.shape[0]
    pm = np.broadcast_to(np.asarray(p, complex), (m, np.shape(p)[-1]))

    def H(rows, y, t):
        f, fx, _ = F(y, pm[rows])
        return f, fx, None
    with np.errstate(all="ignore"):
        X, _, _ = _newton_h(H, np.arange(m), x, np.ones(m), tol, iters, extra=1)
    return X, relative_residual(F, X, pm)


def relative_residual(F: System, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """|f|∞ / (1 + ‖f_x‖∞ |x|∞) of each row of x at p ((k,) or (m, k))."""
    x = np.atleast_2d(np.asarray(x, complex))
    with np.errstate(all="ignore"):
        f, fx, _ = F(x, np.broadcast_to(np.asarray(p, complex), (x.shape[0], np.shape(p)[-1])))
        return rel_residual(f, fx, x)


def dedupe(x: np.ndarray, tol: float = 1e-8) -> np.ndarray:
    """The distinct rows of x (finite ones; relative max-norm distance > tol), first kept."""
    x = np.atleast_2d(np.asarray(x, complex))
    x = x[np.all(np.isfinite(x), axis=1)]
    keep: list[int] = []
    for i in range(x.shape[0]):
        if keep:
            k = x[keep]
            d = np.abs(k - x[i]).max(axis=1) / np.maximum(_scale(k), _scale(x[i:i + 1]))
            if d.min() <= tol:
                continue
        keep.append(i)
    return x[keep]


def _random_point(p: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    size = max(1.0, float(np.abs(p).max(initial=0.0)))
    return p + size * (rng.standard_normal(p.size) + 1j * rng.standard_normal(p.size))


def monodromy(F: System, x0: np.ndarray, p0: np.ndarray, *, seed: int = 0, stall: int = 5,
              max_loops: int = 200, tol: float = 1e-8, expected: int | None = None,
              progress=None) -> tuple[np.ndarray, dict]:
    """Every solution over the generic complex p0 reachable from x0 (one or more rows) by loops
    p0 → p1 → p2 → p0 (random complex p1, p2; three gamma-trick segments). All known solutions
    go round each loop; new endpoints are added until ``stall`` loops in a row add none or
    ``expected`` are known. Saturation is evidence, not proof: a second seed should agree.
    Returns (solutions (N, n), {"loops", "paths", "seconds", "history"})."""
    t0 = time.perf_counter()
    rng = np.random.default_rng([seed, 11])
    p0 = np.asarray(p0, complex)
    S = dedupe(newton_polish(F, x0, p0)[0], tol)
    loops = quiet = paths = 0
    hist = [len(S)]
    while loops < max_loops and quiet < stall and (expected is None or len(S) < expected):
        loops += 1
        y, alive = S, len(S)
        for a, b in ((p0, p1 := _random_point(p0, rng)), (p1, p2 := _random_point(p0, rng)), (p2, p0)):
            r = track_parameter(F, y, a, b, seed=int(rng.integers(2**31)))
            paths += alive
            y = r.x[r.ok]
            alive = len(y)
        before = len(S)
        S = dedupe(np.concatenate([S, y]), tol)
        quiet = 0 if len(S) > before else quiet + 1
        hist.append(len(S))
        if progress is not None:
            progress(loops, len(S))
    return S, {"loops": loops, "paths": paths, "seconds": time.perf_counter() - t0, "history": hist}


def start_pair(F: System, n: int, k: int, *, seed: int = 0, x: np.ndarray | None = None,
               p: np.ndarray | None = None, iters: int = 50, attempts: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A generic point (x*, p*) of the incidence variety F(x, p) = 0: minimum-norm Newton in x and
    p together from a random complex point (or from the given x, p perturbed). A landing where
    f_x is singular (cond > 1e8: seen on the five-point family, a degenerate component) is no
    start of a fibre: another random point is tried."""
    rng = np.random.default_rng([seed, 13])
    for _ in range(attempts):
        y = _min_norm_point(F, n, k, rng, x, p, iters)
        if y is not None:
            _, fx, _ = F(y[None, :n], y[None, n:])
            if np.linalg.cond(fx[0]) <= 1e8:
                return y[:n], y[n:]
    raise RuntimeError(f"start_pair: no regular point of F(x, p) = 0 in {attempts} attempts")


def _min_norm_point(F: System, n: int, k: int, rng: np.random.Generator, x, p, iters: int) -> np.ndarray | None:
    def rnd(size):
        return rng.standard_normal(size) + 1j * rng.standard_normal(size)
    y0 = np.concatenate([rnd(n) if x is None else np.asarray(x, complex) + 0.1 * rnd(n),
                         rnd(k) if p is None else np.asarray(p, complex) + 0.1 * rnd(k)])
    last = {}

    def residual(y):
        f, fx, fp = F(y[None, :n], y[None, n:])
        last["J"] = np.concatenate([fx[0], fp[0]], axis=1)
        return f[0]

    def step(y, r):
        return np.linalg.lstsq(last["J"], -r, rcond=None)[0], None
    with np.errstate(all="ignore"):
        res = newton(residual, y0, step, tol=1e-13, max_iter=iters)
    return res.x if res.solved else None


def _track_batch(F, x0, p0, p1, kw):
    return track_parameter(F, x0, p0, p1, **kw)


def track_parameter_dask(client, F: System, x0: np.ndarray, p0: np.ndarray, p1: np.ndarray, *,
                         batch: int = 32, **kw) -> Tracked:
    """track_parameter with the paths split into batches, one Dask task per batch; F is sent to
    every worker once (scattered), each batch's own rows of p0, p1 travel with it."""
    t0 = time.perf_counter()
    x0 = np.atleast_2d(np.asarray(x0, complex))
    m = x0.shape[0]
    P0 = np.broadcast_to(np.asarray(p0, complex), (m, np.shape(p0)[-1]))
    P1 = np.broadcast_to(np.asarray(p1, complex), (m, np.shape(p1)[-1]))
    kw.setdefault("gamma", random_gamma(kw.pop("seed", 0)))
    Fs = client.scatter(F, broadcast=True, hash=False)   # its own key: a second call must not share (and lose) it
    futs = [client.submit(_track_batch, Fs, x0[a:a + batch], P0[a:a + batch], P1[a:a + batch], kw, pure=False)
            for a in range(0, m, batch)]
    return Tracked.concat(client.gather(futs), time.perf_counter() - t0)


def total_degree(f: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], degrees: list[int], *,
                 seed: int = 0) -> tuple[Homotopy, np.ndarray]:
    """The total-degree homotopy H = (1 − t) γ G + t f, G_i = x_i^{d_i} − 1, of a square system
    ``f(x) -> (f, f_x)`` (batched) and its ∏ d_i start points (roots of unity)."""
    d = np.asarray(degrees, int)
    g = random_gamma(seed)
    grids = np.meshgrid(*[np.exp(2j * np.pi * np.arange(di) / di) for di in d], indexing="ij")
    x0 = np.stack([gr.ravel() for gr in grids], axis=1)

    def H(x, t):
        t = np.asarray(t, complex)[:, None]
        fv, fx = f(x)
        G = x**d - 1.0
        Gx = np.einsum("mi,ij->mij", d * x ** (d - 1), np.eye(d.size))
        return ((1 - t) * g * G + t * fv, (1 - t)[..., None] * g * Gx + t[..., None] * fx, fv - g * G)
    return H, x0
