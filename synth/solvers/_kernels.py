"""The numba-compiled kernels of :mod:`synth.solvers.compiled` (imported only when numba is).

Every function reads the flat arrays of a :class:`synth.core.fused.FusedKernel` (see
:func:`synth.solvers.compiled.arrays`) and does, element by element, the additions and products
the kernel's numpy code does with bincount and gathers, in the same order: the fused Φ and dense J
(:func:`residual`, :func:`jacobian`), and the paper's Gauss-Newton iteration with the rules of
:func:`synth.solvers.newton.newton` and :mod:`synth.solvers.gauss_newton` (:func:`gn_loop`).
Rounding may differ from numpy only where a library call does (BLAS/LAPACK of JᵀJ and the LU
solve, libm's cos / sin, pow): tests/test_kernel.py holds the two paths to the same iterates.
``cache=True``: compiled once per machine (numba's cache, beside this file or in the user's cache
directory when that is not writable).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: stop codes of :func:`gn_loop` (mapped back to newton's stop reasons by compiled.py)
MAX_ITER, SOLVED, STATIONARY, SMALL_STEP, DIVERGED_START, SINGULAR, DIVERGED_R, LS_FAILED = range(8)


@njit(cache=True)
def forms(z, fcols, fvals, fid, fconst):
    y = np.zeros(fconst.size)
    for i in range(fcols.size):
        y[fid[i]] += z[fcols[i]] * fvals[i]
    for i in range(fconst.size):
        y[i] += fconst[i]
    return y


@njit(cache=True)
def factors(y, sp_func, sp_src):
    """The factor values v (forms, then 1/y, cos y, sin y of the forms that need them) and f′."""
    n = y.size
    v = np.empty(n + sp_src.size)
    d = np.ones(n + sp_src.size)
    v[:n] = y
    for j in range(sp_src.size):
        s = y[sp_src[j]]
        c = sp_func[j]
        if c == 1:
            v[n + j] = 1.0 / s
            d[n + j] = -v[n + j] * v[n + j]
        elif c == 2:
            v[n + j] = np.cos(s)
            d[n + j] = -np.sin(s)
        else:
            v[n + j] = np.sin(s)
            d[n + j] = np.cos(s)
    return v, d


@njit(cache=True)
def residual(z, K):
    fcols, fvals, fid, fconst, sp_func, sp_src, F, coef, trow, nrows = K[:10]
    v, _ = factors(forms(z, fcols, fvals, fid, fconst), sp_func, sp_src)
    out = np.zeros(nrows)
    D = F.shape[0]
    for i in range(coef.size):
        t = coef[i] * v[F[0, i]]
        for k in range(1, D):
            t *= v[F[k, i]]
        out[trow[i]] += t
    return out


@njit(cache=True)
def jacobian(z, K, nx):
    """The dense J (m, nx): q_k = c·Π_{l≠k} v_l by the prefix and suffix products of
    FusedKernel._values, times the form entry (and f′), summed into place in entry order."""
    fcols, fvals, fid, fconst, sp_func, sp_src, F, coef, trow, nrows = K[:10]
    e_q, e_u, e_fac, e_dense, polynomial = K[10:15]
    v, d = factors(forms(z, fcols, fvals, fid, fconst), sp_func, sp_src)
    D, T = F.shape
    Q = np.empty((D, T))
    g = np.empty(D)
    pre = np.empty(D)
    for i in range(T):
        c = coef[i]
        for k in range(D):
            g[k] = v[F[k, i]]
        if D == 1:
            Q[0, i] = c
            continue
        pre[0] = c * g[0]
        for k in range(1, D - 1):
            pre[k] = pre[k - 1] * g[k]
        Q[D - 1, i] = pre[D - 2]
        suf = g[D - 1]
        for k in range(D - 2, 0, -1):
            Q[k, i] = pre[k - 1] * suf
            suf = suf * g[k]
        Q[0, i] = c * suf
    Qf = Q.ravel()
    J = np.zeros(nrows * nx)
    for e in range(e_q.size):
        val = Qf[e_q[e]] * e_u[e]
        if not polynomial:
            val *= d[e_fac[e]]
        J[e_dense[e]] += val
    return J.reshape(nrows, nx)


@njit(cache=True)
def along(z, dx, K, ts):
    """Φ(x + t·Δx) of a polynomial kernel at every t of ``ts``, from its expansion in t (as
    FusedKernel.along and BatchEvaluation.residuals_along): (T, m)."""
    fcols, fvals, fid, fconst, _, _, F, coef, trow, nrows = K[:10]
    mfid, mcols, mvals = K[15:18]
    y = forms(z, fcols, fvals, fid, fconst)
    dy = np.zeros(fconst.size)
    for i in range(mfid.size):
        dy[mfid[i]] += dx[mcols[i]] * mvals[i]
    D, T = F.shape
    C = np.zeros((D + 1, nrows))
    p = np.empty(D + 1)
    q = np.empty(D + 1)
    for i in range(T):
        p[0] = coef[i]
        n = 1
        for k in range(D):
            gk, hk = y[F[k, i]], dy[F[k, i]]
            q[0] = p[0] * gk
            for j in range(1, n):
                q[j] = p[j] * gk + p[j - 1] * hk
            q[n] = p[n - 1] * hk
            n += 1
            p[:n] = q[:n]
        for j in range(D + 1):
            C[j, trow[i]] += p[j]
    out = np.zeros((ts.size, nrows))
    for t in range(ts.size):
        for j in range(D + 1):
            w = ts[t] ** j
            for r in range(nrows):
                out[t, r] += w * C[j, r]
    return out


@njit(cache=True)
def step(x, z, r, K, nx, floor):
    """The dense Gauss-Newton step of common.normal_step (JᵀJ + εI, ε = floor × max diag) and the
    linear model's predicted decrease −(2 gᵀΔx + ‖JΔx‖²)."""
    J = jacobian(z, K, nx)
    A = np.ascontiguousarray(J.T) @ J  # the BLAS calls numpy's J.T @ J and J.T @ r make
    g = J.T @ r  # (measured bit-equal here; the paper five-link's floored system amplifies any ulp)
    top = A[0, 0]
    for i in range(1, nx):
        if A[i, i] > top or np.isnan(A[i, i]):
            top = A[i, i]
    scale = top if top > 0 else 1.0
    for i in range(nx):
        A[i, i] += floor * scale
    dx = np.linalg.solve(A, -g)
    Jd = J @ dx
    return dx, -(2.0 * (g @ dx) + Jd @ Jd)


@njit(cache=True)
def _search(x, r, f, dx, K, consts, lower, upper, ts, use_along):
    """Fig. 7 (gauss_newton._LineSearch): the best of the n trial points, the span shrunk ÷ n up
    to four times. Returns (found, x, r, f)."""
    nx = x.size
    n = ts.size
    span = 1.0
    z = np.concatenate((x, consts))
    for _ in range(4):
        FT = np.empty(n)
        XT = np.empty((n, nx))
        RT = np.empty((n, K[9]))
        if use_along:
            RT[:, :] = along(z, dx, K, ts * span)
            for t in range(n):
                XT[t] = x + (ts[t] * span) * dx
        for t in range(n):
            if not use_along:
                XT[t] = np.minimum(np.maximum(x + (ts[t] * span) * dx, lower), upper)
                RT[t] = residual(np.concatenate((XT[t], consts)), K)
            FT[t] = RT[t] @ RT[t]
            if not np.isfinite(FT[t]):
                FT[t] = np.inf
        k = int(np.argmin(FT))
        if FT[k] < f:
            if not use_along:
                return True, XT[k].copy(), RT[k].copy(), FT[k]
            rb = residual(np.concatenate((XT[k], consts)), K)
            return True, XT[k].copy(), rb, rb @ rb
        span /= n
    return False, x, r, f


@njit(cache=True)
def gn_loop(x, K, consts, lower, upper, ts, use_along, tol, max_iter, ftol, xtol, cap, floor):
    """newton() with gn_step and _LineSearch, min_iter 0, no stall test. Returns (x, r, f,
    iterations, stop code, ratio or step size, trace X, trace costs, trace length)."""
    nx = x.size
    X = np.empty((max_iter + 1, nx))
    Fs = np.empty(max_iter + 1)
    r = residual(np.concatenate((x, consts)), K)
    f = r @ r
    X[0] = x
    Fs[0] = f
    nt = 1
    if not np.isfinite(f):
        return x, r, f, 0, DIVERGED_START, 0.0, X, Fs, nt
    for it in range(1, max_iter + 2):
        if f <= tol:
            return x, r, f, it - 1, SOLVED, 0.0, X, Fs, nt
        if it > max_iter:
            break
        dx, pred = step(x, np.concatenate((x, consts)), r, K, nx, floor)
        if not np.all(np.isfinite(dx)):  # dense_solve's LinAlgError
            return x, r, f, it, SINGULAR, 0.0, X, Fs, nt
        if ftol >= 0 and pred <= ftol * f:
            return x, r, f, it - 1, STATIONARY, pred / f if f else 0.0, X, Fs, nt
        if cap < np.inf:
            nrm = np.sqrt(dx @ dx)
            if nrm > cap:
                dx *= cap / nrm
        found, xn, rn, fn = _search(x, r, f, dx, K, consts, lower, upper, ts, use_along)
        if not found:
            return x, r, f, it, LS_FAILED, 0.0, X, Fs, nt
        x_old = x
        x, r, f = xn, rn, fn
        X[nt] = x
        Fs[nt] = f
        nt += 1
        if not np.isfinite(f):
            return x, r, f, it, DIVERGED_R, 0.0, X, Fs, nt
        if xtol >= 0:
            s = x - x_old
            size = np.sqrt(s @ s)
            if size <= xtol * (xtol + np.sqrt(x @ x)):
                return x, r, f, it, SMALL_STEP, size, X, Fs, nt
    return x, r, f, max_iter, MAX_ITER, 0.0, X, Fs, nt


@njit(cache=True)
def costs(X, K, consts):
    """ΦᵀΦ at every row of X (a method's history), each as residual() and r @ r compute it."""
    out = np.empty(X.shape[0])
    for t in range(X.shape[0]):
        r = residual(np.concatenate((X[t], consts)), K)
        out[t] = r @ r
    return out
