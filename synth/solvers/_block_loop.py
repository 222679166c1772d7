"""The block-arrow Gauss-Newton iteration as one compiled call (issue 28, item 2; imported only
when numba is).

:func:`gn_blocks` is :func:`synth.solvers.newton.newton` with gauss_newton's step rule on the
block-arrow structure and Fig. 7's line search along a polynomial (``_LineSearch`` with
``residuals_along``), for a :class:`synth.solvers.blocks.CompiledView` whose fused kernel has
terms of two factors (the five-link's) and no finite bound — the same stopping rules, in the same
order, as ``_kernels.gn_loop`` is for a dense problem (tests/test_newton_core.py lists it). What
one iteration of the Python loop did in six compiled calls and numpy glue it does in four passes
over memory it holds for the whole solve (no allocation per iteration):

* :func:`jacobian_into` — J's values summed straight into block order from the factor values of
  the residual evaluation at the same x (``∂(c·v_a·v_b)/∂v_a = c·v_b``: no product array), with
  diag(JᵀJ) for the floor in the same pass (``_block_kernels._regularisation``'s sums);
* :func:`step_into` — ``_block_kernels.step_ordered``'s elimination (its helpers, the same
  operations in the same order) with the linear model's predicted decrease summed during the back
  substitution, while each block's rows are in cache (``_block_kernels.predicted``'s sums);
* :func:`search` — the trial points' ΦᵀΦ from the expansion in t without the (T, m) residuals;
* the accepted point's residual (its factor values serve the next Jacobian).

So the numbers are the Python loop's but for the order of three sums (‖Δx‖ and ‖x‖ of the cap
and xtol tests, ΦᵀΦ of the trial points: sequential here, BLAS / einsum there):
tests/test_block_loop.py. ``cache=True``: compiled once per machine.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._block_kernels import _back_ordered, _cho_solve, _cholesky, eliminate
from ._kernels import (
    DIVERGED_R,
    DIVERGED_START,
    LS_FAILED,
    MAX_ITER,
    SINGULAR,
    SMALL_STEP,
    SOLVED,
    STATIONARY,
    U,
    _factors_into,
    _terms_into,
)

__all__ = ["DIVERGED_R", "DIVERGED_START", "LS_FAILED", "MAX_ITER", "SINGULAR", "SMALL_STEP",
           "SOLVED", "STATIONARY", "entries_of", "entry_order", "gn_blocks", "jacobian_into",
           "search", "slots", "step_into"]


@njit(cache=True)
def _residual_at(x, W, K, out):
    """Φ at ``x`` into ``out`` with every factor recomputed: the dense loop's ``_kernels._residual_at``
    redoes only the live ones and reads the list from its own work tuple, which this loop's W is not."""
    z, y, v, d = W[0], W[1], W[2], W[3]
    z[:x.size] = x
    _factors_into(z, K, y, v, d, False)
    _terms_into(K, v, out)


@njit(cache=True)
def _sumsq(a):
    s = 0.0
    for i in range(a.size):
        s += a[i] * a[i]
    return s


@njit(cache=True)
def jacobian_into(v, tab, pj, fj, sptr, vals, dcol, N, nb, mb, ptr, ecol):
    """J's values in block order into ``vals``: entry e is the sum, in kernel-entry order, of its
    kernel entries j (``sptr``) ``c·v[fj[j]]·u`` with (c, u) = ``tab[:, pj[j]]`` — the term's
    coefficient and the form's entry (``products_into``'s c·Π_{l≠k} v_l for two factors, times
    e_u, as ``jacobian_values`` adds them), read from :func:`entry_order`'s table of the distinct
    pairs (a few: the five-link's are 4) instead of two float copies per entry (16 B) or two
    indices into coef and e_u (scattered reads: twice the time). ``dcol``: diag(JᵀJ), row by row."""
    n_q = N * nb
    dcol[:] = 0.0
    for R in range(ptr.size - 1):
        base = (R // mb) * nb if R < N * mb else 0
        for e in range(U(ptr[R]), U(ptr[R + 1])):  # (unsigned: see _kernels.U)
            s = 0.0
            for j in range(U(sptr[e]), U(sptr[e + 1])):
                q = U(pj[j])
                s += tab[0, q] * v[U(fj[j])] * tab[1, q]
            vals[e] = s
            c = ecol[e]
            if c < nb:
                dcol[U(base + c)] += s * s
            else:
                dcol[U(n_q + c - nb)] += s * s


@njit(cache=True)
def _same(a, b):
    """a and b the same float64, to the bit (not ``==``: −0.0 is not 0.0; NaN is never the same)."""
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


@njit(cache=True)
def entry_order(slot, e_q, F, coef, e_u, sptr, pj, fj, most):
    """:func:`jacobian_into`'s structure from each kernel entry's block-order slot into (sptr, pj,
    fj) (the caller's: numpy counts them), each slot's entries in kernel-entry order (a stable
    counting sort, linear in the entries); returns the table of pairs (coefficient of the entry's
    term, the form's entry) that ``pj`` indexes: the distinct pairs in kernel-entry order when
    there are at most ``most``, else one pair per entry (``pj[j] = j``: any problem, more bytes)."""
    T, nval = F.shape[1], sptr.size - 1
    tab = np.empty((2, most))
    k = 0
    for e in range(slot.size):  # the distinct pairs (bit patterns), in entry order
        i = e_q[e] % T
        c, u = coef[i], e_u[e]
        q = 0
        while q < k and not (_same(tab[0, q], c) and _same(tab[1, q], u)):
            q += 1
        if q == k:
            if k == most:
                k = -1
                break
            tab[0, k], tab[1, k] = c, u
            k += 1
    sptr[:] = 0
    for e in range(slot.size):
        sptr[slot[e] + 1] += 1
    for j in range(nval):
        sptr[j + 1] += sptr[j]
    pos = sptr[:-1].copy()
    if k < 0:
        tab = np.empty((2, slot.size))
    for e in range(slot.size):
        j = pos[slot[e]]
        pos[slot[e]] += 1
        kk = e_q[e] // T
        i = e_q[e] - kk * T
        c, u = coef[i], e_u[e]
        fj[j] = F[1 - kk, i]
        if k < 0:
            tab[0, j], tab[1, j] = c, u
            pj[j] = j
        else:
            q = 0
            while not (_same(tab[0, q], c) and _same(tab[1, q], u)):
                q += 1
            pj[j] = q
    return tab[:, :k].copy() if k >= 0 else tab


@njit(cache=True)
def entries_of(dest, rdest, N, nb, nd, mb, m0):
    """:meth:`synth.core.blockarrow.BlockArrow.entries_of` (numpy: a stable argsort of each
    entry's (row, column) key) by a stable counting sort of the rows and an insertion sort of each
    row's few entries by column: the same five arrays (tests/test_block_loop.py)."""
    w, nrow, n = nb + nd + 1, N * mb + m0, dest.size
    a = N * mb * w
    row, col = np.empty(n, np.int64), np.empty(n, np.int64)
    ptr = np.zeros(nrow + 1, np.int64)
    for e in range(n):
        d = np.int64(dest[e])
        if d < a:
            row[e], col[e] = d // w, d % w
        else:
            row[e], col[e] = N * mb + (d - a) // (nd + 1), nb + (d - a) % (nd + 1)
        ptr[row[e] + 1] += 1
    for R in range(nrow):
        ptr[R + 1] += ptr[R]
    pos = ptr[:-1].copy()
    order = np.empty(n, np.int64)
    for e in range(n):
        order[pos[row[e]]] = e
        pos[row[e]] += 1
    ecol, qend = np.empty(n, np.int64), np.empty(nrow, np.int64)
    for R in range(nrow):
        lo, hi = ptr[R], ptr[R + 1]
        for k in range(lo + 1, hi):  # stable: an entry moves only past larger columns
            e, j = order[k], k - 1
            while j >= lo and col[order[j]] > col[e]:
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = e
        q = lo
        for k in range(lo, hi):
            ecol[k] = col[order[k]]
            if ecol[k] < nb:
                q += 1
        qend[R] = q
    rsrc = np.full(nrow, -1, np.int64)
    for i in range(rdest.size):
        d = np.int64(rdest[i])
        rsrc[d // w if d < a else N * mb + (d - a) // (nd + 1)] = i
    return ptr, qend, ecol, order, rsrc


@njit(cache=True)
def slots(order, e_entry):
    """Each kernel entry's place in block order: the inverse of ``order`` at its CSR entry."""
    at = np.empty(order.size, np.int64)
    for k in range(order.size):
        at[order[k]] = k
    out = np.empty(e_entry.size, np.int64)
    for e in range(e_entry.size):
        out[e] = at[e_entry[e]]
    return out


@njit(cache=True)
def _floor(dcol, reg, floor):
    """reg ← μ·max(dᵢ, ε) + ε with μ = 0 (Gauss-Newton), ε = floor × max d (_regularisation's)."""
    top = 0.0
    for i in range(dcol.size):
        if dcol[i] > top:
            top = dcol[i]
    fl = floor * (top if top > 0.0 else 1.0)
    for i in range(dcol.size):
        reg[i] = 0.0 * max(dcol[i], fl) + fl


@njit(cache=True)
def _row_dot(vals, a, m, b, nb, ecol, dq, db):
    """(JΔx)_R of a row with entries a..b: its pose entries (a..m) on ``dq``, its design ones on ``db``."""
    u, u_nb = 0.0, U(nb)
    for e in range(U(a), U(m)):  # (unsigned: see _kernels.U)
        u += vals[e] * dq[U(ecol[e])]
    for e in range(U(m), U(b)):
        u += vals[e] * db[U(ecol[e]) - u_nb]
    return u


@njit(cache=True)
def step_into(vals, r, reg, N, nb, nd, mb, ptr, qend, ecol, rsrc, B):
    """step_ordered's (Δx, Jᵀr) into B's dx and g, and the linear model's predicted decrease
    −(2 gᵀΔx + ‖JΔx‖²) (``predicted``'s sums: rows in order, then gᵀΔx); (False, 0) when a
    factor is not positive definite (Δx is then NaN, as step_ordered leaves it)."""
    g, Ls, t, rv, dx, y = B[1], B[2], B[6], B[7], B[8], B[9]
    n_q, nrow = N * nb, ptr.size - 1
    for R in range(nrow):
        k = rsrc[R]
        rv[R] = r[U(k)] if k >= 0 else 0.0
    if not eliminate(vals, rv, reg, N, nb, nd, mb, ptr, qend, ecol, B[0], B[1], B[2], B[3], B[4], B[5], B[6]):
        dx[:] = np.nan
        return False, 0.0
    S = B[0]
    if nd and not _cholesky(S, nd):
        dx[:] = np.nan
        return False, 0.0
    _cho_solve(S, t, nd)
    s = 0.0
    for i in range(N):
        _back_ordered(vals, rv, t, Ls[i], i * mb, (i + 1) * mb, nb, ptr, qend, ecol, y)
        dx[i * nb:(i + 1) * nb] = y
        for R in range(i * mb, (i + 1) * mb):
            u = _row_dot(vals, ptr[R], qend[R], ptr[R + 1], nb, ecol, y, t)
            s += u * u
    dx[n_q:] = t
    for R in range(N * mb, nrow):
        u = _row_dot(vals, ptr[R], qend[R], ptr[R + 1], nb, ecol, dx, t)
        s += u * u
    gd = 0.0
    for i in range(g.size):
        gd += g[i] * dx[i]
    return True, -(2.0 * gd + s)


@njit(cache=True)
def _expand(dx, K, y, A):
    """Φ(x + tΔx) = c₀ + t c₁ + t² c₂ per row into A's c₀, c₁, c₂ (``_block_kernels.along``'s sums;
    ``y``: the forms at x)."""
    F, coef, trow = K[6], K[7], K[8]
    mfid, mcols, mvals = K[15:18]
    dy, c0, c1, c2 = A[0], A[1], A[2], A[3]
    dy[:] = 0.0
    for i in range(mfid.size):  # (unsigned indices: see _kernels.U)
        dy[U(mfid[i])] += dx[U(mcols[i])] * mvals[i]
    c0[:] = 0.0
    c1[:] = 0.0
    c2[:] = 0.0
    for i in range(coef.size):
        a, b = U(F[0, i]), U(F[1, i])
        pa, qa = coef[i] * y[a], coef[i] * dy[a]
        r = U(trow[i])
        c0[r] += pa * y[b]
        c1[r] += pa * dy[b] + qa * y[b]
        c2[r] += qa * dy[b]


@njit(cache=True)
def search(x, f, dx, W, K, ts, A, xn, rn):
    """Fig. 7 (gauss_newton._LineSearch along a polynomial): the first of the least ΦᵀΦ of the n
    trial points t·span, the span shrunk ÷ n up to four times; the accepted point and its
    residual (evaluated, not expanded) into ``xn``, ``rn``. Returns (found, its ΦᵀΦ)."""
    _expand(dx, K, W[1], A)
    c0, c1, c2, FT = A[1], A[2], A[3], A[4]
    n, m = ts.size, c0.size
    w1, w2 = np.empty(n), np.empty(n)
    span = 1.0
    for _ in range(4):
        for t in range(n):
            tt = ts[t] * span
            w1[t], w2[t] = tt ** 1, tt ** 2
        FT[:] = 0.0
        for i in range(m):  # one pass over c₀, c₁, c₂ for all n trial points (each a sum in row order)
            a, b, c = c0[i], c1[i], c2[i]
            for t in range(n):
                u = 0.0 + a + w1[t] * b + w2[t] * c
                FT[t] += u * u
        k = -1
        for t in range(n):
            if not np.isfinite(FT[t]):
                FT[t] = np.inf
            if k < 0 or FT[t] < FT[k]:
                k = t
        if FT[k] < f:
            tt = ts[k] * span
            for i in range(x.size):
                xn[i] = x[i] + tt * dx[i]
            _residual_at(xn, W, K, rn)
            return True, _sumsq(rn)
        span /= n
    return False, f


@njit(cache=True)
def gn_blocks(x, K, W, A, B, Z, ts, tol, max_iter, ftol, xtol, cap, floor, N, nb, nd, mb):
    """newton() with gauss_newton's block-arrow step rule and Fig. 7's search along the polynomial
    (min_iter 0, no stall test, xref None), every array preallocated by the caller: ``W`` (z, forms,
    factor values, f′, r, r at the trial, x at the trial), ``A`` (:func:`search`'s), ``B``
    (:func:`step_into`'s, then J's values, diag(JᵀJ), the floor per unknown), ``Z`` the structure
    (ptr, qend, ecol, rsrc, then :func:`jacobian_into`'s sptr, pj, fj, tab). ``x``: the start, its
    residual is evaluated here. Returns (x, r, f, iterations, stop code, ratio or step size,
    the accepted iterates (the start first), their ΦᵀΦ)."""
    ptr, qend, ecol, rsrc, sptr, pj, fj, tab = Z
    r, rn, xn = W[4], W[5], W[6]
    dx, vals, dcol, reg = B[8], B[10], B[11], B[12]
    x = x.copy()
    _residual_at(x, W, K, r)
    f = _sumsq(r)
    xs, fs = [x.copy()], [f]
    if not np.isfinite(f):
        return x, r, f, 0, DIVERGED_START, 0.0, xs, fs
    for it in range(1, max_iter + 2):
        if f <= tol:
            return x, r, f, it - 1, SOLVED, 0.0, xs, fs
        if it > max_iter:
            break
        jacobian_into(W[2], tab, pj, fj, sptr, vals, dcol, N, nb, mb, ptr, ecol)  # v: r's at x
        _floor(dcol, reg, floor)
        ok, pred = step_into(vals, r, reg, N, nb, nd, mb, ptr, qend, ecol, rsrc, B)
        if not ok or not np.all(np.isfinite(dx)):  # KernelStructure.normal_step's LinAlgError
            return x, r, f, it, SINGULAR, 0.0, xs, fs
        if ftol >= 0 and pred <= ftol * f:
            return x, r, f, it - 1, STATIONARY, pred / f if f else 0.0, xs, fs
        if cap < np.inf:
            nrm = np.sqrt(_sumsq(dx))
            if nrm > cap:
                dx *= cap / nrm
        found, fn = search(x, f, dx, W, K, ts, A, xn, rn)
        if not found:
            return x, r, f, it, LS_FAILED, 0.0, xs, fs
        x, xn, r, rn, f = xn, x, rn, r, fn  # xn now holds the previous iterate
        xs.append(x.copy())
        fs.append(f)
        if not np.isfinite(f):
            return x, r, f, it, DIVERGED_R, 0.0, xs, fs
        if xtol >= 0:
            s = 0.0
            for i in range(x.size):
                s += (x[i] - xn[i]) ** 2
            size = np.sqrt(s)
            if size <= xtol * (xtol + np.sqrt(_sumsq(x))):
                return x, r, f, it, SMALL_STEP, size, xs, fs
    return x, r, f, max_iter, MAX_ITER, 0.0, xs, fs
