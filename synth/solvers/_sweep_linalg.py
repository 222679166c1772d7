"""The allocation-free pieces of the compiled sweep (:mod:`synth.solvers._sweep_kernels`, issue
28): its small dense linear algebra (partial-pivoting LU, the anchors' inverses, the trusted
Newton step). Imported only when numba is. :func:`lu_inverse_into` solves for every column of the
identity at once (row operations, vectorised) into a given buffer: 4 us instead of 17 for the
five-link's 21 × 21 anchors, column by column with a vector allocated for each.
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
