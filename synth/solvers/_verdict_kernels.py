"""The compiled pass after a compiled Gauss-Newton solve (issue 28, item 5): numba, optional.

One call (:func:`post`) computes from the loop's final iterate everything of the verdict that is
numbers, reading the flat arrays of :func:`synth.solvers.compiled.arrays` with the kernels of
:mod:`synth.solvers._kernels` (imported, never changed):

* the dense J of the scaled problem at its final iterate (:func:`_kernels.jacobian`, the rank
  report's matrix);
* whether that J has full column rank *proven* (:func:`full_rank_proven`: no SVD then);
* ΦᵀΦ of the model as written along the history and at the result (``residual`` and BLAS ddot:
  the numbers of :func:`synth.solvers.compiled.history_costs`);
* the mechanism size (bounding-box diagonal of the points, its norm by BLAS ddot as numpy's
  ``norm`` of a vector), every element's scaled error |e| / (tol · size^k), the worst hard
  element (the first of the largest, as ``np.argmax``) and whether every hard row and every
  joint row holds — the arithmetic of :meth:`synth.solvers.verdict.Plan.judge`, element by
  element, on the flat error vector the numpy code computed (each kind's own ``compute_error``:
  the verdict reads the same errors either way).

and per target row whether it holds as a hard row and its largest |error| (what
:meth:`synth.solvers.verdict.Plan.target_numbers` reduces per target group). The lean path of a
repeated solve calls the loop and the numbers that need no error vector as one
(:func:`solve_post`: the loop, the canonical signs, the history in the model's units, J, the
proof, the costs, the size) and :func:`judge` once Python has the errors.

Python then only builds the records (:func:`synth.solvers.front.result_of`).
tests/test_fast_verdict.py compares the verdict of this pass with the numpy one on every
example, to the last bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._block_kernels import _cholesky
from ._kernels import _dot, _ints, gn_loop, jacobian, residual


@njit(cache=True)
def _costs_into(X, K, consts, out, ints):
    nx = X.shape[1]
    z = np.empty(nx + consts.size)  # one z = [x_t, consts] for every row
    z[nx:] = consts
    for t in range(X.shape[0]):
        z[:nx] = X[t]
        r = residual(z, K)
        out[t] = _dot(r, r, ints)


@njit(cache=True)
def _size(z, pix, ints):
    """outcome._diagonal(z[pix]): max − min per column (NaN propagates as numpy's), its norm; 1
    when that is not a positive finite number (or there is no point)."""
    P, d = pix.shape
    if P == 0 or d == 0:
        return 1.0
    span = np.empty(d)
    for j in range(d):
        lo = hi = z[pix[0, j]]
        for i in range(1, P):
            v = z[pix[i, j]]
            if not np.isnan(hi) and (np.isnan(v) or v > hi):
                hi = v
            if not np.isnan(lo) and (np.isnan(v) or v < lo):
                lo = v
        span[j] = hi - lo
    s = np.sqrt(_dot(span, span, ints))
    return s if s > 0 and np.isfinite(s) else 1.0


#: the proof's bound on ‖L‖_F·‖L⁻¹‖_F (see :func:`full_rank_proven`)
PROOF_BOUND = 1e5
#: up to this many unknowns the proof is tried (its cost grows as n³; the SVD's overhead does not)
PROOF_MAX_N = 80


@njit(cache=True)
def full_rank_proven(J):
    """True when J (m ≥ n) provably has rank n by the rank report's rule (no singular value below
    1e-9 × the largest). G = JᵀJ = LLᵀ (Cholesky): s_i(J)² = λ_i(G), and λ_max ≤ ‖L‖_F²,
    λ_min ≥ 1/‖L⁻¹‖_F² for the computed L, which is exact for JᵀJ + δG with
    ‖δG‖ ≲ (m + n)·n·ε·s_max² (the product's and the factorisation's rounding; asked ≤ 1e-11 s_max²
    here, else not proven). ‖L‖_F‖L⁻¹‖_F ≤ 1e5 then gives s_min² ≥ (1e-10 − 1e-11) s_max², i.e.
    s_min > 9e-6 s_max — far above the rule's 1e-9. False (not proven: the SVD decides) otherwise,
    or when the factorisation meets a pivot ≤ 0."""
    m, n = J.shape
    if n == 0 or m < n or n > PROOF_MAX_N or (m + n) * n * 2.3e-16 > 1e-11:
        return False
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            acc = 0.0
            for r in range(m):
                acc += J[r, i] * J[r, j]
            L[i, j] = acc
    if not _cholesky(L, n):  # in place (lower), the block kernel's own factorisation
        return False
    fro = 0.0
    for i in range(n):
        for j in range(i + 1):
            fro += L[i, j] * L[i, j]
    inv = np.zeros((n, n))  # L⁻¹, lower, by forward substitution of the identity
    finv = 0.0
    for c in range(n):
        for i in range(c, n):
            acc = 1.0 if i == c else 0.0
            for k in range(c, i):
                acc -= L[i, k] * inv[k, c]
            inv[i, c] = acc / L[i, i]
            finv += inv[i, c] * inv[i, c]
    prod = np.sqrt(fro * finv)
    return np.isfinite(prod) and prod <= PROOF_BOUND


@njit(cache=True)
def post(xs, K, cs, X, x, co, e, pix, powers, power_of, hard, joint, tol, t_el, t_ptr):
    """(J of the scaled problem at ``xs``, its full column rank proven, ΦᵀΦ at every row of ``X``
    and at ``x`` (the model's problem), size, then :func:`judge`'s numbers). See the module
    docstring. ``K``: the kernel arrays of both problems (scaling changes constants only: ``cs``
    the scaled problem's, ``co`` the model's; the caller checks that the arrays are equal)."""
    J, proven, costs, size = _head(xs, K, cs, X, x, co, pix)
    scaled, lim, k, hard_ok, joints_ok, held, offs = judge(e, size, powers, power_of, hard, joint, tol, t_el, t_ptr)
    return J, proven, costs, size, scaled, lim, k, hard_ok, joints_ok, held, offs


@njit(cache=True)
def _head(xs, K, cs, X, x, co, pix):
    """:func:`post`'s numbers that need no error vector: J at ``xs``, proven, the costs, size."""
    J = jacobian(np.concatenate((xs, cs)), K, xs.size)
    proven = full_rank_proven(J)
    ints = _ints()
    costs = np.empty(X.shape[0] + 1)
    _costs_into(X, K, co, costs, ints)
    zo = np.concatenate((x, co))
    r = residual(zo, K)
    costs[X.shape[0]] = _dot(r, r, ints)
    return J, proven, costs, _size(zo, pix, ints)


@njit(cache=True)
def judge(e, size, powers, power_of, hard, joint, tol, t_el, t_ptr):
    """The scaled errors |e| / (tol · size^k), the limit per distinct power, the worst hard
    element (−1: none), hard rows hold, joint rows hold (:meth:`synth.solvers.verdict.Plan.judge`),
    and per target row (its elements ``t_el[t_ptr[j]:t_ptr[j + 1]]``) whether it holds as a hard
    row and its largest |error| (NaN when one is: ``np.maximum.reduce``'s), as
    :meth:`synth.solvers.verdict.Plan.target_numbers` reads them."""
    lim = np.empty(powers.size)
    for i in range(powers.size):
        lim[i] = tol * size ** powers[i]
    scaled = np.empty(e.size)
    for i in range(e.size):
        s = np.abs(e[i]) / lim[power_of[i]]
        scaled[i] = s if np.isfinite(s) else np.inf
    k = -1
    for j in range(hard.size):
        if k < 0 or scaled[hard[j]] > scaled[hard[k]]:
            k = j
    hard_ok = k < 0 or scaled[hard[k]] <= 1.0
    joints_ok = True
    for j in range(joint.size):
        if not scaled[joint[j]] <= 1.0:
            joints_ok = False
    n = t_ptr.size - 1
    held = np.empty(n, np.bool_)
    offs = np.empty(n)
    for j in range(n):
        big = 0.0  # the scaled errors are never NaN (not finite: inf)
        off = 0.0
        for q in range(t_ptr[j], t_ptr[j + 1]):
            g = t_el[q]
            if q == t_ptr[j] or scaled[g] > big:
                big = scaled[g]
            a = np.abs(e[g])
            if q == t_ptr[j] or np.isnan(a) or a > off:
                off = a if not np.isnan(off) else off
        held[j] = big <= 1.0
        offs[j] = off
    return scaled, lim, k, hard_ok, joints_ok, held, offs


@njit(cache=True)
def _flip(x, ix, lo, hi):
    """:func:`synth.solvers.front._canonical_signs` in place, its flippable variables ``ix``."""
    for i in ix:
        if x[i] < 0 and lo[i] <= -x[i] <= hi[i]:
            x[i] = -x[i]


@njit(cache=True)
def solve_post(x0, K, cs, lower, upper, ts, use_along, cost_tol, max_iter, ftol, xtol, cap, floor,
               flip_s, flip_o, lo_o, hi_o, f, co, pix):
    """The lean path's one compiled call (issue 28): :func:`synth.solvers._kernels.gn_loop` from
    ``x0`` (its arguments as ``compiled.loop_args`` gives them), the canonical signs on the
    scaled problem (``flip_s``, its bounds ``lower``/``upper``) and, after the factor ``f`` back,
    on the model's (``flip_o``, ``lo_o``/``hi_o``), the history in the model's units, and
    :func:`_head` at the result. Returns (iterations, stop code, ratio or step, ΦᵀΦ, xs, x, the
    history, J, proven, the costs, size); the error vector's part (:func:`judge`) follows once
    Python has the errors."""
    xf, _, fc, it, code, val, X, _, nt = gn_loop(x0, K, cs, lower, upper, ts, use_along, cost_tol, max_iter,
                                                 ftol, xtol, cap, floor)
    xs = xf.copy()
    _flip(xs, flip_s, lower, upper)
    x = xs * f
    _flip(x, flip_o, lo_o, hi_o)
    Xo = X[:nt] * f
    J, proven, costs, size = _head(xs, K, cs, Xo, x, co, pix)
    return it, code, val, fc, xs, x, Xo, J, proven, costs, size
