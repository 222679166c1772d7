"""The compiled least-squares problem: x = [q¹ … qᴺ, b_free], residual Φ(x), sparse Jacobian.

The unknowns are ordered precision point by precision point, then the free design variables, so
the Jacobian is block-diagonal in the qⁱ with dense columns for b (paper eq 31). Every constant
(fixed coordinates, prescribed coordinates, held design variables, literals, targets) sits after
x in the extended vector ``z = [x, c]``; constraint instances hold only indices into ``z``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .batch import BatchEvaluation, sorted_unique
from .batch import split_columns as _split
from .blockarrow import BlockArrow
from .build import BuildContext
from .constraints import KINDS
from .constraints.base import Instance
from .fused import FusedKernel, GroupLayout, fuse_default, template, unique_inverse
from .layout import Layout
from .model import Model
from .report import ConstraintReport, Reporting  # noqa: F401  (ConstraintReport: the API's name here)

if TYPE_CHECKING:
    import scipy.sparse as sp

class Problem(BatchEvaluation, Reporting):
    """Residual Φ(x) and sparse Jacobian J(x) of a compiled model (weights applied)."""

    #: what a problem holds of its own model (values), as opposed to the set-up that depends only
    #: on the structure (groups, fused kernel, CSR pattern): :meth:`_bind` sets exactly these, and
    #: the set-up reuse of :mod:`synth.core.reuse` shares every other attribute. A new value
    #: of the model goes into :meth:`_bind` and this tuple together.
    OWN = ("layout", "model", "instances", "checks", "x0", "lower", "upper", "consts")

    def __init__(self, layout: Layout, instances: list[Instance], checks: list[Instance],
                 fuse: bool | None = None) -> None:
        #: polynomial groups evaluated by one :class:`synth.core.fused.FusedKernel` (default on;
        #: ``NATSYNTH_FUSE=0`` keeps every kind on its own code, for comparison)
        self.fuse = fuse_default(fuse)
        self.nx = layout.nx
        self._bind(layout, instances, checks)
        self._build_pattern()

    def _bind(self, layout: Layout, instances: list[Instance], checks: list[Instance]) -> None:
        """Take the values of a model (its layout and bound constraints): :data:`OWN`."""
        self.layout = layout
        self.model = layout.model
        self.instances = instances
        self.checks = checks
        self.x0 = layout.x0.copy()
        self.lower = layout.lower
        self.upper = layout.upper
        self.consts = np.array(layout.consts)

    @property
    def x_names(self) -> list[str]:
        """The unknowns' names (the layout's, built on first use)."""
        return self.layout.x_names

    @classmethod
    def from_model(cls, model: Model, include_functional: bool = True, fuse: bool | None = None) -> Problem:
        layout = Layout(model)
        instances: list[Instance] = []
        checks: list[Instance] = []
        for i, decl in enumerate(model.constraints):
            kind_cls = KINDS[decl.kind]
            if kind_cls.functional and not include_functional:
                continue
            ctx = BuildContext(layout, decl, f"constraint[{i}]")
            kind, index = kind_cls.build(decl.fields, ctx)
            sizes = kind.arg_sizes()
            assert len(index) == len(sizes), decl.kind
            index = [np.asarray(ix, dtype=np.int64).reshape(ctx.R, s)
                     for ix, s in zip(index, sizes)]
            inst = Instance(kind, index, decl.weight, decl.label, ctx.row_labels, decl.fields)
            if all((ix >= layout.nx).all() for ix in index):
                checks.append(inst)
            else:
                instances.append(inst)
        return cls(layout, instances, checks, fuse=fuse)

    # -- structure ----------------------------------------------------------------------------
    def _build_pattern(self) -> None:
        #: what is computed on first use from the structure alone, shared with every problem that
        #: takes this set-up (synth.core.reuse, explore's starts), keyed by whatever else it reads
        self.by_structure: dict = {}
        self.slices = []
        offset = 0
        for inst in self.instances:
            size = inst.n_rows * inst.kind.n_eq()
            self.slices.append(slice(offset, offset + size))
            offset += size
        self.m = offset
        self._weights = np.concatenate(
            [np.full(inst.size, inst.weight) for inst in self.instances]) if self.instances \
            else np.zeros(0)
        self._build_groups()
        self._build_csr()

    def _build_groups(self) -> None:
        """Instances of one kind with identical parameters are evaluated as one stacked call.

        Every kind is vectorised over rows, so the rows of all such instances can go through one
        ``compute_error`` / ``compute_jacobian`` call (the five-link's seven distances are one
        call of 21 rows, not seven of 3): far fewer Python calls for the same floating-point
        operations. ``_gpos`` is the residual position of each stacked entry, ``_ginv`` the
        gather back to instance order.
        """
        groups: dict[str, list[int]] = {}
        for i, inst in enumerate(self.instances):
            kind = inst.kind
            key = kind.key()
            groups.setdefault(key, []).append(i)
        self._groups = []
        self._fused: list[tuple[np.ndarray, list[slice], np.ndarray | None]] = []
        keys, kept, pos = [], [], []
        #: (R, m, k) shape of every Jacobian block, in the order the values are concatenated
        self._block_shapes: list[tuple[int, int, int]] = []
        #: the groups the fused kernel does not take: (group, residual rows, weight per row or None)
        self._rest: list[tuple[int, np.ndarray, np.ndarray | None]] = []
        #: each group's range in ``_block_shapes``
        self._group_blocks: list[tuple[int, int]] = []
        fusable: list[GroupLayout] = []
        # the pattern as one key row·nx + column per value on an unknown, block by block (no
        # row and column arrays of every value: with the fused kernel's layout they were most
        # of a compile's memory and time at 10,000 precision points)
        nx = max(self.nx, 1)
        for key, members in groups.items():
            insts = [self.instances[i] for i in members]
            kind = insts[0].kind
            index = [np.concatenate([inst.index[a] for inst in insts])
                     for a in range(len(insts[0].index))]
            m = kind.n_eq()
            rowpos = np.concatenate([np.arange(self.slices[i].start, self.slices[i].stop)
                                     for i in members])
            w = np.concatenate([np.full(inst.n_rows, inst.weight) for inst in insts])
            # one gather of z for all arguments of the group (columns split as views after),
            # and no weight product when every weight is 1 (the common case)
            ends = np.cumsum([ix.shape[1] for ix in index]).tolist()
            cuts = [slice(a, b) for a, b in zip([0, *ends[:-1]], ends)]
            ixcat = np.concatenate(index, axis=1)
            # the arguments as views of the one gather (the same values): a second copy of every
            # group's index arrays was a tenth of a 10,000-point problem's memory
            index = [ixcat[:, c] for c in cuts]
            r0 = 0
            for inst in insts:  # and each instance's arguments as views of it too (the same
                # values; its own copies were another tenth)
                r1 = r0 + inst.n_rows
                inst.index = [ix[r0:r1] for ix in index]
                r0 = r1
            self._groups.append((kind, index, w[:, None, None]))
            self._fused.append((ixcat, cuts, None if np.all(w == 1.0) else w[:, None, None]))
            R = index[0].shape[0]
            base = rowpos.reshape(R, m).astype(np.int64)[:, :, None] * nx  # (once per group, not per argument)
            widths = [ix.shape[1] for ix in index]
            tp = template(kind, widths, key) if self.fuse else None
            if tp is not None:
                fusable.append(GroupLayout(kind, ixcat, widths, rowpos, w, tp))
            else:
                self._rest.append((len(self._groups) - 1, rowpos,
                                   None if np.all(w == 1.0) else np.repeat(w, m)))
            self._group_blocks.append((len(self._block_shapes), len(self._block_shapes) + len(index)))
            for ix in index:
                k = ix.shape[1]
                self._block_shapes.append((R, m, k))
                on_x = ix < self.nx
                sel = on_x[0]
                if (on_x == sel).all():  # the same columns on unknowns in every row: keys of those only
                    kept.append(np.broadcast_to(sel, (R, m, k)).ravel())
                    keys.append((base + ix[:, None, sel]).ravel())
                else:
                    on_x = np.broadcast_to(on_x[:, None, :], (R, m, k)).ravel()
                    kept.append(on_x)
                    keys.append((base + ix[:, None, :]).ravel()[on_x])
            pos.append(rowpos)
        self._gpos = np.concatenate(pos) if pos else np.zeros(0, np.int64)
        self._ginv = np.argsort(self._gpos, kind="stable")  # (distinct rows: any sort's order)
        self._gkeep = np.concatenate(kept) if kept else np.zeros(0, bool)
        self._gkey = np.concatenate(keys) if keys else np.zeros(0, np.int64)
        del keys, kept  # (before the kernel's layout, the other large transient)
        self.kernel = FusedKernel(fusable, self.nx, self.nx + self.consts.size, self.m) if fusable else None

    def _build_csr(self) -> None:
        """CSR structure of J, computed once: each call of :meth:`jacobian` only fills data.

        Entries that land on the same (row, column) (an unknown named twice in one equation) share
        one CSR slot and are summed there, as the COO → CSR conversion would (``_slot``: the slot
        of every kept value).
        """
        nx = max(self.nx, 1)
        key = self._gkey
        del self._gkey  # read only here
        uniq, slot = unique_inverse(key)
        del key
        idx_dtype = np.int32 if max(self.m, self.nx, uniq.size) < 2**31 - 1 else np.int64
        rows = uniq // nx
        self._csr_indices = (uniq - rows * nx).astype(idx_dtype)
        # the rows' starts by one count (rows is sorted: searchsorted's answer, without a binary
        # search per row)
        self._csr_indptr = np.zeros(self.m + 1, idx_dtype)
        np.cumsum(np.bincount(rows, minlength=self.m), out=self._csr_indptr[1:])
        del rows
        # each kept value's CSR slot (< nnz: CSR's own index type), read only by the unfused rows'
        # scatter; with every row fused there is none to build (the kernel has its own slots)
        self._slot = slot.astype(idx_dtype, copy=False) if self._rest else None
        if not self._rest:
            self._gkeep = None
        del slot
        self._build_scatter()
        self._block_structure: BlockArrow | None | bool = False  # not built yet
        if self.kernel is not None:  # the kernel's (row, unknown) entries, as CSR slots
            self._kernel_slot = np.searchsorted(uniq, self.kernel.jac_key).astype(idx_dtype, copy=False)
            assert np.array_equal(uniq[self._kernel_slot], self.kernel.jac_key)
        self._rest_duplicates: bool | None = None  # known after the scatter is built

    def _build_scatter(self) -> None:
        """Where each Jacobian block writes its values, in CSR data and in a dense (m, nx) array.

        Every value has one fixed destination, so a call of :meth:`jacobian_values` /
        :meth:`jacobian_dense` writes each unfused kind's blocks straight into a buffer
        (broadcasting rows the kind did not repeat; values that share a (row, unknown) are summed
        by ``np.add.at``, see :meth:`_rest_blocks_duplicate`) and the fused kernel's entries by
        their slots (``_kernel_slot``).
        Entries on constants (columns ≥ nx) go to one spare slot at the end of the buffer, which
        is never read. The scatter is built lazily (first evaluation), it costs one pass.
        """
        self._scatter: list[tuple[np.ndarray, np.ndarray]] | None = None

    def _scatter_indices(self) -> list[tuple[np.ndarray, np.ndarray]]:
        if self._scatter is None and not self._rest:
            self._scatter = []  # every value is the kernel's: no block is scattered
        if self._scatter is None:
            nnz, mn = self._csr_indices.size, self.m * self.nx
            total = int(sum(R * m * k for R, m, k in self._block_shapes))
            dest = np.full(total, nnz, np.int64)
            dest[np.flatnonzero(self._gkeep)] = self._slot  # (the kept positions: not held, 8 B
            # a value, for a scatter a fully fused problem never builds)
            rows = np.repeat(np.arange(self.m, dtype=np.int64), np.diff(self._csr_indptr))
            dense_of = np.append(rows * self.nx + self._csr_indices, mn)
            out, a = [], 0
            for shape in self._block_shapes:
                b = a + shape[0] * shape[1] * shape[2]
                out.append((dest[a:b].reshape(shape), dense_of[dest[a:b]].reshape(shape)))
                a = b
            self._scatter = out
        return self._scatter

    def _rest_blocks_duplicate(self) -> bool:
        """Whether two Jacobian values of the unfused groups land on one (row, unknown) (an
        unknown named twice in one equation): then they are summed (``np.add.at``)."""
        if self._rest_duplicates is None:
            sc = self._scatter_indices()
            nnz = self._csr_indices.size
            d = [sc[b][0].ravel() for g, _, _ in self._rest for b in range(*self._group_blocks[g])]
            d = np.concatenate(d) if d else np.zeros(0, np.int64)
            d = d[d != nnz]
            self._rest_duplicates = bool(sorted_unique(d).size != d.size)
        return self._rest_duplicates

    def _scatter_values(self, x: np.ndarray, buf: np.ndarray, dense: bool) -> None:
        """Write every Jacobian value at ``x`` (weights applied) into ``buf``, CSR data or the
        flattened dense (m, nx) array, each with one spare slot at the end (see
        :meth:`_build_scatter`); positions without a value keep what ``buf`` held (zeros)."""
        z = self.z(x)
        if self.kernel is not None:
            buf[self.kernel.jac_key if dense else self._kernel_slot] = self.kernel.jacobian(z)
        if not self._rest:  # every value is the kernel's: no scatter (two int64 arrays of every
            return  # block's values, half a 10,000-point problem's Jacobian memory, never read)
        which = 1 if dense else 0
        sc = self._scatter_indices()
        add = self._rest_blocks_duplicate()
        for g, _, _ in self._rest:
            kind = self._groups[g][0]
            ixcat, cuts, w = self._fused[g]
            for b, blk in zip(range(*self._group_blocks[g]), kind.compute_jacobian(_split(z[ixcat], cuts))):
                dest = sc[b][which]
                v = blk if w is None else blk * w
                if add:
                    np.add.at(buf, dest, np.broadcast_to(v, dest.shape))
                else:
                    buf[dest] = v

    @property
    def block_structure(self) -> BlockArrow | None:
        """The block-arrow layout of J (see :class:`BlockArrow`), or None when some equation
        ties precision points together (then the solvers use general sparse factorisation)."""
        if self._block_structure is False:
            self._block_structure = BlockArrow.of(self)
        return self._block_structure  # type: ignore[return-value]

    def z(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x, self.consts])

    # -- evaluation ----------------------------------------------------------------------------
    def _errors(self, z: np.ndarray, instances: list[Instance]) -> list[np.ndarray]:
        return [inst.kind.compute_error([z[ix] for ix in inst.index]) for inst in instances]

    def residual(self, x: np.ndarray) -> np.ndarray:
        """Weighted Φ(x), shape ``(m,)``."""
        z = self.z(x)
        if self.kernel is not None and self.kernel.all_rows:
            return self.kernel.residual(z)
        out = np.empty(self.m, dtype=z.dtype)
        if self.kernel is not None:
            out[self.kernel.rows] = self.kernel.residual(z)
        for g, rowpos, w in self._rest:
            ixcat, cuts, _ = self._fused[g]
            e = self._groups[g][0].compute_error(_split(z[ixcat], cuts)).ravel()
            out[rowpos] = e if w is None else e * w
        return out

    def jacobian_values(self, x: np.ndarray) -> np.ndarray:
        """The nonzeros of J(x) in the CSR order of :meth:`jacobian` (weights applied)."""
        # a fresh buffer per call (not a shared one): a compiled problem may be evaluated from
        # several threads, and zeros cost less than the copy a shared buffer would need
        buf = np.zeros(self._csr_indices.size + 1)
        self._scatter_values(x, buf, dense=False)
        return buf[:-1]

    def jacobian(self, x: np.ndarray) -> sp.csr_matrix:
        """Weighted ∂Φ/∂x as CSR, shape ``(m, nx)`` (canonical: sorted, no duplicates)."""
        import scipy.sparse as sp  # deferred: small problems never build a sparse matrix, and
        # importing scipy.sparse is a third of a `natsynth synthesize` of Example 1

        J = sp.csr_matrix((self.jacobian_values(x), self._csr_indices.copy(),
                           self._csr_indptr.copy()), shape=(self.m, self.nx))
        J.has_sorted_indices = True
        J.has_canonical_format = True
        return J

    def jacobian_dense(self, x: np.ndarray) -> np.ndarray:
        """J(x) as a dense ``(m, nx)`` array (equal to ``jacobian(x).toarray()``, without the
        sparse matrix: kinematic analysis of one configuration works on small dense systems)."""
        if self.kernel is not None and not self._rest:  # summed straight into place
            return self.kernel.jacobian_into(self.z(x), self.m * self.nx).reshape(self.m, self.nx)
        buf = np.zeros(self.m * self.nx + 1)
        self._scatter_values(x, buf, dense=True)
        return buf[:-1].reshape(self.m, self.nx)

    def _coo_pattern(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(kept, rows, cols) of every Jacobian value in instance order (reference assembly)."""
        rows, cols = [], []
        for inst, sl in zip(self.instances, self.slices):
            R, m = inst.n_rows, inst.kind.n_eq()
            base = sl.start + (np.arange(R)[:, None] * m + np.arange(m)[None, :])  # (R, m)
            for ix in inst.index:
                k = ix.shape[1]
                rows.append(np.broadcast_to(base[:, :, None], (R, m, k)).ravel())
                cols.append(np.broadcast_to(ix[:, None, :], (R, m, k)).ravel())
        rows_a = np.concatenate(rows) if rows else np.zeros(0, np.int64)
        cols_a = np.concatenate(cols) if cols else np.zeros(0, np.int64)
        keep = cols_a < self.nx
        return keep, rows_a[keep], cols_a[keep]

    def jacobian_coo(self, x: np.ndarray) -> sp.csr_matrix:
        """Reference assembly through COO → CSR (what :meth:`jacobian` reproduces; for tests)."""
        import scipy.sparse as sp

        keep, rows, cols = self._coo_pattern()
        z = self.z(x)
        vals = []
        for inst in self.instances:
            blocks = inst.kind.compute_jacobian([z[ix] for ix in inst.index])
            for blk, ix in zip(blocks, inst.index):
                R, m, k = inst.n_rows, inst.kind.n_eq(), ix.shape[1]
                vals.append((np.broadcast_to(blk, (R, m, k)) * inst.weight).ravel())
        v = np.concatenate(vals)[keep] if vals else np.zeros(0)
        return sp.csr_matrix((v, (rows, cols)), shape=(self.m, self.nx))

    def cost(self, x: np.ndarray) -> float:
        """ΦᵀΦ (plain sum of squares, the paper's printed figure)."""
        r = self.residual(x)
        return float(r @ r)
