"""The numba-compiled kernels of :mod:`synth.solvers.compiled` (imported only when numba is).

Every function reads the flat arrays of a :class:`synth.core.fused.FusedKernel` (see
:func:`synth.solvers.compiled.arrays`) and does, element by element, the additions and products
the kernel's numpy code does with bincount and gathers, in the same order: the fused Φ and dense J
(:func:`residual`, :func:`jacobian`), and the paper's Gauss-Newton iteration with the rules of
:func:`synth.solvers.newton.newton` and :mod:`synth.solvers.gauss_newton` (:func:`gn_loop`).
The loop allocates its arrays once per solve (:func:`_work`: z = [x, consts], the factor values,
J, JᵀJ, the trial points and residuals; the constant special factors once) and calls the
BLAS/LAPACK routines numpy's code calls — dsyrk for JᵀJ (numpy's ``J.T @ J``; its mirror is
exactly symmetric as numpy's), dgemv, ddot, dgesv for the LU solve — in numpy's own OpenBLAS where
numpy has one (:func:`_blas`), without numpy's, np.linalg's or numba's wrappers. Rounding may
differ from numpy only where a library does (another BLAS build, libm's cos / sin, pow):
tests/test_kernel.py holds the two paths to the same iterates (measured bit-equal on the headline
examples here). Inner functions are inlined: a call copies the work and kernel tuples (~0.3 µs).
``cache=True``: compiled once per machine (numba's cache, beside this file or in the user's cache
directory when that is not writable).
"""

from __future__ import annotations

import glob
import os
import sys

import llvmlite.binding as _ll  # numba's own dependency, declared in the extra too
import numpy as np
from numba import njit, types

U = np.uint64  # indices into the structure arrays: numba tests each signed one for wrap-around; never negative


def _blas() -> dict[str, int]:
    """The addresses of BLAS dsyrk, dgemv, ddot and LAPACK dgesv (Fortran interface: every argument
    a pointer): numpy's own OpenBLAS (the wheel's scipy-openblas64, ILP64) — the very routines
    numpy's ``J.T @ J``, ``J @ x`` and solve call, and no scipy.linalg import — else scipy's
    cython_blas / cython_lapack, LP64, whose integers the int64 work array gives on a little-endian
    machine (a small value's low half comes first; the outputs are zeroed before)."""
    import ctypes

    names = ("dsyrk", "dgesv", "dgemv", "ddot")
    here = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "libscipy_openblas64_*.so*")
    for path in sorted(glob.glob(here)):
        try:
            lib = ctypes.CDLL(path)
            return {n: ctypes.cast(getattr(lib, f"scipy_{n}_64_"), ctypes.c_void_p).value for n in names}
        except (OSError, AttributeError):
            continue
    if sys.byteorder != "little":
        raise ImportError("the compiled kernel needs numpy's scipy-openblas64 on a big-endian machine")
    from numba.extending import get_cython_function_address as address

    return {n: address("scipy.linalg.cython_lapack" if n == "dgesv" else "scipy.linalg.cython_blas", n)
            for n in names}


# bound by name (not as ctypes pointers) so that numba's cache can keep the calls: JᵀJ without
# gemm's transposed copy and result array, the solve without np.linalg.solve's checks, copies
# and exception (a singular system is LAPACK's info > 0, as numpy's NaN), no BLAS through numba's
# helpers (which import scipy.linalg on their first call)
for _name, _addr in _blas().items():
    _ll.add_symbol(f"natsynth_{_name}", _addr)
_vp = types.voidptr
_dsyrk = types.ExternalFunction("natsynth_dsyrk", types.void(*[_vp] * 10))
_dgesv = types.ExternalFunction("natsynth_dgesv", types.void(*[_vp] * 8))
_dgemv = types.ExternalFunction("natsynth_dgemv", types.void(*[_vp] * 11))
_ddot = types.ExternalFunction("natsynth_ddot", types.float64(*[_vp] * 5))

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
def _values(z, K, with_d):
    """The factor values v (forms, then 1/y, cos y, sin y of the forms that need them) and f′."""
    nv = K[3].size + K[5].size
    y, v, d = np.empty(K[3].size), np.empty(nv), np.ones(nv)
    _factors_into(z, K, y, v, d, with_d)
    return v, d


@njit(cache=True)
def residual(z, K):
    out = np.empty(K[9])
    _terms_into(K, _values(z, K, False)[0], out)
    return out


@njit(cache=True)
def jacobian(z, K, nx):
    """The dense J (m, nx): q_k = c·Π_{l≠k} v_l by the prefix and suffix products of
    FusedKernel._values, times the form entry (and f′), summed into place in entry order."""
    v, d = _values(z, K, True)
    D, T = K[6].shape
    J = np.empty(K[9] * nx)
    _jacobian_into(K, v, d, np.empty((D, T)), np.empty(D), np.empty(D), J)
    return J.reshape(K[9], nx)


@njit(cache=True)
def along(z, dx, K, ts):
    """Φ(x + t·Δx) of a polynomial kernel at every t of ``ts``, from its expansion in t (as
    FusedKernel.along and BatchEvaluation.residuals_along): (T, m)."""
    D, nrows = K[6].shape[0], K[9]
    C = np.empty((D + 1, nrows))
    _coefficients(z, dx, K, C, np.empty(K[3].size), np.empty(K[3].size), np.empty(D + 1))
    out = np.zeros((ts.size, nrows))
    for t in range(ts.size):
        for j in range(D + 1):
            w = ts[t] ** j
            for r in range(nrows):
                out[t, r] += w * C[j, r]
    return out


@njit(cache=True)
def _factors_into(z, K, y, v, d, with_d):
    """:func:`factors` of :func:`forms` into the work arrays ``y`` (forms), ``v`` (factor values)
    and, ``with_d``, ``d`` (f′): the same sums, no array allocated."""
    _forms_into(z, K, y, v)
    for j in range(K[5].size):
        _special_into(j, K, y, v, d, with_d)


@njit(cache=True, inline="always")
def _forms_into(z, K, y, v):
    fcols, fvals, fid, fconst = K[:4]
    y[:] = 0.0
    for i in range(fcols.size):  # (unsigned: see U)
        y[U(fid[i])] += z[U(fcols[i])] * fvals[i]
    for i in range(fconst.size):
        y[i] += fconst[i]
        v[i] = y[i]


@njit(cache=True, inline="always")
def _special_into(j, K, y, v, d, with_d):
    """Special factor j (1/y, cos y or sin y of its form) into ``v`` and, ``with_d``, f′ into ``d``."""
    n, s, c = K[3].size, y[K[5][j]], K[4][j]
    if c == 1:
        v[n + j] = 1.0 / s
        if with_d:
            d[n + j] = -v[n + j] * v[n + j]
    elif c == 2:
        v[n + j] = np.cos(s)
        if with_d:
            d[n + j] = -np.sin(s)
    else:
        v[n + j] = np.sin(s)
        if with_d:
            d[n + j] = np.cos(s)


@njit(cache=True, inline="always")  # inlined: a call copies W and K (tuples of arrays)
def _residual_at(x, W, K, out):
    """:func:`residual` at ``x`` into ``out`` (z = [x, consts] written into W's z)."""
    z, y, v, d = W[0], W[1], W[2], W[3]
    z[:x.size] = x
    _forms_into(z, K, y, v)
    for j in W[22]:  # the live special factors only: the constant ones keep _work's values
        _special_into(j, K, y, v, d, False)
    _terms_into(K, v, out)


@njit(cache=True)
def _terms_into(K, v, out):
    """Φ from the factor values: each term c·Πv summed into its row, in term order."""
    F, coef, trow = K[6], K[7], K[8]
    out[:] = 0.0
    for i in range(coef.size):  # (unsigned: see U)
        t = coef[i] * v[U(F[0, i])]
        for k in range(1, F.shape[0]):
            t *= v[U(F[k, i])]
        out[U(trow[i])] += t


@njit(cache=True)
def _jacobian_into(K, v, d, Q, g, pre, Jf):
    """:func:`jacobian`'s sums from the factor values ``v`` (and f′ ``d``) of :func:`_into`,
    into the flat work array ``Jf`` (m·nx, C order)."""
    e_q, e_u, e_fac, e_dense, polynomial = K[10:15]
    Qf = products_into(K, v, Q, g, pre)
    Jf[:] = 0.0
    for e in range(e_q.size):
        val = Qf[e_q[e]] * e_u[e]
        if not polynomial:
            val *= d[e_fac[e]]
        Jf[e_dense[e]] += val


@njit(cache=True)
def products_into(K, v, Q, g, pre):
    """Every term's derivative by each of its factors, q_k = c·Π_{l≠k} v_l, by prefix and suffix
    products, into ``Q`` (D, T); returns it flat (the entries' e_q index it). Shared by the dense
    J here and the CSR values of the block kernels."""
    F, coef = K[6], K[7]
    D, T = F.shape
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
    return Q.ravel()


@njit(cache=True)
def _coefficients(z, dx, K, C, y, dy, p):
    """The expansion of a polynomial kernel's Φ(x + t·Δx) in t (:func:`along`'s C) into ``C``
    (work arrays: ``y``, ``dy`` of the forms' size, ``p`` of D + 1). Each c·Π(y_k + t·dy_k) is
    multiplied out in place (no slice copied per factor: 4 of Example 1's 5 µs), same sums."""
    F, coef, trow, (mfid, mcols, mvals) = K[6], K[7], K[8], K[15:18]
    _forms_into(z, K, y, y)  # forms() into the work array (its v: y itself, the same values)
    dy[:] = 0.0
    for i in range(mfid.size):
        dy[mfid[i]] += dx[mcols[i]] * mvals[i]
    D, T = F.shape
    C[:, :] = 0.0
    for i in range(T):
        p[0] = coef[i]
        n = 1  # p holds the n coefficients of the product of the factors so far
        for k in range(D):
            gk, hk = y[F[k, i]], dy[F[k, i]]
            p[n] = p[n - 1] * hk
            for j in range(n - 1, 0, -1):  # downwards: p[j - 1] is still the old one
                p[j] = p[j] * gk + p[j - 1] * hk
            p[0] = p[0] * gk
            n += 1
        for j in range(D + 1):
            C[j, trow[i]] += p[j]


@njit(cache=True)
def _dot(a, b, ints):
    """aᵀb by BLAS ddot (what numpy's ``a @ b`` of two vectors calls); ``ints``: the int64 work
    array (ints[2] = 1, the stride; ints[4] takes the length)."""
    ints[4] = a.size
    return _ddot(ints[4:].ctypes, a.ctypes, ints[2:].ctypes, b.ctypes, ints[2:].ctypes)


@njit(cache=True)
def _work(x, K, consts, ts):
    """Every array the iteration writes, allocated once per solve."""
    nx, m, nf = x.size, K[9], K[3].size
    nv = nf + K[5].size
    D, T = K[6].shape
    n = ts.size
    chars, scal = np.empty(3, np.uint8), np.empty(2)
    chars[0], chars[1], chars[2], scal[0], scal[1] = 76, 78, 84, 1.0, 0.0  # 'L', 'N', 'T', alpha, beta
    z, y, v, d = np.concatenate((x, consts)), np.empty(nf), np.empty(nv), np.ones(nv)
    # every factor (f′ too) once: the constant ones (cos ψ, 1/L held) stay; the loop redoes `live`,
    # those of the forms with an entry on an unknown (K[15])
    _factors_into(z, K, y, v, d, True)
    moving = np.zeros(nf, np.bool_)
    moving[K[15]] = True
    return (z, y, v, d, np.empty((D, T)),
            np.empty(D), np.empty(D), np.empty(m * nx), np.empty((nx, nx)), np.empty(nx), np.empty(nx),
            np.empty(m), np.empty((n, nx)), np.empty((n, m)), np.empty(n), np.empty((D + 1, m)),
            np.empty(nf), np.empty(D + 1), np.zeros(nx, np.int64), _ints(), chars, scal,
            np.flatnonzero(moving[K[5]]))


@njit(cache=True)
def _ints():
    """The int64 work array of the BLAS/LAPACK calls: [nx, m, 1, info, a length]."""
    ints = np.zeros(8, np.int64)
    ints[2] = 1
    return ints


@njit(cache=True, inline="always")  # inlined: a call copies W and K (tuples of arrays)
def step(x, r, W, K, floor):
    """The dense Gauss-Newton step of common.normal_step into W's Δx (JᵀJ + εI, ε = floor × max
    diag; JᵀJ by BLAS dsyrk and its mirror as numpy's J.T @ J, the solve by LAPACK dgesv as
    numpy's): (0 or LAPACK's info, the linear model's predicted decrease −(2 gᵀΔx + ‖JΔx‖²))."""
    z, y, v, d, Q, gk, pre, Jf, A, g, dx, Jd = W[:12]
    ipiv, ints, chars, scal = W[18:22]
    nx = x.size
    m = r.size
    z[:nx] = x
    _forms_into(z, K, y, v)
    for j in W[22]:
        _special_into(j, K, y, v, d, not K[14])
    _jacobian_into(K, v, d, Q, gk, pre, Jf)
    ints[0] = nx
    ints[1] = m
    _dsyrk(chars[0:].ctypes, chars[1:].ctypes, ints[0:].ctypes, ints[1:].ctypes, scal[0:].ctypes,
           Jf.ctypes, ints[0:].ctypes, scal[1:].ctypes, A.ctypes, ints[0:].ctypes)
    top = A[0, 0]
    for i in range(nx):
        for k in range(i + 1, nx):
            A[k, i] = A[i, k]
        if i and (A[i, i] > top or np.isnan(A[i, i])):
            top = A[i, i]
    # g = Jᵀr and below JΔx: J (m, nx) in C order is Jᵀ in Fortran's, ld nx — numpy's gemv calls
    _dgemv(chars[1:].ctypes, ints[0:].ctypes, ints[1:].ctypes, scal[0:].ctypes, Jf.ctypes, ints[0:].ctypes,
           r.ctypes, ints[2:].ctypes, scal[1:].ctypes, g.ctypes, ints[2:].ctypes)
    scale = top if top > 0 else 1.0
    for i in range(nx):
        A[i, i] += floor * scale
        dx[i] = -g[i]
    ints[3] = 0
    _dgesv(ints[0:].ctypes, ints[2:].ctypes, A.ctypes, ints[0:].ctypes, ipiv.ctypes, dx.ctypes,
           ints[0:].ctypes, ints[3:].ctypes)
    _dgemv(chars[2:].ctypes, ints[0:].ctypes, ints[1:].ctypes, scal[0:].ctypes, Jf.ctypes, ints[0:].ctypes,
           dx.ctypes, ints[2:].ctypes, scal[1:].ctypes, Jd.ctypes, ints[2:].ctypes)
    return ints[3], -(2.0 * _dot(g, dx, ints) + _dot(Jd, Jd, ints))


@njit(cache=True, inline="always")  # inlined: a call copies W and K (tuples of arrays)
def _trials(x, dx, span, W, K, lower, upper, ts, use_along, bounded):
    """Fig. 7's n trial points at t·span into W's XT, RT, FT (along a polynomial's expansion in t
    when ``use_along``; W's C is then already set for this Δx); returns the first of the least."""
    XT, RT, FT, C = W[12], W[13], W[14], W[15]
    nx, n, m = x.size, ts.size, RT.shape[1]
    D1 = C.shape[0]
    k = -1
    for t in range(n):
        tt = ts[t] * span
        xt = XT[t]
        for i in range(nx):
            xt[i] = x[i] + tt * dx[i]
        rt = RT[t]
        if use_along:
            rt[:] = 0.0
            for j in range(D1):
                w = tt ** j
                for i in range(m):
                    rt[i] += w * C[j, i]
        else:
            if bounded:
                for i in range(nx):
                    if xt[i] < lower[i]:
                        xt[i] = lower[i]
                    if xt[i] > upper[i]:
                        xt[i] = upper[i]
            _residual_at(xt, W, K, rt)
        ft = _dot(rt, rt, W[19])
        FT[t] = ft if np.isfinite(ft) else np.inf
        if k < 0 or FT[t] < FT[k]:
            k = t
    return k


@njit(cache=True, inline="always")  # inlined: a call copies W and K (tuples of arrays)
def _search(x, f, dx, W, K, lower, upper, ts, use_along, bounded, xn, rn):
    """Fig. 7 (gauss_newton._LineSearch): the best of the n trial points, the span shrunk ÷ n up
    to four times, into ``xn``, ``rn``. Returns (found, f)."""
    if use_along:
        z = W[0]
        z[:x.size] = x
        _coefficients(z, dx, K, W[15], W[1], W[16], W[17])
    span = 1.0
    for _ in range(4):
        k = _trials(x, dx, span, W, K, lower, upper, ts, use_along, bounded)
        if W[14][k] < f:
            xn[:] = W[12][k]
            if not use_along:
                rn[:] = W[13][k]
                return True, W[14][k]
            _residual_at(xn, W, K, rn)
            return True, _dot(rn, rn, W[19])
        span /= ts.size
    return False, f


@njit(cache=True)
def gn_loop(x, K, consts, lower, upper, ts, use_along, tol, max_iter, ftol, xtol, cap, floor):
    """newton() with gn_step and _LineSearch, min_iter 0, no stall test, every array of the
    iteration allocated once (:func:`_work`); ``use_along``: the kernel is polynomial (its line
    search then expands Φ in t unless a bound is finite). Returns (x, r, f, iterations, stop code, ratio or
    step size, trace X, trace costs, trace length)."""
    nx, m = x.size, K[9]
    W = _work(x, K, consts, ts)
    bounded = False
    for i in range(nx):
        bounded = bounded or np.isfinite(lower[i]) or np.isfinite(upper[i])
    use_along = use_along and not bounded  # no projection in the expansion in t
    X = np.empty((max_iter + 1, nx))
    Fs = np.empty(max_iter + 1)
    x, xn, r, rn = x.copy(), np.empty(nx), np.empty(m), np.empty(m)
    _residual_at(x, W, K, r)
    ints = W[19]
    f = _dot(r, r, ints)
    X[0] = x
    Fs[0] = f
    nt = 1
    if not np.isfinite(f):
        return x, r, f, 0, DIVERGED_START, 0.0, X, Fs, nt
    dx = W[10]
    for it in range(1, max_iter + 2):
        if f <= tol:
            return x, r, f, it - 1, SOLVED, 0.0, X, Fs, nt
        if it > max_iter:
            break
        info, pred = step(x, r, W, K, floor)
        if info != 0 or not np.all(np.isfinite(dx)):  # dense_solve's LinAlgError
            return x, r, f, it, SINGULAR, 0.0, X, Fs, nt
        if ftol >= 0 and pred <= ftol * f:
            return x, r, f, it - 1, STATIONARY, pred / f if f else 0.0, X, Fs, nt
        if cap < np.inf:
            nrm = np.sqrt(_dot(dx, dx, ints))
            if nrm > cap:
                dx *= cap / nrm
        found, fn = _search(x, f, dx, W, K, lower, upper, ts, use_along, bounded, xn, rn)
        if not found:
            return x, r, f, it, LS_FAILED, 0.0, X, Fs, nt
        x, xn, r, rn, f = xn, x, rn, r, fn  # xn now holds the previous iterate
        X[nt] = x
        Fs[nt] = f
        nt += 1
        if not np.isfinite(f):
            return x, r, f, it, DIVERGED_R, 0.0, X, Fs, nt
        if xtol >= 0:
            s = x - xn
            size = np.sqrt(_dot(s, s, ints))
            if size <= xtol * (xtol + np.sqrt(_dot(x, x, ints))):
                return x, r, f, it, SMALL_STEP, size, X, Fs, nt
    return x, r, f, max_iter, MAX_ITER, 0.0, X, Fs, nt


@njit(cache=True)
def costs(X, K, consts):
    """ΦᵀΦ at every row of X (a method's history), each as residual() and r @ r compute it."""
    out = np.empty(X.shape[0])
    ints = _ints()
    for t in range(X.shape[0]):
        r = residual(np.concatenate((X[t], consts)), K)
        out[t] = _dot(r, r, ints)
    return out
