"""The block-arrow normal equations by numpy or by the compiled kernel (issue 28, item 2).

:func:`structure_for` gives a solver the problem's :class:`synth.core.blockarrow.BlockArrow`
(numpy: batched matmul and LAPACK solves) or, when :func:`synth.solvers.compiled.selected`
chooses the kernel, the same structure whose ``normal_step`` is
:func:`synth.solvers._block_kernels.normal_step` (numba: the blocks' products from each row's
nonzeros, Cholesky per block; same D, same floor, same elimination). Selection is
:mod:`synth.solvers.compiled`'s one rule (:func:`compiled.wanted`): ``numpy`` (the default)
always numpy; ``compiled`` loads the kernel (numpy when numba is absent, :func:`load_error` says
why); ``auto`` the kernel when the process decided for the kernels (their cache warm), else numpy
for the whole process — never a switch when a load finishes. ``python -m natsynth.build_kernel``
builds this kernel's cache with the others (:func:`load`).
"""

from __future__ import annotations

import numpy as np

from . import compiled
from .common import DENSE_LIMIT

_state: dict = {"module": None, "rank": None, "loop": None, "error": None}

#: a :class:`CompiledView` that takes it runs the whole iteration as one compiled call
#: (:func:`run_gn`); False: the Python loop with one compiled call per step (what the tests and
#: benchmarks compare it with)
WHOLE_LOOP = True

#: the most distinct (coefficient, form entry) pairs the whole loop's Jacobian reads from a table
#: (:func:`synth.solvers._block_loop.entry_order`; more: one pair per entry)
PAIRS = 64


def load() -> bool:
    """Import (compile, or load from numba's cache) the kernels and run each entry point once on a
    tiny system; False when they cannot (numba absent or broken: :func:`load_error` says why)."""
    if _state["module"] is None and _state["error"] is None:
        try:
            from . import _block_kernels as k
            from . import _block_loop as lk
            from . import _rank_kernels as rk

            _warm(k, rk, lk)
            _state["module"], _state["rank"], _state["loop"] = k, rk, lk
        except Exception as e:  # numba absent or broken: numpy, and say why
            _state["error"] = f"{type(e).__name__}: {e}"
    return _state["module"] is not None


def _warm(k, rk, lk) -> None:
    """Every entry point once on one block of one pose and one design unknown (a row on both,
    then a design-only row), with the index types it meets: numba compiles them or loads them
    from its cache, here, not inside a timed solve."""
    two, one = np.array([0, 1], np.int64), np.ones(2)
    ptr, qend = np.arange(3), np.array([1, 1])  # row 0 on the pose, row 1 (design-only) on b
    k.normal_step(one, one, 0.0, 1e-12, 1, 1, 1, 1, ptr, qend, two, two, two)  # BlockArrow's int64
    rk.rank_parts(one, 1, 1, 1, 1, ptr, two, 1e-9)
    rk.largest_singular(one, 1, 1, 1, ptr, two, 2, 5)
    K = compiled.arrays(_tiny_kernel(), index=compiled.INDEX)  # (a large problem's index type)
    lk.slots(lk.entries_of(np.array([0, 3], np.int32), np.array([2, 4]), 1, 1, 1, 1, 1)[3], two)
    z = np.ones(K[0].max() + 1)
    k.along(z, np.ones(z.size), K, np.ones(1))
    # the compiled view's int32 indices (_index_type), every array of the size its kernels read
    i32, n = np.int32, K[10].size
    ptr, qend, two = ptr.astype(i32), qend.astype(i32), two.astype(i32)
    k.jacobian_values(z, K, K[13].size, np.arange(n, dtype=i32))
    k.step_ordered(one, one, 0.0, 1e-12, 1, 1, 1, 1, ptr, qend, two, two)
    k.predicted(one, one, one, 1, 1, 1, ptr, two)
    f1, m1 = np.ones(1), np.ones((1, 1))
    w = (z, np.ones(K[3].size), np.ones(K[3].size + K[5].size), f1, np.ones(K[9]), np.ones(K[9]), f1)
    zs = (ptr, qend, two, two, ptr, two, two, np.ones((2, 2)))
    b = (m1, one, np.ones((1, 1, 1)), m1, np.ones((k.CHUNK, 2)), np.ones((2, 2)), f1, one, one, f1, one, one, one)
    for most in (PAIRS, 0):  # (its table of distinct pairs, and one pair per entry)
        lk.entry_order(np.arange(n, dtype=i32), K[10], K[6], K[7], K[11], np.empty(n + 1, i32), np.empty(n, i32),
                       np.empty(n, i32), most)
    lk.gn_blocks(z[:1].copy(), K, w, (f1, f1, f1, f1, f1), b, zs, one, 0.0, 0, 0.0, 0.0, 1.0, 1e-12, 1, 1, 1, 1)
    rk.certify_at(z[:1].copy(), K, w, zs, b, 1e-9, 1, 1, 1, 1)


def _tiny_kernel():
    """The fused kernel of a one-distance problem (two factors a term, as the five-link's)."""
    from ..core.model import Model
    from ..core.problem import Problem

    m = Model(2, ["p"], name="tiny")
    m.point("a", fixed=[0.0, 0.0])
    m.point("b", initial=[1.0, 0.0])
    m.add("distance", points=["a", "b"], length=1.0)
    return Problem.from_model(m).kernel


def kernel(choice: str):
    """The loaded kernel module under ``choice`` (None: numpy), by the one rule of
    :func:`synth.solvers.compiled.wanted`."""
    if choice == "numpy" or not compiled.wanted(choice):
        return None
    return _state["module"] if load() else None


def load_error() -> str | None:
    """Why the kernel did not load (None: loaded, or not tried)."""
    return _state["error"]


class KernelStructure:
    """A BlockArrow whose normal equations the compiled kernel solves (everything else is the
    structure's own)."""

    def __init__(self, structure, module) -> None:
        self._s, self._k = structure, module

    def __getattr__(self, name: str):
        return getattr(self._s, name)

    def normal_step(self, data: np.ndarray, r: np.ndarray, damping: float = 0.0,
                    floor: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
        dx, g = self._solve(np.ascontiguousarray(data, float), np.ascontiguousarray(r, float),
                            float(damping), float(floor))
        if not np.all(np.isfinite(dx)):
            raise np.linalg.LinAlgError("normal equations are singular")
        return dx, g

    def _solve(self, data, r, damping, floor):
        s = self._s
        return self._k.normal_step(data, r, damping, floor, s.N, s.nb, s.nd, s.mb, *s.row_entries())

    def smax(self, data: np.ndarray) -> float:
        """The largest singular value of J from its CSR data (compiled Lanczos on JᵀJ)."""
        s = self._s
        ptr, _, ecol, esrc, _ = s.row_entries()
        return float(_state["rank"].largest_singular(np.ascontiguousarray(data[esrc], float), s.N, s.nb, s.mb,
                                              ptr, ecol, s.nx, 200))

    def rank(self, data: np.ndarray, smax: float, rtol: float = 1e-9):
        """:meth:`synth.core.blockarrow.BlockArrow.rank` by the compiled per-block QR/SVD
        (:func:`synth.solvers._rank_kernels.rank_parts`); with a null space in the design
        columns (or no design column) numpy's, which also gives that null space's basis."""
        s = self._s
        if s.nd == 0:
            return s.rank(data, smax, rtol)
        ptr, _, ecol, esrc, _ = s.row_entries()
        tol = max(smax, 1e-300) * rtol
        rank_q, sb, _ = _state["rank"].rank_parts(np.ascontiguousarray(data[esrc], float), s.N, s.nb, s.nd, s.mb,
                                           ptr, ecol, tol)
        rank_b = int((sb > tol).sum())
        if rank_b < s.nd:
            return s.rank(data, smax, rtol)
        return int(rank_q) + rank_b, np.zeros((s.nd, 0))


class BlockJacobian:
    """J of a :class:`CompiledView`: its values in the block order of the view's
    :class:`OrderedStructure` (only the fused kernel's entries: the CSR pattern's other slots are
    structural zeros), with what :func:`synth.solvers.common.normal_step` reads of a matrix."""

    def __init__(self, data: np.ndarray, shape: tuple[int, int]) -> None:
        self.data, self.shape = data, shape
        self.nnz = data.size


class OrderedStructure(KernelStructure):
    """The compiled normal equations of a :class:`CompiledView`'s :class:`BlockJacobian`, whose
    values are already in block order (no gather); ``entries``: ``BlockArrow.entries_of``."""

    def __init__(self, structure, module, entries: tuple[np.ndarray, ...]) -> None:
        super().__init__(structure, module)
        self._e = entries

    def matches(self, J) -> bool:
        return isinstance(J, BlockJacobian) and J.shape[1] == self._s.nx and J.nnz == self._e[2].size

    def _solve(self, data, r, damping, floor):
        s, (ptr, qend, ecol, _, rsrc) = self._s, self._e
        return self._k.step_ordered(data, r, damping, floor, s.N, s.nb, s.nd, s.mb, ptr, qend, ecol, rsrc)


def _i64(a) -> np.ndarray:
    return np.ascontiguousarray(a, np.int64)


def _index_type(n: int) -> type:
    """int32 for indices below ``n`` when they fit (the compiled view's), else int64."""
    return np.int32 if n < 2**31 - 1 else np.int64


def structure_for(problem, kernel_choice: str | None = None):
    """``problem``'s block-arrow structure (None: it has none), its normal equations by the
    kernel when ``kernel_choice`` (else ``NATSYNTH_KERNEL``) selects it and it is loaded."""
    structure = getattr(problem, "block_structure", None)
    if structure is None or isinstance(structure, KernelStructure) or problem.nx <= DENSE_LIMIT:
        return structure  # (a small system is solved dense: no block solve to compile for)
    module = kernel(compiled.selected(kernel_choice))
    return structure if module is None else KernelStructure(structure, module)


class CompiledView:
    """A fully fused problem whose Φ, Φ along a line (polynomial kernels) and Jacobian values
    come from compiled loops (:func:`synth.solvers._kernels.residual` and ``along``, read-only,
    and :func:`synth.solvers._block_kernels.jacobian_values`): the same sums in the same order
    as the numpy kernel's bincounts. J's values are summed straight into the block order of the
    normal equations (:class:`BlockJacobian`, solved by :class:`OrderedStructure`), and the
    linear model's predicted decrease is compiled too; everything else is the problem's own."""

    def __init__(self, problem, kernels, block_kernels) -> None:
        self._p, self._k, self._bk = problem, kernels, block_kernels
        fk = problem.kernel
        self._K = compiled.arrays(fk)
        self._consts = np.ascontiguousarray(problem.consts, float)
        s = problem.block_structure
        # the order is the structure's and the kernel's alone: kept on the structure (which holds
        # no reference to the problem) for the next view of the same problem, e.g. the rank
        # report's after the solve or a repeated solve
        kept = getattr(s, "_compiled_order", None)
        if kept is None or kept[0] is not fk:  # BlockArrow.entries_of's arrays, compiled (linear)
            lk = _state["loop"]
            entries = lk.entries_of(s.dest[problem._kernel_slot], s.rdest, s.N, s.nb, s.nd, s.mb, s.m0)
            slot = lk.slots(entries[3], _i64(fk.e_entry))
            # int32 indices (half the bytes every pass of the loop reads) when they fit
            it = _index_type(max(fk.e_entry.size, entries[0][-1] + 1, entries[0].size))
            # (the CSR entry of each block-order entry, ``order``, served only ``slot``: not kept)
            entries = tuple(None if a is entries[3] else np.ascontiguousarray(a, it) for a in entries)
            kept = s._compiled_order = [fk, np.ascontiguousarray(slot, it), entries, None]
        self._kept = kept
        self._slot, entries = kept[1], kept[2]
        self._nval = entries[2].size
        self.block_structure = OrderedStructure(s, block_kernels, entries)

    @property
    def _loop(self) -> tuple:
        """The whole loop's structure (:meth:`_loop_arrays`), built on first use and kept."""
        if self._kept[3] is None:
            self._kept[3] = self._loop_arrays()
        return self._kept[3]

    def __getattr__(self, name: str):
        return getattr(self._p, name)

    def _z(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(x, float), self._consts])

    def residual(self, x: np.ndarray) -> np.ndarray:
        return self._k.residual(self._z(x), self._K)

    def residuals_along(self, x: np.ndarray, dx: np.ndarray, ts: np.ndarray) -> np.ndarray:
        return self._bk.along(self._z(x), np.ascontiguousarray(dx, float), self._K,
                              np.ascontiguousarray(np.reshape(ts, -1), float))

    def jacobian(self, x: np.ndarray) -> BlockJacobian:
        data = self._bk.jacobian_values(self._z(x), self._K, self._nval, self._slot)
        return BlockJacobian(data, (self._p.m, self._p.nx))

    def predicted_reduction(self, J: BlockJacobian, g: np.ndarray, dx: np.ndarray) -> float:
        """−(2 gᵀΔx + ‖JΔx‖²), as :func:`synth.solvers.common.predicted_reduction`."""
        s = self.block_structure
        ptr, _, ecol, _, _ = s._e
        return float(self._bk.predicted(J.data, np.ascontiguousarray(g, float),
                                        np.ascontiguousarray(dx, float), s.N, s.nb, s.mb, ptr, ecol))


    def takes_whole_loop(self) -> bool:
        """Whether :func:`synth.solvers._block_loop.gn_blocks` runs this view: terms of two
        factors, no finite bound (the search expands Φ in t, as _LineSearch then does)."""
        p = self._p
        return (WHOLE_LOOP and _state["loop"] is not None and self._K[6].shape[0] == 2
                and hasattr(p, "residuals") and bool(getattr(p, "polynomial_line", False))
                and not (np.isfinite(p.lower).any() or np.isfinite(p.upper).any()))

    def _loop_arrays(self) -> tuple:
        """The structure of :func:`~synth.solvers._block_loop.gn_blocks`: the rows' (ptr, qend,
        ecol, rsrc), then each block-order entry's kernel entries (in entry order): sptr, the
        index of their (coefficient, form entry) pair in the table (the last array), the value
        index of the term's other factor — indices of the view's type, no float per entry."""
        K, n, it = self._K, self._slot.size, self._slot.dtype
        ptr, qend, ecol, _, rsrc = self.block_structure._e
        sptr, pj, fj = np.empty(self._nval + 1, it), np.empty(n, it), np.empty(n, it)
        tab = _state["loop"].entry_order(self._slot, K[10], K[6], K[7], K[11], sptr, pj, fj, PAIRS)
        return (ptr, qend, ecol, rsrc, sptr, pj, fj, tab)

    def run_gn(self, x: np.ndarray, ts: np.ndarray, cost_tol: float, max_iter: int, ftol: float,
               xtol: float, cap: float) -> tuple:
        """:func:`synth.solvers._block_loop.gn_blocks` from ``x`` with work arrays for this solve
        (numpy's, so tracemalloc counts them): its raw return."""
        s, K, m = self._p.block_structure, self._K, self._p.m
        nf, e = K[3].size, np.empty
        W, B = self._work(x)
        A = (e(nf), e(m), e(m), e(m), e(ts.size))
        return _state["loop"].gn_blocks(np.ascontiguousarray(x, float), K, W, A, B, self._loop, ts,
                                        cost_tol, max_iter, ftol, xtol, cap, 1e-12, s.N, s.nb, s.nd, s.mb)

    def _work(self, x: np.ndarray) -> tuple[tuple, tuple]:
        """gn_blocks' work arrays W and B for a solve from ``x`` (numpy's, so tracemalloc counts them)."""
        s, K, nx, m = self._p.block_structure, self._K, self._p.nx, self._p.m
        N, nb, nd = s.N, s.nb, s.nd
        nf, nv, e = K[3].size, K[3].size + K[5].size, np.empty
        # the factor values are the forms when there is no special factor (one array for both,
        # the same numbers); f′ is never read by this loop (its residuals take no derivative)
        y = e(nf)
        W = (self._z(x), y, y if nv == nf else e(nv), np.ones(0), e(m), e(m), e(nx))
        B = (e((nd, nd)), e(nx), e((N, nb, nb)), e((nb, nb)), e((self._bk.CHUNK * nb, nd + 1)), e((nd + 1, nd + 1)),
             e(nd), e(self._loop[0].size - 1), e(nx), e(nb), e(self._nval), e(nx), e(nx))
        return W, B

    def certified_rank(self, x: np.ndarray, rtol: float = 1e-9) -> bool:
        """Whether J(x) is certified of full column rank at the rank report's threshold (every
        singular value above ``rtol`` × the largest) by one block elimination at ``x``
        (:func:`synth.solvers._rank_kernels.certify_at`: the verdict at the cost of one iteration;
        not from the loop's last factors: their floor ε = 1e-12·max diag(JᵀJ) grows with N, and
        its bound on S, ε·tr ΣWᵀW/λ_min(H), exceeds λ_min(S) at N = 1000). False: not certified
        (the rank is then computed by SVD), or terms of other than two factors."""
        if self._K[6].shape[0] != 2 or _state["rank"] is None:
            return False
        s = self._p.block_structure
        W, B = self._work(x)
        return bool(_state["rank"].certify_at(np.ascontiguousarray(x, float), self._K, W, self._loop, B,
                                              float(rtol), s.N, s.nb, s.nd, s.mb)[0])


def run_gn(loop, x: np.ndarray, *, max_iter: int, line_search_points: int, cost_tol: float,
           ftol: float | None, xtol: float | None, cap: float):
    """The whole Gauss-Newton iteration of a :class:`CompiledView` ``loop`` in one compiled call
    (:mod:`synth.solvers._block_loop`): (x, status, message, iterations, trace, stop) as
    gauss_newton's newton() returns them, or None when ``loop`` does not take it."""
    if not isinstance(loop, CompiledView) or not loop.takes_whole_loop():
        return None
    from . import _block_loop as lk
    from .common import Trace
    from .newton import MESSAGES, STATUS, stop_text

    n = max(int(line_search_points), 1)
    xf, _, f, it, code, val, xs, fs = loop.run_gn(
        x, np.arange(1, n + 1) / n, float(cost_tol), int(max_iter), -1.0 if ftol is None else float(ftol),
        -1.0 if xtol is None else float(xtol), float(cap))
    reason = _STOPS[code]
    text = stop_text(MESSAGES, reason, it, max_iter, f, MESSAGES["start"] if code == lk.DIVERGED_START else None,
                     detail=_DETAIL.get(code, ""), ratio=val, step=val)
    return xf, STATUS.get(reason, -1), text, it, Trace(x=list(xs), cost=list(fs)), reason


#: gn_blocks' stop codes (_kernels' numbering) as newton()'s reasons, and their details
_STOPS = ("max_iter", "solved", "stationary", "small_step", "diverged", "singular", "diverged",
          "line_search_failed")
_DETAIL = {5: "normal equations are singular", 6: "the residual is not finite",
           7: "no trial point along the increment decreased ΦᵀΦ"}


def view(problem, kernel_choice: str | None = None):
    """``problem`` for the Gauss-Newton loop: a :class:`CompiledView` when the kernels are selected
    and loaded and the problem is a large (block-solved), fully fused, polynomial one; else itself."""
    choice = compiled.selected(kernel_choice)
    fk = getattr(problem, "kernel", None)
    if (choice == "numpy" or problem.nx <= DENSE_LIMIT or fk is None or not fk.all_rows
            or getattr(problem, "_rest", True) or not fk.polynomial or fk.e_q.size == 0
            or getattr(problem, "hard_rows", None) is not None or hasattr(problem, "predicted_reduction")
            or getattr(problem, "block_structure", None) is None):
        return problem
    bk = kernel(choice)
    if bk is None or not compiled.wanted(choice):
        return problem
    from . import _kernels

    return CompiledView(problem, _kernels, bk)
