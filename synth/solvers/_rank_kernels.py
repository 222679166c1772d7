"""The numba-compiled rank report of a block-arrow Jacobian (issue 28, item 2; imported only
when numba is): :meth:`synth.core.blockarrow.BlockArrow.rank`'s numbers — rank Qᵢ per precision
point plus the rank of the design columns projected off the Qᵢ's ranges, singular values below
``tol`` = 1e-9 × σ_max counting as zero — and σ_max itself, linear in the number of precision
points and without numpy's per-block SVD of every block (:func:`rank_parts`), nor ARPACK
(:func:`largest_singular`). J's values come in the block order of
:meth:`~synth.core.blockarrow.BlockArrow.row_entries` (``ptr``, ``ecol``: as in
:mod:`synth.solvers._block_kernels`). Before either, :func:`certify` tries the cheap answer: full
column rank certified from one unregularised block Cholesky elimination (the loop's own
``eliminate``) with rounding-aware lower bounds of the blocks' and the Schur complement's
smallest eigenvalues against the threshold taken at ‖J‖_F ≥ σ_max (stricter); when it cannot
certify, the QR/SVD above decide. ``cache=True``: compiled once per machine.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._block_kernels import _cholesky, eliminate
from ._block_loop import jacobian_into
from ._kernels import _factors_into


@njit(cache=True)
def _householder(A, rows, ncols, npiv):
    """In place: A[:rows, :ncols] ← H A with H the Householder reflections that zero the first
    ``npiv`` columns below their diagonal (R on top; the other columns transformed alike)."""
    for k in range(min(npiv, rows)):
        s = 0.0
        for i in range(k, rows):
            s += A[i, k] * A[i, k]
        if s == 0.0:
            continue
        nrm = np.sqrt(s)
        akk = A[k, k]
        alpha = -nrm if akk >= 0.0 else nrm
        v0 = akk - alpha
        vv = v0 * v0 + s - akk * akk
        A[k, k] = alpha
        if vv > 0.0:
            for j in range(k + 1, ncols):
                d = v0 * A[k, j]
                for i in range(k + 1, rows):
                    d += A[i, k] * A[i, j]
                f = 2.0 * d / vv
                A[k, j] -= f * v0
                for i in range(k + 1, rows):
                    A[i, j] -= f * A[i, k]
        for i in range(k + 1, rows):
            A[i, k] = 0.0


@njit(cache=True)
def _certified(A, nb, tol):
    """Whether every singular value of the upper triangle R = A[:nb, :nb] exceeds ``tol``:
    σ_min(R) ≥ 1/‖R⁻¹‖_F (R⁻¹ by back substitution, column by column)."""
    x = np.empty(nb)
    fro = 0.0
    for j in range(nb):
        for i in range(nb - 1, -1, -1):
            s = 1.0 if i == j else 0.0
            for k in range(i + 1, nb):
                s -= A[i, k] * x[k]
            if A[i, i] == 0.0:
                return False
            x[i] = s / A[i, i]
            fro += x[i] * x[i]
    return fro * tol * tol < 1.0


@njit(cache=True)
def _fold(T, fill, nd):
    """The R factor of the stacked rows T[:fill] into T[:nd] (the rest zeroed): one TSQR step."""
    _householder(T, fill, nd, nd)
    T[nd:fill] = 0.0
    return min(fill, nd)


@njit(cache=True)
def _block_values(A, vals, R0, R1, ptr, ecol):
    """A ← the dense rows R0..R1 of [Qᵢ | Bᵢ] (columns as ``ecol``)."""
    A[:, :] = 0.0
    for R in range(R0, R1):
        for e in range(ptr[R], ptr[R + 1]):
            A[R - R0, ecol[e]] += vals[e]


@njit(cache=True)
def _off_range(A, nb, tol):
    """The SVD of Qᵢ = A[:, :nb] (LAPACK): its rank, and Bᵢ = A[:, nb:] projected off the range
    of the singular vectors kept (as numpy's B − UₖUₖᵀB)."""
    U, s, _ = np.linalg.svd(np.ascontiguousarray(A[:, :nb]), full_matrices=False)
    B = np.ascontiguousarray(A[:, nb:])
    U_k = np.ascontiguousarray(U[:, :int((s > tol).sum())])
    B -= U_k @ (U_k.T @ B)
    return U_k.shape[1], B


@njit(cache=True)
def rank_parts(vals, N, nb, nd, mb, ptr, ecol, tol):
    """(rank of the Qᵢ summed, the singular values of the design part, its right singular
    vectors) of :meth:`synth.core.blockarrow.BlockArrow.rank`, from J's values in block order.

    Per block: Householder QR of [Qᵢ | Bᵢ]; when σ_min(Rᵢ) > ``tol`` is certified
    (:func:`_certified`) rank Qᵢ = nb and the last mb − nb rows of the transformed Bᵢ span what
    (I − Pᵢ)Bᵢ spans (the same Gram matrix); otherwise the SVD of Qᵢ (:func:`_off_range`). Those
    rows and the design-only rows B₀ are folded into one R (TSQR), whose SVD gives the design
    part's singular values."""
    A = np.zeros((mb, nb + nd))
    T = np.zeros((nd + 64 * mb, nd))  # rows at and after ``fill`` are zero
    fill = 0
    rank_q = 0
    for i in range(N):
        _block_values(A, vals, i * mb, (i + 1) * mb, ptr, ecol)
        _householder(A, mb, nb + nd, nb)
        if mb >= nb and _certified(A, nb, tol):
            rank_q += nb
            src = A[nb:, nb:]
        else:
            _block_values(A, vals, i * mb, (i + 1) * mb, ptr, ecol)
            k, src = _off_range(A, nb, tol)
            rank_q += k
        if fill + src.shape[0] > T.shape[0]:
            fill = _fold(T, fill, nd)
        T[fill:fill + src.shape[0]] = src
        fill += src.shape[0]
    for R in range(N * mb, ptr.size - 1):
        if fill == T.shape[0]:
            fill = _fold(T, fill, nd)
        for e in range(ptr[R], ptr[R + 1]):
            T[fill, ecol[e] - nb] += vals[e]
        fill += 1
    fill = _fold(T, fill, nd)
    _, sb, vt = np.linalg.svd(np.ascontiguousarray(T[:nd]))
    return rank_q, sb, vt


@njit(cache=True)
def _vdot(a, b):
    """aᵀb summed in order: numba's ``a @ b`` calls BLAS ddot, which OpenBLAS splits across threads
    at this length (N·nb + nd ≈ 150k); on two shared cores its threads cost 5× the sum."""
    s = 0.0
    for i in range(a.size):
        s += a[i] * b[i]
    return s


@njit(cache=True)
def largest_singular(vals, N, nb, mb, ptr, ecol, nx, steps):
    """The largest singular value of J (values in block order) by Lanczos on JᵀJ from a fixed
    start, up to ``steps`` steps, stopped when the top Ritz pair's residual β·|yⱼ| is below 1e-6
    of its value (ARPACK's test at the tolerance ``svds(J, k=1, tol=1e-6)`` is given): what svds
    gives, without ARPACK's reorthogonalised basis of 20 vectors (three vectors here)."""
    n_q = N * nb
    v = np.empty(nx)
    for i in range(nx):
        v[i] = 1.0 + 0.5 * np.sin(i)
    v /= np.sqrt(_vdot(v, v))
    prev = np.zeros(nx)
    al, be = np.zeros(steps), np.zeros(steps)
    beta, lam = 0.0, 0.0
    for j in range(steps):
        w = np.zeros(nx)
        for R in range(ptr.size - 1):  # w = Jᵀ(J v)
            base = (R // mb) * nb if R < N * mb else 0
            t = 0.0
            for e in range(ptr[R], ptr[R + 1]):
                c = ecol[e]
                t += vals[e] * v[base + c if c < nb else n_q + c - nb]
            for e in range(ptr[R], ptr[R + 1]):
                c = ecol[e]
                w[base + c if c < nb else n_q + c - nb] += vals[e] * t
        w -= beta * prev
        al[j] = _vdot(w, v)
        w -= al[j] * v
        beta = np.sqrt(_vdot(w, w))
        Tm = np.diag(al[:j + 1])
        for k in range(j):
            Tm[k, k + 1] = Tm[k + 1, k] = be[k]
        ev, Y = np.linalg.eigh(Tm)
        lam = ev[-1]
        if beta * abs(Y[j, -1]) <= 1e-6 * lam or beta <= 1e-14 * lam:
            break  # the Ritz residual bound (ARPACK's test, its tol as svds is called)
        be[j] = beta
        prev = v
        v = w / beta
    return np.sqrt(max(lam, 0.0))


#: the unit roundoff of float64, and γₙ = n·u/(1 − n·u) (Higham's bound of a sum of n products)
U = 2.0 ** -53


@njit(cache=True)
def _gamma(n):
    return n * U / (1.0 - n * U)


@njit(cache=True)
def _inv_fro2(L, n):
    """‖L⁻¹‖_F² of the lower triangle L[:n, :n] (L⁻¹'s columns by forward substitution); inf
    for a zero pivot."""
    x = np.empty(n)
    s = 0.0
    for j in range(n):
        for i in range(j, n):
            t = 1.0 if i == j else 0.0
            for k in range(j, i):
                t -= L[i, k] * x[k]
            if L[i, i] == 0.0:
                return np.inf
            x[i] = t / L[i, i]
            s += x[i] * x[i]
    return s


@njit(cache=True)
def _lambda_lower(L, n, formed):
    """A lower bound of λ_min(A) from the computed Cholesky factor L of the computed A: λ_min(LLᵀ)
    ≥ 1/‖L⁻¹‖_F², less the factorisation's backward error γ_{n+1}·tr(LLᵀ) and ``formed`` (the
    error in forming A); the inverse's own rounding (relative ≤ n·u·κ_F(L)) by a factor 1 + 1e-6,
    refused (−inf) when that bound exceeds 1e-7. Returns (the bound, ‖L⁻¹‖_F²)."""
    x2 = _inv_fro2(L, n)
    l2 = 0.0
    for i in range(n):
        for k in range(i + 1):
            l2 += L[i, k] * L[i, k]
    kappa2 = x2 * l2
    if not np.isfinite(kappa2) or n * U * np.sqrt(kappa2) > 1e-7:
        return -np.inf, np.inf
    return 1.0 / (x2 * (1.0 + 1e-6)) - _gamma(n + 1) * l2 - formed, x2


@njit(cache=True)
def _lambda_small(L, n):
    """A lower bound of λ_min(LLᵀ) for the lower triangle L[:n, :n] of a small factor (the design
    part's): LAPACK's eigenvalues of M = LLᵀ as computed, less M's rounding (γₙ·tr M) and the
    eigensolver's backward error (taken as 4n·u·tr M ≥ its p(n)·u·‖M‖₂)."""
    M = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            t = 0.0
            for k in range(j + 1):
                t += L[i, k] * L[j, k]
            M[i, j] = M[j, i] = t
    tr = 0.0
    for i in range(n):
        tr += M[i, i]
    if not np.isfinite(tr):
        return -np.inf
    return np.linalg.eigvalsh(M)[0] - (_gamma(n) + 4.0 * n * U) * tr


@njit(cache=True)
def certify(vals, dcol, rv, N, nb, nd, mb, ptr, qend, ecol, B, rtol):
    """Whether every singular value of J (values in block order, ``dcol`` diag(JᵀJ)) is certified
    above ``2·rtol·‖J‖_F`` — an upper bound of ``rtol`` × σ_max — from one unregularised block
    elimination (``_block_kernels.eliminate`` into B's arrays, as the loop's step): then
    :meth:`synth.core.blockarrow.BlockArrow.rank` counts full rank, since rank J = Σ rank Qᵢ +
    rank (I − Pᵢ)Bᵢ and σ_min((I − Pᵢ)B)² = λ_min(S) with S = C − Σ GᵢᵀHᵢ⁻¹Gᵢ the Schur
    complement. The bounds are first-order rounding analyses (Higham):

    * per block: λ_min(Hᵢ) ≥ :func:`_lambda_lower` of its Cholesky factor, forming Hᵢ = QᵢᵀQᵢ
      off by γ_mb·tr Hᵢ;
    * the design part: λ_min(S) ≥ the eigenvalues of its factor's LLᵀ (:func:`_lambda_small`), less
      its Cholesky backward error γ_{nd+1}·tr S and forming S off by
      8·γ_{mb+nb+2}·max κ(Hᵢ)·tr C (Hᵢ's, Gᵢ's and the forward substitution's errors through
      GᵀH⁻¹G ≤ C), γ_{N·mb}·tr C (C's sum) and γ_{N·nb}·tr ΣWᵢᵀWᵢ (the Schur sum).

    Returns (certified, the blocks' bound, the design part's bound, the threshold²); a False
    means nothing (the caller computes the rank by SVD)."""
    S, g, Ls, H, Wc, P, t = B[0], B[1], B[2], B[3], B[4], B[5], B[6]
    reg = np.zeros(N * nb + nd)
    if not eliminate(vals, rv, reg, N, nb, nd, mb, ptr, qend, ecol, S, g, Ls, H, Wc, P, t):
        return False, -np.inf, -np.inf, 0.0
    trS = 0.0
    for a in range(nd):
        trS += S[a, a]
    if nd and not _cholesky(S, nd):  # the blocks' bound still (0 design columns), none for S
        _, lam_q, _, tol2 = _bounds(Ls, S, P, dcol, trS, N, nb, 0, mb, ptr.size, rtol)
        return False, lam_q, -np.inf, tol2
    return _bounds(Ls, S, P, dcol, trS, N, nb, nd, mb, ptr.size, rtol)


@njit(cache=True)
def _bounds(Ls, LS, P, dcol, trS, N, nb, nd, mb, nrow, rtol):
    """:func:`certify`'s test from the factors of its elimination: ``Ls`` the blocks' Cholesky
    factors, ``LS`` the Schur complement's (of trace ``trS``), ``P`` ΣWᵢᵀWᵢ."""
    n_q = N * nb
    fro2 = 0.0
    for i in range(dcol.size):
        fro2 += dcol[i]
    tol2 = 4.0 * rtol * rtol * fro2
    lam_q, kmax = np.inf, 0.0
    for i in range(N):
        tr = 0.0
        for k in range(i * nb, (i + 1) * nb):
            tr += dcol[k]
        lam, x2 = _lambda_lower(Ls[i], nb, _gamma(mb) * tr)
        lam_q = min(lam_q, lam)
        kmax = max(kmax, tr * x2)  # ≥ κ(Hᵢ) = λ_max/λ_min
        if not lam_q > tol2:
            return False, lam_q, -np.inf, tol2
    if nd == 0:
        return True, lam_q, np.inf, tol2
    trC, trP = 0.0, 0.0
    for a in range(nd):
        trC += dcol[n_q + a]
        trP += P[a, a]
    formed = (8.0 * _gamma(mb + nb + 2) * kmax + _gamma(N * mb + nrow)) * trC + _gamma(n_q) * trP
    lam_b = _lambda_small(LS, nd) - formed - _gamma(nd + 1) * trS
    return lam_b > tol2, lam_q, lam_b, tol2


@njit(cache=True)
def certify_at(x, K, W, Z, B, rtol, N, nb, nd, mb):
    """:func:`certify` at ``x``: J's values from the factor values at x (``_block_loop``'s
    :func:`~synth.solvers._block_loop.jacobian_into`, the loop's work arrays W, B and structure Z:
    one iteration's elimination, no residual)."""
    ptr, qend, ecol, rsrc, sptr, pj, fj, tab = Z
    vals, dcol = B[10], B[11]
    z, y, v, d = W[0], W[1], W[2], W[3]
    z[:x.size] = x
    _factors_into(z, K, y, v, d, False)
    jacobian_into(v, tab, pj, fj, sptr, vals, dcol, N, nb, mb, ptr, ecol)
    rv = B[7]
    rv[:] = 0.0
    return certify(vals, dcol, rv, N, nb, nd, mb, ptr, qend, ecol, B, rtol)
