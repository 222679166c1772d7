"""Pieces shared by the hand-written methods: normal-equation steps and stopping tests."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse as sp

#: up to this many unknowns the normal equations are factorised dense (faster than SuperLU)
DENSE_LIMIT = 200

try:  # numpy's own LAPACK gufunc, without numpy.linalg.solve's per-call wrapper (type checks,
    # result wrapping: ~30 µs of a 64 × 64 solve here, a fifth of a Gauss-Newton iteration)
    from numpy.linalg._umath_linalg import solve1 as _solve1
except ImportError:  # a numpy that moved it: the public function, same LAPACK call
    _solve1 = None


def lu_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A⁻¹b by LAPACK's LU, batched over leading axes (``A (..., n, n)``, ``b (..., n)``), with
    NaN in the rows of a singular A instead of ``numpy.linalg.solve``'s LinAlgError, which fails a
    whole batch for one singular matrix. The callers test ``isfinite`` and fall back or refuse."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        if _solve1 is not None:
            return _solve1(A, b)
        try:
            return np.linalg.solve(A, b[..., None])[..., 0]
        except np.linalg.LinAlgError:   # one at a time: the singular ones stay NaN
            out = np.full(np.shape(b), np.nan)
            for k in np.ndindex(A.shape[:-2]):
                try:
                    out[k] = np.linalg.solve(A[k], b[k])
                except np.linalg.LinAlgError:
                    pass
            return out


@dataclass
class Trace:
    """What a method did: iterate history (for Fig. 9 style plots) and ΦᵀΦ per iteration."""

    x: list[np.ndarray] = field(default_factory=list)
    cost: list[float] = field(default_factory=list)
    #: the compiled loop's iterates as one (len(x), nx) array (x is its rows), else None
    stack: np.ndarray | None = None

    def add(self, x: np.ndarray, cost: float) -> None:
        self.x.append(x.copy())
        self.cost.append(cost)


def normal_step(J: sp.csr_matrix, r: np.ndarray, damping: float = 0.0,
                floor: float = 1e-12, structure=None) -> tuple[np.ndarray, np.ndarray]:
    """Solve (JᵀJ + μ D) Δx = −Jᵀr; returns (Δx, Jᵀr).

    ``D = diag(JᵀJ)`` (Marquardt scaling). A relative Tikhonov ``floor`` keeps the system
    solvable when constraints are redundant (they often are: sin/cos pairs, three-row cross
    products) or an unknown appears in no equation; it does not move a well-posed step.

    ``structure``: the problem's :class:`synth.core.blockarrow.BlockArrow` (``J`` must come
    from that problem's ``jacobian``): block elimination, linear in the number of precision
    points. Without it: dense LU for small systems, else sparse LU (SuperLU) with a symmetric
    minimum-degree ordering and diagonal pivots (JᵀJ + εI is symmetric positive definite).
    """
    n = J.shape[1]
    if n <= DENSE_LIMIT:  # a few dense BLAS calls beat any sparse bookkeeping here
        A, g = dense_normal(J, r)
        return dense_solve(A, g, damping, floor, overwrite=True), g
    if structure is not None and structure.matches(J):
        return structure.normal_step(J.data, r, damping, floor)
    import scipy.sparse as sp  # deferred: only large problems come here

    Jt = J.T.tocsr()
    A = (Jt @ J).tocsc()
    g = Jt @ r
    d = A.diagonal()
    scale = d.max() if d.size and d.max() > 0 else 1.0
    reg = damping * np.maximum(d, floor * scale) + floor * scale
    A = A + sp.diags(reg, format="csc")
    try:
        import scipy.sparse.linalg as spla  # deferred: costly import, sparse path only
        lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError as e:  # "Factor is exactly singular"
        raise np.linalg.LinAlgError(f"normal equations are singular ({e})") from None
    dx = lu.solve(-g)
    dx = np.asarray(dx).ravel()
    if not np.all(np.isfinite(dx)):
        raise np.linalg.LinAlgError("normal equations are singular")
    return dx, g


def dense_normal(J, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(JᵀJ, Jᵀr) of a small system as dense arrays (what :func:`dense_solve` takes; a method
    that solves several damped systems with one Jacobian forms them once)."""
    Jd = np.asarray(J) if isinstance(J, np.ndarray) else J.toarray()
    return Jd.T @ Jd, Jd.T @ r


def dense_solve(A: np.ndarray, g: np.ndarray, damping: float = 0.0, floor: float = 1e-12,
                overwrite: bool = False) -> np.ndarray:
    """Δx of (A + μ D + εI) Δx = −g for A = JᵀJ from :func:`dense_normal` (the dense branch of
    :func:`normal_step`, same arithmetic). ``overwrite``: A may be used as the work array."""
    n = g.size
    if not n:
        return np.zeros(0)
    A = regularised(A, damping, floor, overwrite)
    # LU (numpy) rather than LAPACK Cholesky: at these sizes both cost the same (measured at
    # n = 64), scipy.linalg's import would add to every `natsynth synthesize`, and on an
    # underdetermined system (the paper five-link) the floor makes A ill-conditioned, so any
    # other factorisation moves the design along its solution manifold (2e-3 with (JJᵀ + εI))
    dx = lu_solve(A, -g)
    if not np.all(np.isfinite(dx)):
        raise np.linalg.LinAlgError("normal equations are singular")
    return dx


def regularised(A: np.ndarray, damping: float = 0.0, floor: float = 1e-12,
                overwrite: bool = False) -> np.ndarray:
    """A + μ D + εI of :func:`dense_solve` (D = diag(A), ε = ``floor`` × its largest entry), for a
    caller that solves it for several right-hand sides."""
    n = A.shape[0]
    if not overwrite:
        A = A.copy()
    diag = A.reshape(-1)[::n + 1]  # a view: the floor goes onto A in place
    d = diag.copy()
    top = d.max() if n else 0.0
    scale = top if top > 0 else 1.0
    diag += damping * np.maximum(d, floor * scale) + floor * scale if damping else floor * scale
    return A


def project(x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    return np.minimum(np.maximum(x, lower), upper)


def predicted_reduction(J: sp.csr_matrix, g: np.ndarray, dx: np.ndarray) -> float:
    """ΦᵀΦ decrease the linear model predicts for step Δx: −(2 gᵀΔx + ‖JΔx‖²)."""
    Jd = J @ dx
    return float(-(2.0 * g @ dx + Jd @ Jd))
