"""The rank report's LAPACK calls without numpy's wrappers (a fifth of a small problem's report):
R of a QR (dgeqrf), singular values (gesdd) and R⁻¹ of a triangular R (dtrtri), each the same
routine whatever else the process has imported, so a verdict reads the same numbers in a one-shot
run and in a process that loaded the compiled kernels (tests/test_compiled_verdict.py)."""

from __future__ import annotations

import functools

import numpy as np

try:  # numpy's LAPACK gufunc of np.linalg.qr(a, mode="r"), without its wrapper
    from numpy.linalg._umath_linalg import qr_r_raw as _qr_r_raw
except ImportError:  # a numpy that moved it: the public function, the same LAPACK dgeqrf
    _qr_r_raw = None


def _qr_r(A: np.ndarray) -> np.ndarray:
    """``np.linalg.qr(A, mode="r")`` of a real (m, n) A, m ≥ n: the gufunc it calls (LAPACK dgeqrf
    on a copy) and its upper triangle as ``np.triu`` takes it (``where`` of a mask, kept per
    shape), without the wrapper's checks and error state (a fifth of the call at 64 × 57); the
    public function for anything else (a NaN, a numpy without the gufunc)."""
    m, n = A.shape
    if _qr_r_raw is None or A.dtype != np.float64 or m < n or not np.isfinite(A).all():
        return np.linalg.qr(A, mode="r")
    a = np.array(A, float)  # C order, as np.linalg.qr's astype(copy=True) gives it
    _qr_r_raw(a, signature="d->d")
    mask = _UPPER.get(n)
    if mask is None:
        mask = _UPPER[n] = np.tri(n, n, -1, bool).T.copy() | np.eye(n, dtype=bool)
    return np.where(mask, a[:n], np.zeros(1, a.dtype))


#: np.triu's masks per size (upper triangle and diagonal True)
_UPPER: dict[int, np.ndarray] = {}


try:  # numpy's LAPACK gufunc, without np.linalg.svd's wrapper (a fifth of a wiper's rank report)
    from numpy.linalg._umath_linalg import svd as _svd_values
except ImportError:  # a numpy that moved it: the public function, the same LAPACK call
    _svd_values = None


def _singular_values(J: np.ndarray) -> np.ndarray:
    """``np.linalg.svd(J, compute_uv=False)``: the gufunc np.linalg calls (same LAPACK gesdd) for a
    finite J; the public function otherwise (its LinAlgError on NaN, or on no convergence)."""
    if _svd_values is not None and J.dtype == np.float64 and np.isfinite(J).all():
        s = _svd_values(J, signature="d->d")
        if np.isfinite(s).all():
            return s
    return np.linalg.svd(J, compute_uv=False)


def _triangular_inverse(R: np.ndarray) -> np.ndarray | None:
    """R⁻¹ of an upper-triangular R, None when singular (or not finite): always LAPACK's dtrtri
    (n³/3; numpy's general inverse, an LU, costs four times as much at n = 57), whatever else the
    process has imported, so the proof and the undetermined variables' 1e-6 threshold read the
    same R⁻¹ in a one-shot run and in a process that loaded the compiled kernels. The routine is
    numpy's own OpenBLAS's (the wheel's scipy-openblas64, by ctypes: no scipy.linalg import),
    else scipy's (``scipy.linalg.lapack``, a dependency) on a numpy built without it."""
    n = R.shape[0]
    if n == 0 or not np.isfinite(R).all():
        return None
    call = _dtrtri()
    if call is None:
        from scipy.linalg import lapack

        Ri, info = lapack.dtrtri(R, lower=0)
        return Ri if info == 0 else None
    A = np.array(R, float, order="F")  # upper triangle read in Fortran order, as scipy's wrapper
    return A if call(A, n) == 0 else None


@functools.cache
def _dtrtri():
    """numpy's bundled OpenBLAS's ILP64 dtrtri as ``call(A, n) -> info`` (``A`` Fortran-ordered,
    inverted in place), or None when numpy has no such library (then scipy's is used)."""
    import ctypes
    import glob
    import os

    here = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "libscipy_openblas64_*.so*")
    for path in sorted(glob.glob(here)):
        try:
            f = ctypes.CDLL(path).scipy_dtrtri_64_
        except (OSError, AttributeError):
            continue
        f.restype = None
        return functools.partial(_call_dtrtri, f)
    return None


def _call_dtrtri(f, A: np.ndarray, n: int, lda: int | None = None) -> int:
    """``f`` (Fortran dtrtri, ILP64) on the upper n × n triangle of the Fortran-ordered ``A``
    (leading dimension ``lda``, n unless given), in place; LAPACK's info (0: inverted; > 0: a
    zero pivot). The constant arguments are made once."""
    import ctypes

    const = _DTRTRI_ARGS
    if not const:
        const.extend((ctypes.c_char_p(b"U"), ctypes.c_char_p(b"N"), ctypes.c_size_t(1)))
    size, info = ctypes.c_int64(n), ctypes.c_int64(0)
    ld = size if lda is None else ctypes.c_int64(lda)
    f(const[0], const[1], ctypes.byref(size), ctypes.c_void_p(A.ctypes.data), ctypes.byref(ld),
      ctypes.byref(info), const[2], const[2])
    return int(info.value)


def _wide_inverse(J: np.ndarray) -> tuple[np.ndarray, float] | None:
    """(R⁻¹, ‖R‖_F²) of Jᵀ = QR for a finite (m, n) J, m < n — the numbers of
    ``_triangular_inverse(_qr_r(J.T))`` from one copy: dgeqrf (numpy's gufunc) leaves R in the
    upper triangle of its Fortran-ordered copy of Jᵀ, and dtrtri (the same routine, the same
    triangle: the leading dimension n instead of m moves no rounding) inverts it there; the
    reflectors under it are zeroed. ‖R‖_F = ‖J‖_F (Q is orthogonal; the two sums differ by
    rounding, ~m·n·ε relative, where the proof they enter asks for a factor 1000). None when the
    fast routines are missing, J is not finite or R is singular: the caller takes the public
    route then."""
    m, n = J.shape
    call = _dtrtri()
    if _qr_r_raw is None or call is None or J.dtype != np.float64 or not m < n or m == 0:
        return None
    fro = float(np.add.reduce((J * J).ravel()))  # NaN or inf unless every element is finite
    if not np.isfinite(fro):
        return None
    a = np.array(J.T, float)  # Fortran order (n, m), as np.linalg.qr's astype(copy=True) gives it
    if not a.flags.f_contiguous:
        return None
    _qr_r_raw(a, signature="d->d")
    if call(a, m, n) != 0:
        return None
    Ri = a[:m]
    lower = _LOWER.get(m)
    if lower is None:
        lower = _LOWER[m] = np.tri(m, m, -1, bool)
    Ri[lower] = 0.0
    return Ri, fro


#: the strict lower triangle's mask per size (the reflectors _wide_inverse zeroes)
_LOWER: dict[int, np.ndarray] = {}


#: dtrtri's constant arguments (uplo, diag, the two hidden string lengths), made on first use
_DTRTRI_ARGS: list = []
