"""The Cauchy endgame: where a path goes as t → 1 when its end is ill-conditioned.

Near its end t = 1 a homotopy path is a Puiseux series in σ = 1 − t: x(σ) = Σ_k a_k σ^{k/c}, the
cycle number c ≥ 1 the number of turns round σ = 0 before the path comes back to itself (c = 1:
analytic; c ≥ 2: a singular endpoint, c paths of one cycle meet there). Sampled on the circle
|σ| = r at K points per turn, the mean of the c·K samples over c turns is the trapezoid rule of
the Cauchy integral (1/2πic) ∮ x dσ/σ = a_0: the endpoint, exact up to the terms of order
r^{cK/c} = r^K, without ever approaching the singular point (Morgan, Sommese and Wampler 1992;
Bates, Hauenstein, Sommese and Wampler, *Numerically Solving Polynomial Systems with Bertini*,
SIAM 2013, ch. 3.3). The estimates at radii r, r/4, r/16, … must agree.

A path to infinity has a pole, x ~ σ^(−w/c): the mean is still finite (the constant term), so
the *size* of the samples decides: it grows like (4)^(w/c) ≥ 4^(1/c) per radius step; growth of
at least half that on the last two steps (or a sample past ``bound``) is called infinity.

Tracking round the circle: chord by chord between the sample points (the path is analytic in t
off t = 1, and the chords stay at distance r cos(π/K) from it), each chord by the tracker's own
stepping (synth.homotopy.stepping._run, the one Newton core as corrector).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .stepping import COND_SINGULAR, END, _newton_h, _run, _scale, scaled_cond
from .tracker import System, _ParameterPath

SAMPLES = 16          # sample points per turn
RATIO = 0.25          # the next radius: r · RATIO
CHORD = (1e-4, 1.0, 0.5)   # a chord's step rule (predictor tolerance, largest step, first step)
CLOSE = 1e-6          # a turn closed when it returns to its start within this (relative)
AGREE = 1e-8          # two estimates agree within this (relative to 1 + |x|∞)


@dataclass
class Endgame:
    """Per path: the endpoint (NaN at infinity or where the endgame failed), its cycle number,
    the kind (``regular``: c = 1 and well-conditioned, ``singular``: c ≥ 2 or cond > 1e10,
    ``infinity``, ``failed``: the circles could not be tracked or the estimates did not agree),
    the last two estimates' relative difference and the condition number at the endpoint."""

    x: np.ndarray
    cycle: np.ndarray
    kind: np.ndarray
    change: np.ndarray
    cond: np.ndarray
    radius: np.ndarray      # the last radius used


def _segment(H, rows: np.ndarray, x: np.ndarray, ta: np.ndarray, tb: np.ndarray,
             tight: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Track each row from (complex) t = ta to t = tb on the straight segment: (x, reached)."""
    ta, tb = np.asarray(ta, complex), np.asarray(tb, complex)

    def G(local, y, u):
        h, hx, ht = H(rows[local], y, ta[local] + u * (tb[local] - ta[local]))
        return h, hx, None if ht is None else ht * (tb[local] - ta[local])[:, None]
    y, state, _ = _run(G, np.arange(len(rows)), x, 4000, np.inf, None, *tight)
    return y, (state == END) & np.all(np.isfinite(y), axis=1)


def _turns(H, rows, x, r, max_cycle: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Round the circle |1 − t| = r from x (at t = 1 − r) until each row closes: (estimate,
    cycle number (0: not closed within ``max_cycle`` turns or lost), largest sample size,
    the point at t = 1 − r again)."""
    m = len(rows)
    th = np.exp(2j * np.pi * np.arange(SAMPLES + 1) / SAMPLES)
    total = np.zeros(x.shape, complex)
    size = np.abs(x).max(axis=1)
    cycle = np.zeros(m, int)
    alive = np.ones(m, bool)
    cur, start = x.copy(), x.copy()
    for turn in range(1, max_cycle + 1):
        for k in range(SAMPLES):
            i = np.flatnonzero(alive)
            if not i.size:
                break
            total[i] += cur[i]
            ta, tb = np.full(i.size, 1 - r * th[k]), np.full(i.size, 1 - r * th[k + 1])
            cur[i], ok = _segment(H, rows[i], cur[i], ta, tb, CHORD)
            alive[i[~ok]] = False
            size[i[ok]] = np.maximum(size[i[ok]], np.abs(cur[i[ok]]).max(axis=1))
        i = np.flatnonzero(alive & (cycle == 0))
        back = np.abs(cur[i] - start[i]).max(axis=1) / _scale(start[i]) <= CLOSE
        cycle[i[back]] = turn
        alive[i[back]] = False
        if not alive.any():
            break
    est = np.where(cycle[:, None] > 0, total / np.maximum(cycle, 1)[:, None] / SAMPLES, np.nan)
    return est, cycle, size, cur


def cauchy(H, x0: np.ndarray, *, r0: float = 1e-2, radii: int = 7, max_cycle: int = 6,
           bound: float = 1e8, tight: tuple[float, float] = (1e-5, 0.02)) -> Endgame:
    """The Cauchy endgame (module doc) of the paths of ``H(rows, x, t)`` (t complex; h_t its
    derivative) that start at x0 (m, n) at t = 0: tracked to t = 1 − r0, then round circles of
    radius r0, r0/4, … (at most ``radii``) until two estimates agree."""
    x0 = np.atleast_2d(np.asarray(x0, complex))
    m = x0.shape[0]
    rows = np.arange(m)
    x, ok = _segment(H, rows, x0, np.zeros(m), np.full(m, 1 - r0), tight)
    out = Endgame(np.full(x0.shape, np.nan + 0j), np.zeros(m, int), np.full(m, "failed", object),
                  np.full(m, np.inf), np.full(m, np.inf), np.full(m, r0))
    live = np.flatnonzero(ok)
    prev = np.full(x0.shape, np.nan + 0j)
    sizes: list[np.ndarray] = []
    r = r0
    for step in range(radii):
        est, cyc, size, _ = _turns(H, rows[live], x[live], r, max_cycle)
        out.cycle[live], out.radius[live] = cyc, r
        sizes.append(np.full(m, np.nan))
        sizes[-1][live] = size
        far = size > bound * _scale(x0[live])
        out.kind[live[far]] = "infinity"
        # growth per radius step: ≥ half a pole's slowest (4^(1/c)) on the last step bars a finite
        # end, on the last two it is infinity (the mean of a pole's samples is finite: its constant)
        rising, grow = np.ones(live.size, bool), np.zeros(live.size, bool)
        need = 0.5 * np.log(1 / RATIO) / np.maximum(cyc, 1)
        if step >= 1:
            rising = np.log1p(sizes[-1][live]) - np.log1p(sizes[-2][live]) >= need
        if step >= 2:
            grow = rising & (np.log1p(sizes[-2][live]) - np.log1p(sizes[-3][live]) >= need)
        out.kind[live[grow]] = "infinity"
        change = np.abs(est - prev[live]).max(axis=1) / _scale(est)
        out.change[live] = change
        prev[live] = est
        done = (cyc > 0) & (change <= AGREE) & ~far & ~rising
        out.x[live[done]] = est[done]
        out.kind[live[done]] = "finite"
        # not closed (a cycle above max_cycle, or another branch point inside the circle: the
        # turn jumped) or not yet agreeing: the next, smaller circle, from the turn's start point
        nxt = live[~done & ~far & ~grow]
        if not nxt.size or step == radii - 1:
            break
        x[nxt], ok = _segment(H, rows[nxt], x[nxt], np.full(nxt.size, 1 - r), np.full(nxt.size, 1 - r * RATIO),
                              tight)
        live, r = nxt[ok], r * RATIO
    fin = np.flatnonzero(out.kind == "finite")
    if fin.size:
        one = np.ones(fin.size)
        with np.errstate(all="ignore"):
            y, conv, _ = _newton_h(H, fin, out.x[fin], one, 1e-13, 3, extra=1)
            keep = conv & np.all(np.isfinite(y), axis=1)
            out.x[fin[keep]] = y[keep]
            _, hx, _ = H(fin, out.x[fin], one)
            out.cond[fin] = scaled_cond(hx, out.x[fin])
        reg = (out.cycle[fin] == 1) & (out.cond[fin] <= COND_SINGULAR)
        out.kind[fin] = np.where(reg, "regular", "singular")
    return out


def multiplicity(x: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """(m,) how many of the rows of x (finite endpoints) end at each row's point (relative
    ``tol``): the multiplicity of a root when every path of a start system that counts it ends
    there (a nonsingular root: 1)."""
    x = np.atleast_2d(np.asarray(x, complex))
    fin = np.all(np.isfinite(x), axis=1)
    out = np.zeros(x.shape[0], int)
    if not fin.any():
        return out
    y = x[fin]
    d = np.abs(y[:, None, :] - y[None]).max(axis=2) / np.maximum(_scale(y)[:, None], _scale(y)[None])
    out[fin] = (d <= tol).sum(axis=1)
    return out


def parameter(F: System, x0: np.ndarray, p0: np.ndarray, p1: np.ndarray, gamma: complex, **kw) -> Endgame:
    """The Cauchy endgame of the gamma-trick parameter paths (synth.homotopy.tracker) from the
    solutions x0 (m, n) of F(·, p0) = 0 towards p1, with the route's own ``gamma``."""
    x0 = np.atleast_2d(np.asarray(x0, complex))
    return cauchy(_ParameterPath(F, p0, p1, gamma, x0.shape[0]), x0, **kw)
