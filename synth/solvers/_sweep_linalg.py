"""The allocation-free pieces of the compiled sweep (:mod:`synth.solvers._sweep_kernels`, issue
28): its small dense linear algebra (partial-pivoting LU, the anchors' inverses, the trusted
Newton step) and Φ evaluated row by row (:func:`residual_rows`), the chord's one evaluation per
step. Imported only when numba is.

:func:`residual_rows` is :func:`synth.solvers._kernels.residual` to the bit: the same products
summed in the same order, only regrouped so that each form and each row is summed in a register
(a stable counting sort of the form entries by form and of the terms by row, :func:`rows_layout`,
once per correction) instead of scattered into memory entry by entry; measured on the five-link
(21 rows, 81 terms, 100 forms) about twice as fast. :func:`lu_inverse_into` solves
for every column of the identity at once (row operations, vectorised), into a given buffer.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def maxabs(r):
    """max |rᵢ| (0 for no rows), NaN when any is (as numpy's max)."""
    m = 0.0
    for i in range(r.size):
        a = abs(r[i])
        if np.isnan(a):
            return np.nan
        if a > m:
            m = a
    return m


@njit(cache=True)
def lu_factor(A):
    """LU with partial pivoting (rows swapped whole, multipliers kept below the diagonal): (LU,
    row permutation, regular); not regular when a pivot is exactly zero."""
    n = A.shape[0]
    L = A.copy()
    perm = np.arange(n)
    for k in range(n):
        p = k
        big = abs(L[k, k])
        for i in range(k + 1, n):
            if abs(L[i, k]) > big:
                big = abs(L[i, k])
                p = i
        if big == 0.0 or np.isnan(big):
            return L, perm, False
        if p != k:
            for j in range(n):
                L[k, j], L[p, j] = L[p, j], L[k, j]
            perm[k], perm[p] = perm[p], perm[k]
        piv = L[k, k]
        for i in range(k + 1, n):
            f = L[i, k] / piv
            L[i, k] = f
            if f != 0.0:
                for j in range(k + 1, n):
                    L[i, j] -= f * L[k, j]
    return L, perm, True


@njit(cache=True)
def lu_apply(L, perm, b):
    """A⁻¹b from :func:`lu_factor`'s factors."""
    n = b.size
    x = np.empty(n)
    for i in range(n):
        x[i] = b[perm[i]]
    for k in range(n):
        for i in range(k + 1, n):
            if L[i, k] != 0.0:
                x[i] -= L[i, k] * x[k]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, n):
            s -= L[i, j] * x[j]
        x[i] = s / L[i, i]
    return x


@njit(cache=True)
def lu_solve(A, b):
    """A⁻¹b by LU with partial pivoting; NaN everywhere when a pivot is exactly zero (as
    common.lu_solve's singular rows)."""
    L, perm, regular = lu_factor(A)
    if not regular:
        return np.full(b.size, np.nan)
    return lu_apply(L, perm, b)


@njit(cache=True)
def norm1(J):
    """‖J‖₁: the largest column sum of |J|."""
    top = 0.0
    for j in range(J.shape[1]):
        s = 0.0
        for i in range(J.shape[0]):
            s += abs(J[i, j])
        if s > top or np.isnan(s):
            top = s
    return top


@njit(cache=True)
def newton_step(J, r, rcond):
    """−J⁺r as kinematics._newton_step: LU when J is square and LU is trusted (‖J‖₁ ‖J⁻¹r‖∞ ≤
    10⁻³/rcond ‖r‖∞), else the rank-revealing least squares."""
    m, n = J.shape
    if m == n and n > 0:
        dq = lu_solve(J, -r)
        if np.all(np.isfinite(dq)):
            rn = maxabs(r)
            if rn == 0.0 or norm1(J) * maxabs(dq) <= 1e-3 / rcond * rn:
                return dq
    return np.linalg.lstsq(J, -r, rcond)[0]


@njit(cache=True)
def lu_inverse_into(A, out):
    """A⁻¹ into ``out`` from one :func:`lu_factor`: X = P, then L's forward and U's backward
    substitution on every column at once (row operations; for each column the operations and
    order of :func:`lu_apply`); NaN when A is singular."""
    n = A.shape[0]
    L, perm, regular = lu_factor(A)
    if not regular:
        out[:] = np.nan
        return
    X = out
    X[:] = 0.0
    for i in range(n):
        X[i, perm[i]] = 1.0
    for k in range(n):
        for i in range(k + 1, n):
            f = L[i, k]
            if f != 0.0:
                for j in range(n):
                    X[i, j] -= f * X[k, j]
    for i in range(n - 1, -1, -1):
        for c in range(i + 1, n):
            f = L[i, c]
            for j in range(n):
                X[i, j] -= f * X[c, j]
        d = L[i, i]
        for j in range(n):
            X[i, j] = X[i, j] / d


@njit(cache=True)
def _by_key(key, nkeys):
    """A stable counting sort of ``key``'s indices: (start of each key's run (nkeys + 1), the
    indices in key order, equal keys in index order)."""
    ptr = np.zeros(nkeys + 1, np.int64)
    for i in range(key.size):
        ptr[key[i] + 1] += 1
    for k in range(nkeys):
        ptr[k + 1] += ptr[k]
    fill = ptr[:nkeys].copy()
    order = np.empty(key.size, np.int64)
    for i in range(key.size):
        order[fill[key[i]]] = i
        fill[key[i]] += 1
    return ptr, order


@njit(cache=True)
def rows_layout(K):
    """The FusedKernel arrays ``K`` (compiled.arrays) grouped for :func:`residual_rows`: form
    entries by form, terms by row (each in its original order) and the terms' factor indices one
    term per row of a (terms, degree) array."""
    fcols, fvals, fid, fconst, sp_func, sp_src, F, coef, trow, m = K[:10]
    fptr, fo = _by_key(fid, fconst.size)
    tptr, to = _by_key(trow, m)
    FT = np.empty((to.size, F.shape[0]), np.int64)
    for t in range(to.size):
        for k in range(F.shape[0]):
            FT[t, k] = F[k, to[t]]
    return fptr, fcols[fo], fvals[fo], fconst, sp_func, sp_src, FT, coef[to], tptr


@njit(cache=True)
def residual_rows(z, L, v, out):
    """Φ(z) into ``out`` by the layout ``L`` (:func:`rows_layout`), ``v``: the factor values'
    buffer (forms, then the special factors). Each form is its entries summed from 0 in entry
    order plus its constant, each row its terms summed from 0 in term order: the sums, and so
    the bits, of _kernels._factors_into and _terms_into."""
    fptr, fc, fv, fconst, sp_func, sp_src, FT, coef, tptr = L
    n = fconst.size
    for f in range(n):
        s = 0.0
        for e in range(fptr[f], fptr[f + 1]):
            s += z[fc[e]] * fv[e]
        v[f] = s + fconst[f]
    for j in range(sp_src.size):
        s = v[sp_src[j]]
        c = sp_func[j]
        if c == 1:
            v[n + j] = 1.0 / s
        elif c == 2:
            v[n + j] = np.cos(s)
        else:
            v[n + j] = np.sin(s)
    D = FT.shape[1]
    for r in range(out.size):
        s = 0.0
        for t in range(tptr[r], tptr[r + 1]):
            p = coef[t] * v[FT[t, 0]]
            for k in range(1, D):
                p *= v[FT[t, k]]
            s += p
        out[r] = s
