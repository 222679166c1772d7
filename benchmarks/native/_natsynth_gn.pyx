# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False
"""The C Gauss-Newton loop (gn.c) behind the numba ``gn_loop``'s call signature (benchmark only).

``gn_loop(x, K, consts, lower, upper, ts, use_along, tol, max_iter, ftol, xtol, cap, floor)`` takes
the arguments synth.solvers.compiled.run_gn gives the numba kernel (K: compiled.arrays(fk)) and
returns the same tuple (x, r, f, iterations, stop code, ratio or step, X, Fs, nt). BLAS/LAPACK:
numpy's own scipy-openblas64 (the addresses _kernels._blas takes), looked up once at import."""

import ctypes
import glob
import os

import numpy as np

from libc.stdint cimport int64_t, uintptr_t


cdef extern from "gn.h":
    ctypedef void (*nk_dsyrk_t)(const char *, const char *, const int64_t *, const int64_t *, const double *,
                               const double *, const int64_t *, const double *, double *, const int64_t *)
    ctypedef void (*nk_dgesv_t)(const int64_t *, const int64_t *, double *, const int64_t *, int64_t *, double *,
                               const int64_t *, int64_t *)
    ctypedef void (*nk_dgemv_t)(const char *, const int64_t *, const int64_t *, const double *, const double *,
                               const int64_t *, const double *, const int64_t *, const double *, double *,
                               const int64_t *)
    ctypedef double (*nk_ddot_t)(const int64_t *, const double *, const int64_t *, const double *, const int64_t *)
    ctypedef struct nk_blas:
        nk_dsyrk_t dsyrk
        nk_dgesv_t dgesv
        nk_dgemv_t dgemv
        nk_ddot_t ddot
    ctypedef struct nk_kernel:
        const int64_t *fcols
        const double *fvals
        const int64_t *fid
        int64_t nnz
        const double *fconst
        int64_t nf
        const int64_t *sp_func
        const int64_t *sp_src
        int64_t nsp
        const int64_t *F
        int64_t D, T
        const double *coef
        const int64_t *trow
        int64_t m
        const int64_t *e_q
        const double *e_u
        const int64_t *e_fac
        const int64_t *e_dense
        int64_t ne
        int polynomial
        const int64_t *mfid
        const int64_t *mcols
        const double *mvals
        int64_t nm
    ctypedef struct nk_result:
        double f, val
        int64_t iterations, code, nt
    int nk_gn_loop(const nk_blas *B, const nk_kernel *K, const double *x0, int64_t nx, const double *consts,
                   int64_t nc, const double *lower, const double *upper, const double *ts, int64_t n, int use_along,
                   double tol, int64_t max_iter, double ftol, double xtol, double cap, double floor_,
                   double *x_out, double *r_out, double *X, double *Fs, nk_result *res)


cdef nk_blas _B


def _bind():
    """numpy's scipy-openblas64 (ILP64): the library numpy already loaded, as _kernels._blas finds it."""
    here = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "libscipy_openblas64_*.so*")
    for path in sorted(glob.glob(here)):
        try:
            lib = ctypes.CDLL(path)
            return [ctypes.cast(getattr(lib, f"scipy_{n}_64_"), ctypes.c_void_p).value
                    for n in ("dsyrk", "dgesv", "dgemv", "ddot")]
        except (OSError, AttributeError):
            continue
    raise ImportError("the C kernel (benchmark) needs numpy's scipy-openblas64")


_addr = _bind()
_B.dsyrk = <nk_dsyrk_t><uintptr_t>_addr[0]
_B.dgesv = <nk_dgesv_t><uintptr_t>_addr[1]
_B.dgemv = <nk_dgemv_t><uintptr_t>_addr[2]
_B.ddot = <nk_ddot_t><uintptr_t>_addr[3]

STOPS = ("MAX_ITER", "SOLVED", "STATIONARY", "SMALL_STEP", "DIVERGED_START", "SINGULAR", "DIVERGED_R", "LS_FAILED")


cdef inline const int64_t *_ip(const int64_t[::1] a):
    return &a[0] if a.shape[0] else NULL


cdef inline const double *_dp(const double[::1] a):
    return &a[0] if a.shape[0] else NULL


def gn_loop(x, tuple K, consts, lower, upper, ts, bint use_along, double tol, int64_t max_iter, double ftol,
            double xtol, double cap, double floor):
    cdef const int64_t[::1] fcols = K[0], fid = K[2], sp_func = K[4], sp_src = K[5], trow = K[8]
    cdef const int64_t[::1] e_q = K[10], e_fac = K[12], e_dense = K[13], mfid = K[15], mcols = K[16]
    cdef const double[::1] fvals = K[1], fconst = K[3], coef = K[7], e_u = K[11], mvals = K[17]
    cdef const int64_t[:, ::1] F = K[6]
    cdef const double[::1] xv = x, cv = consts, lo = lower, up = upper, tv = ts
    cdef nk_kernel k
    k.fcols, k.fvals, k.fid, k.nnz = _ip(fcols), _dp(fvals), _ip(fid), fcols.shape[0]
    k.fconst, k.nf = _dp(fconst), fconst.shape[0]
    k.sp_func, k.sp_src, k.nsp = _ip(sp_func), _ip(sp_src), sp_src.shape[0]
    k.F, k.D, k.T = &F[0, 0], F.shape[0], F.shape[1]
    k.coef, k.trow, k.m = _dp(coef), _ip(trow), K[9]
    k.e_q, k.e_u, k.e_fac, k.e_dense, k.ne = _ip(e_q), _dp(e_u), _ip(e_fac), _ip(e_dense), e_q.shape[0]
    k.polynomial = K[14]
    k.mfid, k.mcols, k.mvals, k.nm = _ip(mfid), _ip(mcols), _dp(mvals), mfid.shape[0]
    cdef int64_t nx = xv.shape[0]
    if lo.shape[0] != nx or up.shape[0] != nx or F.shape[1] != coef.shape[0]:
        raise ValueError("gn_loop: the bounds or the kernel's arrays do not match x")
    xo, ro = np.empty(nx), np.empty(k.m)
    X, Fs = np.empty((max_iter + 1, nx)), np.empty(max_iter + 1)
    cdef double[::1] xov = xo, rov = ro, Fsv = Fs
    cdef double[:, ::1] Xv = X
    cdef nk_result res
    cdef int rc
    rc = nk_gn_loop(&_B, &k, _dp(xv), nx, _dp(cv), cv.shape[0], _dp(lo), _dp(up), _dp(tv), tv.shape[0],
                    use_along, tol, max_iter, ftol, xtol, cap, floor, &xov[0], &rov[0], &Xv[0, 0], &Fsv[0],
                    &res)  # the GIL held, as numba's gn_loop (no nogil) holds it
    if rc != 0:
        raise MemoryError("gn_loop: work arrays")
    return xo, ro, res.f, res.iterations, res.code, res.val, X, Fs, res.nt
