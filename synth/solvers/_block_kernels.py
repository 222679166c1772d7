"""The numba-compiled block-arrow normal equations (issue 28, item 2; imported only when numba is).

:func:`normal_step` solves ``(JᵀJ + μD + εI) Δx = −Jᵀr`` on the structure of
:class:`synth.core.blockarrow.BlockArrow` with the same D and floor ε as its numpy
:meth:`~synth.core.blockarrow.BlockArrow.normal_step`, by the same elimination (each precision
point's ``qⁱ`` block, then the Schur complement in ``b``), one block at a time:

* ``Hᵢ = QᵢᵀQᵢ``, ``Gᵢ = QᵢᵀBᵢ``, ``gᵢ = Qᵢᵀrᵢ`` and the ``b`` sums are formed from the nonzeros
  of each row of J (a row of the five-link touches 1-6 pose and 1-3 design unknowns: a tenth of
  the dense block product numpy's batched matmul does);
* ``Hᵢ + reg`` (symmetric positive definite: the floor makes it so) is factorised by Cholesky
  rather than numpy's LU, ``Wᵢ = Lᵢ⁻¹[Gᵢ | gᵢ]``, and ``S −= WᵢᵀWᵢ`` — the same Schur complement,
  summed by one BLAS product per :data:`CHUNK` stacked blocks (a third of the step's time when
  written as loops);
* back substitution ``dqᵢ = −Hᵢ⁻¹ Qᵢᵀ(Bᵢ db + rᵢ)`` from the stored ``Lᵢ`` (``Gᵢ db + gᵢ`` without
  keeping ``Gᵢ``: memory N·nb² instead of N·nb·(nb+nd)).

A :class:`synth.solvers.blocks.CompiledView` writes J's values straight into block order
(:func:`jacobian_values` with block slots; only the fused kernel's entries, the CSR pattern's
other slots being structural zeros) and solves them by :func:`step_ordered` (no gather), its
predicted decrease by :func:`predicted` and Φ along the step by :func:`along`.

So the numbers differ from numpy's only by rounding (summation order, Cholesky vs LU): the
tolerance of the equality test is the conditioning's (tests/test_block_kernels.py).
``cache=True``: compiled once per machine (numba's cache beside this file).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._kernels import U, _dsyrk, _values, forms, products_into
from ._kernels import along as _along


@njit(cache=True)
def _cholesky(A, n):
    """In place: the lower Cholesky factor of the leading n × n of A; False if not positive."""
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    return True


@njit(cache=True)
def _cho_solve(L, y, n):
    """In place: y ← (L Lᵀ)⁻¹ y (unsigned indices: see ``_kernels.U``)."""
    for i in range(U(n)):
        s = y[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for j in range(U(n)):
        i = U(n) - U(1) - j
        s = y[i]
        for k in range(i + U(1), U(n)):
            s -= L[k, i] * y[k]
        y[i] = s / L[i, i]


@njit(cache=True)
def _regularisation(vals, damping, floor, N, nb, nd, mb, ptr, ecol):
    """μ·max(dᵢ, ε) + ε per unknown, d = diag(JᵀJ), ε = floor × max d (common.normal_step's)."""
    n_q = N * nb
    d = np.zeros(n_q + nd)
    for R in range(ptr.size - 1):
        base = (R // mb) * nb if R < N * mb else 0
        for e in range(ptr[R], ptr[R + 1]):
            c = ecol[e]
            v = vals[e]
            if c < nb:
                d[base + c] += v * v
            else:
                d[n_q + c - nb] += v * v
    top = 0.0
    for i in range(d.size):
        if d[i] > top:
            top = d[i]
    fl = floor * (top if top > 0.0 else 1.0)
    reg = np.empty(d.size)
    for i in range(d.size):
        reg[i] = damping * max(d[i], fl) + fl
    return reg


@njit(cache=True)
def _products(vals, rv, R0, R1, nb, nd, ptr, qend, ecol, H, W, S, gb):
    """Rows R0..R1: H += QᵀQ, W[:, :nd] += QᵀB, W[:, nd] += Qᵀr, S += BᵀB (upper triangle),
    gb += Bᵀr, from J's values ``vals`` and r ``rv`` in row order. A row's entries on q come
    first (``qend``: where its b entries begin). Indices read from arrays are taken unsigned
    (``_kernels.U``): they are never negative, and a signed one costs a wrap-around test per access
    (a third of this loop's time)."""
    u_nb, u_nd = U(nb), U(nd)
    for R in range(R0, R1):
        r = rv[R]
        a, m, b = U(ptr[R]), U(qend[R]), U(ptr[R + 1])
        for e in range(a, m):
            c = U(ecol[e])
            ve = vals[e]
            for f in range(a, m):
                H[c, U(ecol[f])] += ve * vals[f]
            for f in range(m, b):
                W[c, U(ecol[f]) - u_nb] += ve * vals[f]
            W[c, u_nd] += ve * r
        for e in range(m, b):
            c = U(ecol[e]) - u_nb
            ve = vals[e]
            for f in range(e, b):
                S[c, U(ecol[f]) - u_nb] += ve * vals[f]
            gb[c] += ve * r


#: blocks whose Lᵢ⁻¹[Gᵢ | gᵢ] are stacked before one BLAS dsyrk adds their WᵢᵀWᵢ to the Schur
#: complement: 32 × 15 rows stay in cache, and OpenBLAS runs a rank-480 update of a 20 × 20
#: triangle on one thread (measured: CPU time below wall time; two cores shared by several
#: processes make its threads a loss)
CHUNK = 32


@njit(cache=True)
def _forward(H, W, nb, nd):
    """W ← L⁻¹W with L the Cholesky factor of H (in place); False if H is not positive definite."""
    if not _cholesky(H, nb):
        return False
    for k in range(nb):  # forward substitution, row by row
        for j in range(k):
            lkj = H[k, j]
            for c in range(nd + 1):
                W[k, c] -= lkj * W[j, c]
        inv = 1.0 / H[k, k]
        for c in range(nd + 1):
            W[k, c] *= inv
    return True


@njit(cache=True)
def _schur_add(Wc, rows, P):
    """P += WcᵀWc over the first ``rows`` stacked rows, its upper triangle only (:func:`_mirror`
    fills the rest once): one BLAS dsyrk, half the products of a general matrix product. Wc (C
    order, rows × n) is the n × rows matrix A of Fortran's dsyrk('L', 'N'), whose lower triangle
    of A·Aᵀ is P's upper one in C order."""
    if rows:
        ints = np.zeros(2, np.int64)
        ints[0], ints[1] = P.shape[0], rows
        chars, one = np.array([76, 78], np.uint8), np.ones(1)  # 'L', 'N'; alpha = beta = 1
        _dsyrk(chars[0:].ctypes, chars[1:].ctypes, ints[0:].ctypes, ints[1:].ctypes, one.ctypes,
               Wc.ctypes, ints[0:].ctypes, one.ctypes, P.ctypes, ints[0:].ctypes)


@njit(cache=True)
def _mirror(P):
    """P's lower triangle from its upper one (what :func:`_schur_add` summed)."""
    for a in range(P.shape[0]):
        for b in range(a + 1, P.shape[0]):
            P[b, a] = P[a, b]


@njit(cache=True)
def _back_ordered(vals, rv, db, L, R0, R1, nb, ptr, qend, ecol, y):
    """y = −Hᵢ⁻¹ Qᵢᵀ(Bᵢ db + rᵢ) = −Hᵢ⁻¹(Gᵢ db + gᵢ) over the block's rows R0..R1 (a row's
    entries on b are those from ``qend``, in entry order; unsigned indices as in :func:`_products`)."""
    y[:] = 0.0
    u_nb = U(nb)
    for R in range(R0, R1):
        u = rv[R]
        a, m, b = U(ptr[R]), U(qend[R]), U(ptr[R + 1])
        for e in range(m, b):
            u += vals[e] * db[U(ecol[e]) - u_nb]
        for e in range(a, m):
            y[U(ecol[e])] += vals[e] * u
    _cho_solve(L, y, nb)
    for k in range(nb):
        y[k] = -y[k]


@njit(cache=True)
def eliminate(vals, rv, reg, N, nb, nd, mb, ptr, qend, ecol, S, g, Ls, H, Wc, P, t):
    """The elimination half of the step, into the caller's arrays: each block's products, its
    Cholesky factor (in ``Ls[i]``, in place) and L⁻¹[G | g], then the Schur complement ``S`` and
    its right-hand side ``t``; ``g`` gets Jᵀr. False when a factor is not positive definite."""
    n_q, nrow = N * nb, ptr.size - 1
    S[:, :] = 0.0
    g[:] = 0.0
    P[:, :] = 0.0
    gb = g[n_q:]
    for i in range(N):
        j = i % CHUNK
        if j == 0:
            _schur_add(Wc, CHUNK * nb if i else 0, P)
        W = Wc[j * nb:(j + 1) * nb]
        Hi = Ls[i]
        Hi[:, :] = 0.0
        W[:, :] = 0.0
        _products(vals, rv, i * mb, (i + 1) * mb, nb, nd, ptr, qend, ecol, Hi, W, S, gb)
        for k in range(nb):
            Hi[k, k] += reg[i * nb + k]
            g[i * nb + k] = W[k, nd]
        if not _forward(Hi, W, nb, nd):
            return False
    _schur_add(Wc, ((N - 1) % CHUNK + 1) * nb if N else 0, P)
    _mirror(P)
    _products(vals, rv, N * mb, nrow, nb, nd, ptr, qend, ecol, H, Wc[:nb], S, gb)
    for a in range(nd):
        for b in range(a + 1, nd):
            S[b, a] = S[a, b]
    for a in range(nd):
        for b in range(nd):
            S[a, b] -= P[a, b]
        S[a, a] += reg[n_q + a]
        t[a] = P[a, nd] - gb[a]
    return True


@njit(cache=True)
def normal_step(data, r, damping, floor, N, nb, nd, mb, ptr, qend, ecol, esrc, rsrc):
    """(Δx, Jᵀr) of the regularised normal equations from the CSR data of J: its values in
    block order (``esrc``: each entry's index into ``data``), then :func:`step_ordered`."""
    vals = np.empty(esrc.size)  # J's values in block order, once: every pass reads them in turn
    for e in range(esrc.size):
        vals[e] = data[esrc[e]]
    return step_ordered(vals, r, damping, floor, N, nb, nd, mb, ptr, qend, ecol, rsrc)


@njit(cache=True)
def step_ordered(vals, r, damping, floor, N, nb, nd, mb, ptr, qend, ecol, rsrc):
    """(Δx, Jᵀr) of the regularised normal equations; Δx is NaN when a factor is not positive
    definite (the caller raises, as the numpy path does on a non-finite step).

    ``vals``: J's values in block order. Rows (``ptr``: CSR over ``N·mb`` padded block rows, then
    the ``m₀`` design-only rows; ``qend``: where each row's entries on b begin): each entry's
    column ``ecol`` (``< nb``: pose unknown of its block, else ``nb + design index``); ``rsrc``:
    each row's residual index (−1: padding). The Schur complement's ΣWᵢᵀWᵢ (and Σ Wᵢᵀwᵢ, its last
    column) is summed by one BLAS product per :data:`CHUNK` blocks."""
    n_q = N * nb
    nrow = ptr.size - 1
    rv = np.zeros(nrow)
    for R in range(nrow):
        if rsrc[R] >= 0:
            rv[R] = r[rsrc[R]]
    reg = _regularisation(vals, damping, floor, N, nb, nd, mb, ptr, ecol)
    S, g, Ls, H = np.empty((nd, nd)), np.empty(n_q + nd), np.empty((N, nb, nb)), np.empty((nb, nb))
    Wc, P, t = np.empty((CHUNK * nb, nd + 1)), np.empty((nd + 1, nd + 1)), np.empty(nd)
    dx = np.full(n_q + nd, np.nan)
    if not eliminate(vals, rv, reg, N, nb, nd, mb, ptr, qend, ecol, S, g, Ls, H, Wc, P, t):
        return dx, g
    if nd and not _cholesky(S, nd):
        return dx, g
    _cho_solve(S, t, nd)
    y = np.empty(nb)
    for i in range(N):
        _back_ordered(vals, rv, t, Ls[i], i * mb, (i + 1) * mb, nb, ptr, qend, ecol, y)
        dx[i * nb:(i + 1) * nb] = y
    dx[n_q:] = t
    return dx, g


@njit(cache=True)
def jacobian_values(z, K, nnz, slot):
    """The CSR data of J (``nnz`` values) of a problem whose every row is fused: the products of
    ``_kernels.jacobian`` summed per entry in entry order (FusedKernel.jacobian's bincount) and
    written to each entry's CSR slot (Problem._kernel_slot), as Problem.jacobian_values does."""
    e_q, e_u, e_fac, polynomial = K[10], K[11], K[12], K[14]
    v, d = _values(z, K, True)
    D = K[6].shape[0]
    Qf = products_into(K, v, np.empty(K[6].shape), np.empty(D), np.empty(D))
    out = np.zeros(nnz)
    for e in range(e_q.size):
        val = Qf[e_q[e]] * e_u[e]
        if not polynomial:
            val *= d[e_fac[e]]
        out[slot[e]] += val
    return out


@njit(cache=True)
def predicted(vals, g, dx, N, nb, mb, ptr, ecol):
    """−(2 gᵀΔx + ‖JΔx‖²) from J's values in block order (rows as in :func:`step_ordered`)."""
    n_q = N * nb
    s = 0.0
    for R in range(ptr.size - 1):
        base = (R // mb) * nb if R < N * mb else 0
        u = 0.0
        for e in range(ptr[R], ptr[R + 1]):
            c = ecol[e]
            u += vals[e] * (dx[base + c] if c < nb else dx[n_q + c - nb])
        s += u * u
    gd = 0.0
    for i in range(g.size):
        gd += g[i] * dx[i]
    return -(2.0 * gd + s)


@njit(cache=True)
def along(z, dx, K, ts):
    """``_kernels.along`` (Φ(x + t·Δx) at every t of ``ts``: (T, m)) with the same sums in the
    same order, written out for a kernel of terms of at most two factors (the five-link's: one
    pass over the terms, three coefficient rows, no work arrays); others go to ``_kernels.along``."""
    F, coef, trow, nrows = K[6], K[7], K[8], K[9]
    if F.shape[0] != 2:
        return _along(z, dx, K, ts)
    mfid, mcols, mvals = K[15:18]
    y = forms(z, K[0], K[1], K[2], K[3])
    dy = np.zeros(y.size)
    for i in range(mfid.size):
        dy[mfid[i]] += dx[mcols[i]] * mvals[i]
    c0, c1, c2 = np.zeros(nrows), np.zeros(nrows), np.zeros(nrows)
    for i in range(coef.size):
        a, b = F[0, i], F[1, i]
        pa, qa = coef[i] * y[a], coef[i] * dy[a]  # the product after the first factor
        r = trow[i]
        c0[r] += pa * y[b]
        c1[r] += pa * dy[b] + qa * y[b]
        c2[r] += qa * dy[b]
    out = np.empty((ts.size, nrows))
    for t in range(ts.size):
        w1, w2 = ts[t] ** 1, ts[t] ** 2
        for r in range(nrows):
            out[t, r] = 0.0 + c0[r] + w1 * c1[r] + w2 * c2[r]
    return out
