"""One evaluation for every fusable constraint row: products of functions of linear forms of z.

Natural coordinates make nearly every constraint row a sum of products of differences
(``|p − q|² − L²`` is ``dx·dx + dy·dy − L·L``); angle2d adds ``1/L`` and ``cos ψ``. Each kind's
``compute_error`` is traced once, on one symbolic row (:mod:`synth.core.forms`); the structure is
then laid out for every row of every such group, and Φ and J of all of them cost a fixed handful
of numpy calls, whatever the number of kinds and instances::

    y = U z                    the linear forms (differences, lone unknowns, constants)
    v = f(y)                   the factors: y, 1/y, cos y, sin y
    t = c · Π v[F]             every term (≤ MAX_DEGREE factors, row weights in c)
    Φ = Σ_row t                one bincount
    J = Σ c · Π_{l≠k} v[F_l] · f′(y[F_k]) · U[F_k, :]   one bincount per (row, unknown)

The differences are formed before any product, as the kinds form them, so the rounding is the
kinds' own up to the order of a sum. A kind that does not trace (a norm, a determinant of high
degree) is not fused: :mod:`synth.core.problem` keeps calling it. Nothing here names a kind.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .forms import FACTORS, FUNCS, MAX_DEGREE, ONE, FormKey, Term, fusable_terms

__all__ = ["FusedKernel", "GroupLayout", "Template", "fusable_terms", "fuse_default", "template"]


def fuse_default(fuse: bool | None) -> bool:
    """Whether a problem fuses its kinds: ``fuse`` when given, else on unless the environment
    says ``NATSYNTH_FUSE=0`` (every kind on its own code, for comparison)."""
    return os.environ.get("NATSYNTH_FUSE", "1") != "0" if fuse is None else bool(fuse)


def _bincount(ids: np.ndarray, v: np.ndarray, minlength: int) -> np.ndarray:
    """np.bincount with weights ``v``, complex ones too (the homotopy evaluates Φ at complex x)."""
    if np.iscomplexobj(v):
        return np.bincount(ids, v.real, minlength=minlength) + 1j * np.bincount(ids, v.imag, minlength=minlength)
    return np.bincount(ids, v, minlength=minlength)


def _runs(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(a, return_inverse=True)`` of a sorted array, in one pass (numpy's unique
    hashes or sorts again: seconds at 10,000 precision points)."""
    if not a.size:
        return a.copy(), np.zeros(0, np.int64)
    start = np.empty(a.size, bool)
    start[0] = True
    np.not_equal(a[1:], a[:-1], out=start[1:])
    return a[start], np.cumsum(start) - 1


@dataclass
class GroupLayout:
    """What the problem hands over for one fusable group: the kind, its stacked gather (R, W),
    the argument widths, the residual position of each (row, equation), the row weights and the
    kind's traced :class:`Template`."""

    kind: object
    ixcat: np.ndarray
    widths: list[int]
    rowpos: np.ndarray  # (R * n_eq,) in (row, equation) order
    weights: np.ndarray  # (R,)
    template: Template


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


@dataclass
class Template:
    """A kind's traced terms as arrays, for one row (laid out for every row by ``_Builder``):
    its distinct forms (entries ``cols``/``vals``, ``lens`` per form), and its terms (equation
    ``eqs``, ``coef``, factor forms ``F`` (−1: padding) and functions ``func``), and the
    Jacobian entries (term, factor, column, coefficient)."""

    n_forms: int
    cols: np.ndarray
    vals: np.ndarray
    lens: np.ndarray
    eqs: np.ndarray
    coef: np.ndarray
    F: np.ndarray
    func: np.ndarray
    e_term: np.ndarray
    e_k: np.ndarray
    e_col: np.ndarray
    e_u: np.ndarray

    @classmethod
    def of(cls, terms: list[list[Term]], m: int) -> Template:
        keys: dict[FormKey, int] = {}
        for tt in terms:
            for _, fs in tt:
                for _, f in fs:
                    keys.setdefault(f, len(keys))
        forms = list(keys)
        tpl = [(eq, c, [(FUNCS.index(fn), keys[f]) for fn, f in fs])
               for eq, tt in enumerate(terms) for c, fs in tt]
        seen = {eq for eq, _, _ in tpl}
        tpl += [(eq, 0.0, []) for eq in range(m) if eq not in seen]  # an identically zero row
        T = len(tpl)
        F = np.full((T, MAX_DEGREE), -1, np.int64)
        func = np.zeros((T, MAX_DEGREE), np.int64)
        for t, (_, _, fs) in enumerate(tpl):
            for k, (fn, f) in enumerate(fs):
                F[t, k], func[t, k] = f, fn
        ent = [(t, k, col, v) for t, (_, _, fs) in enumerate(tpl) for k, (_, f) in enumerate(fs)
               for col, v in forms[f] if col != ONE]
        et, ek, ec, ev = (np.array(a) for a in zip(*ent)) if ent else \
            (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
        return cls(len(forms),
                   np.array([c for f in forms for c, _ in f], np.int64),
                   np.array([v for f in forms for _, v in f], float),
                   np.array([len(f) for f in forms], np.int64),
                   np.array([eq for eq, _, _ in tpl], np.int64), np.array([c for _, c, _ in tpl], float),
                   F, func, et.astype(np.int64), ek.astype(np.int64), ec.astype(np.int64), ev.astype(float))


#: index arrays of the layout (z columns, rows, forms, terms, Jacobian values) are int32 below
#: this (the values are the same: tests/test_fused.py compares with int64 layouts bit for bit)
INDEX_LIMIT = 2**31 - 1

_TEMPLATES: dict[tuple, Template | None] = {}


def template(kind, widths: list[int], key: str) -> Template | None:
    """The :class:`Template` of ``kind`` (None: not fusable), traced once per process for each
    ``key`` (the kind's class and parameters: what makes two kinds compute the same thing) and
    argument widths: a motion-valid synthesis compiles its problem dozens of times."""
    k = (key, tuple(widths))
    if k not in _TEMPLATES:
        terms = fusable_terms(kind, widths)
        _TEMPLATES[k] = None if terms is None else Template.of(terms, kind.n_eq())
    return _TEMPLATES[k]


class FusedKernel:
    """Φ and J of every fused row (see the module docstring). ``rows`` are the residual positions
    it writes; ``nz`` the length of ``z``; entries on constants (``z`` index ≥ ``nx``) carry no
    Jacobian value. ``polynomial``: every factor is a form itself (no 1/y, cos, sin), so
    :meth:`along` applies."""

    def __init__(self, groups: list[GroupLayout], nx: int, nz: int, nrows: int) -> None:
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

    # -- evaluation --------------------------------------------------------------------------
    # One point z (nz,): gathers and bincount, which adds in input order (left to right, as the
    # kinds' own expressions do; reduceat does not). Several points Z (T, nz): the same on Zᵀ, so
    # every gather copies contiguous rows of T values (per-element fancy indexing of a (T, E)
    # array costs several times more), summed by one bincount over (bin, point) ids: the same
    # additions in the same order, so a batch row equals the single evaluation bit for bit.
    def _sum(self, ids: np.ndarray, v: np.ndarray, n: int) -> np.ndarray:
        if v.ndim == 1:
            return _bincount(ids, v, minlength=n)
        T = v.shape[1]
        key = (id(ids), T)
        off = self._offsets.get(key)
        if off is None:
            off = (ids.astype(np.int64)[:, None] * T + np.arange(T)).ravel()  # int32 ids × T overflow
            if T > 64:  # long batches (a sweep's chunks): keep only the latest few, memory bounded
                big = [k for k in self._offsets if k[1] > 64]
                for k in big[:max(0, len(big) - 7)]:
                    del self._offsets[k]
            self._offsets[key] = off
        return _bincount(off, v.ravel(), minlength=n * T).reshape(n, T)

    def _forms(self, z: np.ndarray) -> np.ndarray:
        if z.ndim == 1:
            g = z[self.form_cols] * self.form_vals
            return _bincount(self.form_id, g, minlength=self.nforms) + self.form_const
        g = z[self.form_cols] * self.form_vals[:, None]
        return self._sum(self.form_id, g, self.nforms) + self.form_const[:, None]

    def _factors(self, y: np.ndarray, derivative: bool = False):
        """The factor values (forms, then 1/y, cos y, sin y of the forms that need them), and
        with ``derivative`` their f′ too (ones for the forms)."""
        if self.polynomial:
            return (y, None) if derivative else y
        vals, ders = [y], [np.ones_like(y)] if derivative else None
        for f, src in self.special:
            s = y[src]
            fn, dfn = FACTORS[FUNCS[f]]
            vals.append(fn(s))
            if derivative:
                ders.append(dfn(s, vals[-1]))
        v = np.concatenate(vals, axis=0)
        return (v, np.concatenate(ders, axis=0)) if derivative else v

    def residual(self, z: np.ndarray) -> np.ndarray:
        """Φ at the fused rows ``self.rows``: ``(len(rows),)`` for ``z (nz,)``, ``(T, len(rows))``
        for ``Z (T, nz)``."""
        zt = z if z.ndim == 1 else np.ascontiguousarray(z.T)
        v = self._factors(self._forms(zt))
        t = (self.coef if zt.ndim == 1 else self.coef[:, None]) * v[self.F[0]]
        for f in self.F[1:]:
            t *= v[f]
        return self._sum(self.term_row, t, self.rows.size).T

    def _values(self, zt: np.ndarray) -> np.ndarray:
        """Every Jacobian value (term, factor, form entry), in entry order, before the sum."""
        v, d = self._factors(self._forms(zt), derivative=True)
        g = [v[f] for f in self.F]
        c = self.coef if zt.ndim == 1 else self.coef[:, None]
        D = len(g)
        if D == 1:
            q = [np.broadcast_to(c, g[0].shape)]
        else:
            # q_k = c · Π_{l≠k} g_l by prefix and suffix products (2D − 3 products)
            pre = [c * g[0]]
            for k in range(1, D - 1):
                pre.append(pre[-1] * g[k])
            q = [None] * D
            q[D - 1] = pre[D - 2]
            suf = g[D - 1]
            for k in range(D - 2, 0, -1):
                q[k] = pre[k - 1] * suf
                suf = suf * g[k]
            q[0] = c * suf
        out = np.concatenate(q, axis=0)[self.e_q] * (self.e_u if zt.ndim == 1 else self.e_u[:, None])
        if d is not None:
            out *= d[self.e_factor]
        return out

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """∂Φ/∂x at the entries ``jac_key`` (row·nx + column): ``(n,)`` for ``z (nz,)``,
        ``(T, n)`` for ``Z (T, nz)``."""
        if not self.e_q.size:
            return np.zeros(z.shape[:-1] + (0,))
        if z.ndim == 1:
            return _bincount(self.e_entry, self._values(z), minlength=self.jac_key.size)
        return self._sum(self.e_entry, self._values(np.ascontiguousarray(z.T)), self.jac_key.size).T

    def jacobian_into(self, z: np.ndarray, size: int) -> np.ndarray:
        """The flattened dense J ``(size,)`` at one point (size ≥ m·nx; zeros off the fused
        entries), summed straight into place: one pass instead of summing then scattering."""
        if self._e_dense is None:  # only small problems take the dense path
            self._e_dense = self.jac_key[self.e_entry]
        return _bincount(self._e_dense, self._values(z), minlength=size)

    def along(self, z: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """Φ(x + t·Δx) of the fused rows as a polynomial in t (``polynomial`` kernels only):
        coefficients ``(D + 1, len(rows))``, lowest power first, D the most factors of a term.

        Each term c·Π (y_l + t·δy_l) is expanded in t from the forms at ``z`` and their change
        δy along ``dx`` (constants do not move): a line search then costs about two residual
        evaluations for any number of trial points.
        """
        assert self.polynomial
        y = self._forms(z)
        if self._moving is None:  # the form entries on unknowns, and the row ids of all powers
            sel = self.form_cols < self.nx
            n = self.rows.size
            self._moving = (self.form_id[sel], self.form_cols[sel], self.form_vals[sel],
                            np.concatenate([self.term_row + j * n for j in range(len(self.F) + 1)]))
        fid, cols, vals, rows = self._moving
        dy = np.bincount(fid, dx[cols] * vals, minlength=self.nforms)
        poly = [self.coef]
        for f in self.F:
            g, h = y[f], dy[f]
            nxt = [poly[0] * g]
            for j in range(1, len(poly)):
                nxt.append(poly[j] * g + poly[j - 1] * h)
            nxt.append(poly[-1] * h)
            poly = nxt
        n = self.rows.size
        return np.bincount(rows, np.concatenate(poly), minlength=len(poly) * n).reshape(len(poly), n)
