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

import numpy as np

from .forms import FACTORS, FUNCS, MAX_DEGREE, fusable_terms
from .fusedlayout import GroupLayout, Template, _Builder, _runs, template, unique_inverse

__all__ = ["FusedKernel", "GroupLayout", "Template", "fusable_terms", "fuse_default", "template",
           "unique_inverse"]


def fuse_default(fuse: bool | None) -> bool:
    """Whether a problem fuses its kinds: ``fuse`` when given, else on unless the environment
    says ``NATSYNTH_FUSE=0`` (every kind on its own code, for comparison)."""
    return os.environ.get("NATSYNTH_FUSE", "1") != "0" if fuse is None else bool(fuse)


def _bincount(ids: np.ndarray, v: np.ndarray, minlength: int) -> np.ndarray:
    """np.bincount with weights ``v``, complex ones too (the homotopy evaluates Φ at complex x)."""
    if np.iscomplexobj(v):
        return np.bincount(ids, v.real, minlength=minlength) + 1j * np.bincount(ids, v.imag, minlength=minlength)
    return np.bincount(ids, v, minlength=minlength)


#: index arrays of the layout (z columns, rows, forms, terms, Jacobian values) are int32 below
#: this (the values are the same: tests/test_fused.py compares with int64 layouts bit for bit)
INDEX_LIMIT = 2**31 - 1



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
        del self._rank  # each term's place in row order: read only by the layout
        self._offsets: dict[tuple[int, int], np.ndarray] = {}
        self._moving: tuple[np.ndarray, ...] | None = None

    def _layout_forms(self, b: _Builder) -> None:
        # the constant parts are added after the sum (no evaluation appends a 1 to z); a form of
        # constants only has one zero entry so that every form has entries (Template.laid: each
        # row's forms come laid out so, in form order)
        self.form_cols = np.concatenate(b.form_cols)
        self.form_vals = np.concatenate(b.form_vals)
        self.form_id = np.concatenate(b.form_id)
        self.form_const = np.concatenate(b.form_const)
        b.form_cols = b.form_vals = b.form_id = b.form_const = None  # freed once read: the peak
        self.nforms = b.nforms

    def _layout_terms(self, b: _Builder, nrows: int) -> None:
        F = np.concatenate(b.t_form)
        # the factors other than the identity (when some template has one, ``b.special``): one
        # value per distinct (function, form)
        if b.special:
            fn = np.concatenate([np.broadcast_to(func.astype(np.int8), (R,) + func.shape).reshape(-1, MAX_DEGREE)
                                 for R, func in b.t_func])
            self.special = self._special_factors(F, fn)
        else:
            self.special = []
        b.t_form = b.t_func = None
        self.polynomial = not self.special
        used = b.used  # only as many factor slots as some term uses (padding is form 0 = 1)
        coef = np.concatenate(b.t_coef)
        trow = np.concatenate(b.t_row)
        b.t_coef = b.t_row = None
        order = np.argsort(trow, kind="stable")  # terms by residual row, each row in trace order
        self._rank = np.empty_like(order)
        self._rank[order] = np.arange(order.size)
        self.rows, self.term_row = _runs(trow[order])
        self.all_rows = bool(self.rows.size == nrows and np.array_equal(self.rows, np.arange(nrows)))
        # only the used slots, each a contiguous row of one array (the compiled kernel reads the
        # stack itself: synth.solvers.compiled.arrays)
        self.F_stack = np.empty((used, order.size), F.dtype)
        for k in range(used):
            np.take(F[:, k], order, out=self.F_stack[k])
        self.F = list(self.F_stack)
        self.coef = coef[order]
        self.nterms = b.nterms

    def _special_factors(self, F: np.ndarray, fn: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """The (function, source forms) of the factors 1/y, cos y, sin y, each numbered after the
        forms; ``F`` renumbered in place to point at them."""
        special = fn > 0
        # np.unique(rows, axis=0)'s sorted distinct pairs, without its import of numpy.ma (~10-30 ms
        # of a one-shot run); the same dtype as the stacked pairs
        pairs = np.array(sorted(set(zip(fn[special].tolist(), F[special].tolist()))),
                         np.result_type(fn, F)).reshape(-1, 2) if special.any() else np.zeros((0, 2), np.int64)
        out = [(f, pairs[pairs[:, 0] == f, 1]) for f in range(1, len(FUNCS)) if (pairs[:, 0] == f).any()]
        index = {}
        at = self.nforms
        for f, src in out:
            for j, s in enumerate(src.tolist()):
                index[(f, s)] = at + j
            at += src.size
        if special.any():
            F[special] = [index[(f, s)] for f, s in zip(fn[special].tolist(), F[special].tolist())]
        return out

    def _layout_jacobian(self, b: _Builder) -> None:
        nx = self.nx
        if b.e_term:
            term = self._rank[np.concatenate(b.e_term)]
            k = np.concatenate(b.e_k)
            u = np.concatenate(b.e_u)
            col = np.concatenate(b.e_col)  # (entries on constants were left out by the builder)
            row = np.concatenate(b.e_row)
            b.e_term = b.e_k = b.e_u = b.e_col = b.e_row = None
            keep = k < len(self.F)
            if not keep.all():
                term, k, u, col, row = term[keep], k[keep], u[keep], col[keep], row[keep]
            key = row.astype(np.int64) * nx + col
            del row, col
            o = np.argsort(key, kind="stable")  # values grouped by (row, unknown) entry
            key, term, k = key[o], term[o], k[o]
            # int32 where it fits: these index arrays are most of the kernel's memory at 10,000
            # precision points (several million Jacobian values)
            idx = np.int32 if max(len(self.F) * self.nterms, key.size) < INDEX_LIMIT else np.int64
            self.e_q = k.astype(idx) * idx(self.nterms) + term.astype(idx)
            self.e_u = u[o]
            #: the factor each value differentiates (its f′ multiplies the value)
            self.e_factor = None if self.polynomial else np.stack(self.F)[k, term].astype(idx)
            self.jac_key, self.e_entry = _runs(key, idx)
            self._e_dense = None  # each value's position in the flattened dense J, on first use
        else:
            self.e_q = self.e_entry = self._e_dense = np.zeros(0, np.int64)
            self.e_factor = None
            self.e_u = np.zeros(0)
            self.jac_key = np.zeros(0, np.int64)

    @property
    def jac_rows(self) -> np.ndarray:
        """The residual row of each Jacobian entry (``jac_key`` // nx)."""
        return self.jac_key // max(self.nx, 1)

    @property
    def jac_cols(self) -> np.ndarray:
        """The unknown of each Jacobian entry (``jac_key`` % nx)."""
        return self.jac_key % max(self.nx, 1)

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
