"""The compile's layout as it was built point by point before the vectorised build (stop 34):
the reference that tests/test_compile_reference.py holds the new arrays to, bit for bit.

Copied from synth/core/layout.py and synth/core/fused.py at 1ce4f66 (the Layout, the fused
kernel's builder and its layout steps) and from Problem._build_csr (np.unique); only renamed.
Not imported by the library.
"""

from __future__ import annotations

import math

import numpy as np
from natsynth.synth.core.errors import SpecError
from natsynth.synth.core.forms import FUNCS, MAX_DEGREE, ONE
from natsynth.synth.core.fused import INDEX_LIMIT, GroupLayout
from natsynth.synth.core.model import AXES, Model

AXIS_NAMES = list(AXES)


def _runs(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if not a.size:
        return a.copy(), np.zeros(0, np.int64)
    start = np.empty(a.size, bool)
    start[0] = True
    np.not_equal(a[1:], a[:-1], out=start[1:])
    return a[start], np.cumsum(start) - 1


def old_csr(grows: np.ndarray, gcols: np.ndarray, m: int, nx: int) -> tuple[np.ndarray, ...]:
    """Problem._build_csr's pattern as it was: (indices, indptr, slot, uniq)."""
    key = grows.astype(np.int64) * max(nx, 1) + gcols
    uniq, slot = np.unique(key, return_inverse=True)
    idx_dtype = np.int32 if max(m, nx, uniq.size) < 2**31 - 1 else np.int64
    indices = (uniq % max(nx, 1)).astype(idx_dtype)
    indptr = np.searchsorted(uniq // max(nx, 1), np.arange(m + 1)).astype(idx_dtype)
    return indices, indptr, slot.ravel(), uniq


class OldLayout:
    """The layout as it was built before (per precision point): x0, names, slots."""

    def __init__(self, model: Model) -> None:
        self.model = model
        d, pps = model.dim, model.precision_points
        N = len(pps)
        #: precision point name → its position (the compile path looks names up per constraint:
        #: a list's ``index`` made compile quadratic in N)
        self.pp_index: dict[str, int] = {p: i for i, p in enumerate(pps)}
        self.x_names: list[str] = []
        x0: list[float] = []
        moving = [e for e in model.entities.values() if e.kind == "moving"]
        self.entity_index: dict[str, np.ndarray] = {}
        for e in moving:
            self.entity_index[e.name] = np.empty((N, d), dtype=np.int64)
        # unknowns point by point, entity by entity, axis by axis (paper eq 31's block order)
        n_e = len(moving)
        order = np.arange(N * n_e * d, dtype=np.int64).reshape(N, n_e, d)
        for j, e in enumerate(moving):
            self.entity_index[e.name] = order[:, j, :].copy()
        if n_e:
            # one array call for all points (a stack per precision point was a tenth of a compile
            # at 10,000 of them)
            x0.extend(np.array([[e.initial[p][:d] for e in moving] for p in pps], float).ravel().tolist())
        axes = AXIS_NAMES[:d]
        self.x_names.extend(f"{e.name}.{a}@{p}" for p in pps for e in moving for a in axes)
        self.n_q = len(x0)
        self.design_index: dict[str, int] = {}
        free = [v for v in model.design.values() if not v.fixed]
        for v in free:
            self.design_index[v.name] = len(x0)
            self.x_names.append(v.name)
            x0.append(v.value)
        self.nx = len(x0)
        self.x0 = np.array(x0)
        self.lower = np.full(self.nx, -math.inf)
        self.upper = np.full(self.nx, math.inf)
        for v in free:
            self.lower[self.design_index[v.name]] = v.lower
            self.upper[self.design_index[v.name]] = v.upper
        self.consts: list[float] = []
        self._slot_of: dict[float, int] = {}
        for v in model.design.values():
            if v.fixed:
                self.design_index[v.name] = self.const_slot(v.value, shared=False)
        for e in model.entities.values():
            if e.kind == "fixed":
                row = []
                for k, c in enumerate(e.value or []):
                    if isinstance(c, str):
                        if c not in model.design:
                            raise SpecError(f"{'vectors' if e.vector else 'points'}.{e.name}"
                                            f".fixed[{k}]", f"unknown design variable {c!r}")
                        row.append(self.design_index[c])
                    else:
                        row.append(self.const_slot(c, shared=False))
                self.entity_index[e.name] = np.repeat(np.array(row)[None, :], N, axis=0)
            elif e.kind == "prescribed":
                t = np.empty((N, d), dtype=np.int64)
                for i, p in enumerate(pps):
                    for k in range(d):
                        t[i, k] = self.const_slot(float(e.initial[p][k]), shared=False)
                self.entity_index[e.name] = t

    def const_slot(self, value: float, shared: bool = True) -> int:
        """Index in z of a constant; literals share slots, named constants get their own."""
        value = float(value)
        if shared and value in self._slot_of:
            return self._slot_of[value]
        self.consts.append(value)
        slot = self.nx + len(self.consts) - 1
        if shared:
            self._slot_of[value] = slot
        return slot

    def z_initial(self) -> np.ndarray:
        return np.concatenate([self.x0, np.array(self.consts)])


class _Builder:
    """Accumulates the forms, terms and Jacobian entries of every group (vectorised over rows)."""

    def __init__(self, nx: int, one: int, idx=np.int64) -> None:
        self.nx, self.one, self.idx = nx, one, idx  # idx: the dtype of every index kept
        self.form_cols = [np.array([one], idx)]
        self.form_vals = [np.array([1.0])]
        self.form_len = [np.array([1], idx)]
        self.nforms = 1  # form 0: the constant 1 (pads terms of fewer factors)
        self.t_form, self.t_func, self.t_coef, self.t_row = [], [], [], []
        self.e_term, self.e_k, self.e_u, self.e_col, self.e_row = [], [], [], [], []
        self.nterms = 0

    def add(self, g: GroupLayout) -> None:
        tp = g.template
        R, m = g.ixcat.shape[0], g.kind.n_eq()
        nf, T = tp.n_forms, tp.F.shape[0]
        # every row's forms: the template's entries with row r's z indices (row r's forms are
        # nforms + r·nf + 0 … nf − 1)
        idx = self.idx  # (int32 where every index fits: the lists are the build's peak memory)
        zc = np.where(tp.cols[None, :] == ONE, self.one, g.ixcat[:, np.maximum(tp.cols, 0)])
        self.form_cols.append(zc.astype(idx).ravel())
        self.form_vals.append(np.broadcast_to(tp.vals, zc.shape).ravel())
        self.form_len.append(np.tile(tp.lens.astype(idx), R))
        base = self.nforms + np.arange(R)[:, None, None] * nf
        self.nforms += R * nf
        # every row's terms
        self.t_form.append(np.where(tp.F[None] < 0, 0, base + tp.F[None]).astype(idx).reshape(R * T, MAX_DEGREE))
        self.t_func.append(np.broadcast_to(tp.func.astype(np.int8), (R, T, MAX_DEGREE)).reshape(R * T, MAX_DEGREE))
        self.t_coef.append((tp.coef[None, :] * g.weights[:, None]).ravel())
        rp = g.rowpos.reshape(R, m)
        self.t_row.append(rp[:, tp.eqs].astype(idx).ravel())
        # Jacobian entries: (term, factor k, form entry) with a column that is not the constant
        E = tp.e_term.size
        if E:
            rr = np.repeat(np.arange(R), E)
            self.e_term.append((self.nterms + rr * T + np.tile(tp.e_term, R)).astype(idx))
            self.e_k.append(np.tile(tp.e_k.astype(np.int8), R))
            self.e_u.append(np.tile(tp.e_u, R))
            self.e_col.append(g.ixcat[rr, np.tile(tp.e_col, R)].astype(idx))
            self.e_row.append(rp[rr, np.tile(tp.eqs[tp.e_term], R)].astype(idx))
        self.nterms += R * T


class OldKernelLayout:
    """FusedKernel's layout steps as they were (no evaluation: the arrays only)."""

    def __init__(self, groups: list, nx: int, nz: int, nrows: int) -> None:
        self.nx, self.nz = nx, nz
        # every index the layout holds (z columns, rows, forms, terms) in int32 when it fits
        top = max(nz + 1, nrows, 1 + sum(g.ixcat.shape[0] * (g.template.F.shape[0] + g.template.n_forms)
                                         for g in groups))
        b = _Builder(nx, one=nz, idx=np.int32 if top < INDEX_LIMIT else np.int64)
        for g in groups:
            b.add(g)
        self._layout_forms(b)
        self._layout_terms(b, nrows)
        self._layout_jacobian(b)
        self._offsets: dict[tuple[int, int], np.ndarray] = {}
        self._moving: tuple[np.ndarray, ...] | None = None

    def _layout_forms(self, b: _Builder) -> None:
        cols = np.concatenate(b.form_cols)
        vals = np.concatenate(b.form_vals)
        fid = np.repeat(np.arange(b.nforms), np.concatenate(b.form_len))
        b.form_cols = b.form_vals = b.form_len = None  # each list freed once read: the peak
        # constant parts are added after the sum (no evaluation appends a 1 to z); a form of
        # constants only gets one zero entry so that every form has entries
        const = cols == b.one
        self.form_const = np.bincount(fid[const], vals[const], minlength=b.nforms)
        cols, vals, fid = cols[~const], vals[~const], fid[~const]
        bare = np.flatnonzero(np.bincount(fid, minlength=b.nforms) == 0)
        cols = np.concatenate([cols, np.zeros(bare.size, cols.dtype)])
        vals = np.concatenate([vals, np.zeros(bare.size)])
        fid = np.concatenate([fid, bare])
        o = np.argsort(fid, kind="stable")
        self.form_cols, self.form_vals, self.form_id = cols[o], vals[o], fid[o]
        self.nforms = b.nforms

    def _layout_terms(self, b: _Builder, nrows: int) -> None:
        F = np.concatenate(b.t_form)
        fn = np.concatenate(b.t_func)
        b.t_form = b.t_func = None
        # the factors other than the identity: one value per distinct (function, form)
        special = fn > 0
        pairs = np.unique(np.stack([fn[special], F[special]], axis=1), axis=0) if special.any() \
            else np.zeros((0, 2), np.int64)
        self.special = [(f, pairs[pairs[:, 0] == f, 1]) for f in range(1, len(FUNCS)) if (pairs[:, 0] == f).any()]
        self.polynomial = not self.special
        index = {}
        at = self.nforms
        for f, src in self.special:
            for j, s in enumerate(src.tolist()):
                index[(f, s)] = at + j
            at += src.size
        if special.any():
            F = F.copy()
            F[special] = [index[(f, s)] for f, s in zip(fn[special].tolist(), F[special].tolist())]
        # only as many factor slots as some term uses (padding is form 0 = 1)
        used = int(np.flatnonzero((F > 0).any(axis=0)).max(initial=0) + 1)
        coef = np.concatenate(b.t_coef)
        trow = np.concatenate(b.t_row)
        b.t_coef = b.t_row = None
        order = np.argsort(trow, kind="stable")  # terms by residual row, each row in trace order
        self._rank = np.empty_like(order)
        self._rank[order] = np.arange(order.size)
        F, coef, trow = F[order], coef[order], trow[order]
        self.rows, self.term_row = _runs(trow)
        self.all_rows = bool(self.rows.size == nrows and np.array_equal(self.rows, np.arange(nrows)))
        self.F = [np.ascontiguousarray(F[:, k]) for k in range(used)]
        self.coef = coef
        self.nterms = b.nterms

    def _layout_jacobian(self, b: _Builder) -> None:
        nx = self.nx
        if b.e_term:
            term = self._rank[np.concatenate(b.e_term)]
            k = np.concatenate(b.e_k)
            u = np.concatenate(b.e_u)
            col = np.concatenate(b.e_col)
            row = np.concatenate(b.e_row)
            b.e_term = b.e_k = b.e_u = b.e_col = b.e_row = None
            keep = (col < nx) & (k < len(self.F))
            term, k, u, col, row = term[keep], k[keep], u[keep], col[keep], row[keep]
            key = row.astype(np.int64) * nx + col
            o = np.argsort(key, kind="stable")  # values grouped by (row, unknown) entry
            key, term, k = key[o], term[o], k[o]
            # int32 where it fits: these index arrays are most of the kernel's memory at 10,000
            # precision points (several million Jacobian values)
            idx = np.int32 if max(len(self.F) * self.nterms, key.size) < INDEX_LIMIT else np.int64
            self.e_q = (k.astype(np.int64) * self.nterms + term).astype(idx)
            self.e_u = u[o]
            #: the factor each value differentiates (its f′ multiplies the value)
            self.e_factor = None if self.polynomial else np.stack(self.F)[k, term].astype(idx)
            self.jac_key, e_entry = _runs(key)
            self.e_entry = e_entry.astype(idx)
            self._e_dense = None  # each value's position in the flattened dense J, on first use
        else:
            self.e_q = self.e_entry = self._e_dense = np.zeros(0, np.int64)
            self.e_factor = None
            self.e_u = np.zeros(0)
            self.jac_key = np.zeros(0, np.int64)
        self.jac_rows = self.jac_key // max(nx, 1)
        self.jac_cols = self.jac_key % max(nx, 1)
