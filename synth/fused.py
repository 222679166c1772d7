"""One evaluation for every polynomial constraint row: products of linear forms of ``z``.

Natural coordinates make nearly every constraint row a sum of products of differences
(``|p − q|² − L²`` is ``dx·dx + dy·dy − L·L``). Each kind's ``compute_error`` is run once, on
one symbolic row, to learn that structure; the structure is then laid out for every row of every
such group, and Φ and J of all of them cost a fixed handful of numpy calls, whatever the number
of kinds and instances:

    y = U z            the linear forms (differences, lone unknowns, the constant 1)
    t = c · Π y[F]     every product term (≤ ``MAX_DEGREE`` factors, weights in c)
    Φ = Σ_row t        (one ``reduceat``)
    J = Σ c · Π_{l≠k} y[F_l] · U[F_k, :]   (one ``reduceat`` per unique (row, unknown))

The differences are formed before any product, as the kinds form them, so the rounding is the
kinds' own (no expansion of ``(p − q)²`` into ``p² − 2pq + q²``). A kind whose residual is not
such a polynomial (a division by an unknown, a cosine, a determinant of high degree) is simply
not fused: :mod:`synth.problem` keeps calling it. Nothing here names a kind: a new kind is fused
when its arithmetic allows, checked at build time against its own ``compute_error`` and
``compute_jacobian`` on a random row (a mismatch leaves the group unfused).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: terms with more factors than this (e.g. a 6 × 6 determinant) stay on the kind's own code
MAX_DEGREE = 3
#: nor more product terms per equation than this
MAX_TERMS = 64
ONE = -1  # the column of the constant 1 in a traced linear form


def _bincount(ids: np.ndarray, v: np.ndarray, minlength: int) -> np.ndarray:
    """np.bincount with weights ``v``, complex ones too (the homotopy evaluates Φ at complex x)."""
    if np.iscomplexobj(v):
        return np.bincount(ids, v.real, minlength=minlength) + 1j * np.bincount(ids, v.imag, minlength=minlength)
    return np.bincount(ids, v, minlength=minlength)


class NotFusable(TypeError):
    """The traced arithmetic left the products-of-linear-forms class."""


FormKey = tuple[tuple[int, float], ...]


def _key(lin: dict[int, float]) -> FormKey:
    return tuple(sorted((c, v) for c, v in lin.items() if v != 0.0))


class Sym:
    """A polynomial of one symbolic row: a linear part plus product terms of linear forms.

    ``lin`` maps an argument column (``ONE`` for the constant) to its coefficient; ``prods``
    holds ``(coef, (form, form, ...))`` with two or more factors, each form a :data:`FormKey`.
    Only what the kinds' vectorised arithmetic uses is defined; anything else raises, which
    marks the kind as not fusable.
    """

    __slots__ = ("lin", "prods")
    __array_priority__ = 100

    def __init__(self, lin: dict[int, float] | None = None, prods: list | None = None) -> None:
        self.lin = lin or {}
        self.prods = prods or []

    @staticmethod
    def lift(o: object) -> Sym:
        if isinstance(o, Sym):
            return o
        if isinstance(o, (bool, np.bool_)):
            raise NotFusable("a comparison")
        if isinstance(o, (int, float, np.integer, np.floating)):
            return Sym({ONE: float(o)})
        raise NotFusable(f"cannot trace {type(o).__name__}")

    def constant(self) -> float | None:
        if self.prods or any(c != ONE for c in self.lin):
            return None
        return self.lin.get(ONE, 0.0)

    def scaled(self, s: float) -> Sym:
        return Sym({c: v * s for c, v in self.lin.items()}, [(k * s, f) for k, f in self.prods])

    def __add__(self, o: object) -> Sym:
        o = Sym.lift(o)
        lin = dict(self.lin)
        for c, v in o.lin.items():
            lin[c] = lin.get(c, 0.0) + v
        return Sym(lin, self.prods + o.prods)

    __radd__ = __add__

    def __neg__(self) -> Sym:
        return self.scaled(-1.0)

    def __pos__(self) -> Sym:
        return self

    def __sub__(self, o: object) -> Sym:
        return self + (-Sym.lift(o))

    def __rsub__(self, o: object) -> Sym:
        return Sym.lift(o) + (-self)

    def _terms(self) -> list[tuple[float, tuple[FormKey, ...]]]:
        """Every term as (coef, factors): the linear part (less its constant) as one factor."""
        out = list(self.prods)
        key = _key({c: v for c, v in self.lin.items() if c != ONE})
        if key:
            out.append((1.0, (key,)))
        const = self.lin.get(ONE, 0.0)
        if const != 0.0:
            out.append((const, ()))
        return out

    def __mul__(self, o: object) -> Sym:
        o = Sym.lift(o)
        k = o.constant()
        if k is not None:
            return self.scaled(k)
        k = self.constant()
        if k is not None:
            return o.scaled(k)
        out = Sym()
        for c1, f1 in self._terms():
            for c2, f2 in o._terms():
                f = f1 + f2
                if len(f) > MAX_DEGREE:
                    raise NotFusable(f"a term of degree {len(f)} > {MAX_DEGREE}")
                if len(f) == 0:
                    out.lin[ONE] = out.lin.get(ONE, 0.0) + c1 * c2
                elif len(f) == 1:
                    for c, v in f[0]:
                        out.lin[c] = out.lin.get(c, 0.0) + c1 * c2 * v
                else:
                    out.prods.append((c1 * c2, f))
        return out

    __rmul__ = __mul__

    def __truediv__(self, o: object) -> Sym:
        k = Sym.lift(o).constant()
        if k is None:
            raise NotFusable("a division by an unknown")
        return self.scaled(1.0 / k)

    def __rtruediv__(self, o: object) -> Sym:
        raise NotFusable("a division by an unknown")

    def __pow__(self, n: object) -> Sym:
        if not isinstance(n, (int, np.integer)) and not (isinstance(n, float) and n.is_integer()):
            raise NotFusable(f"a power {n!r}")
        n = int(n)
        if n < 0:
            raise NotFusable("a negative power")
        out = Sym({ONE: 1.0})
        for _ in range(n):
            out = out * self
        return out

    def value(self, a: np.ndarray) -> float:
        """The polynomial at argument values ``a`` (one row), for the build-time check."""
        def form(f: FormKey) -> float:
            return sum(v * (1.0 if c == ONE else a[c]) for c, v in f)
        s = sum(v * (1.0 if c == ONE else a[c]) for c, v in self.lin.items())
        for k, fs in self.prods:
            s += k * float(np.prod([form(f) for f in fs]))
        return float(s)


def trace(kind, widths: list[int]) -> list[list[tuple[float, tuple[FormKey, ...]]]] | None:
    """The terms of each of ``kind``'s equations on one symbolic row, or None (not fusable)."""
    cols = iter(range(sum(widths)))
    args = [np.array([[Sym({next(cols): 1.0}) for _ in range(w)]], dtype=object) for w in widths]
    try:
        with np.errstate(all="ignore"):
            e = kind.compute_error(args)
        e = np.asarray(e, dtype=object).reshape(-1)
        if e.size != kind.n_eq():
            return None
        terms = [Sym.lift(v)._terms() for v in e]
    except (NotFusable, TypeError, AttributeError, ValueError, ZeroDivisionError):
        return None
    if any(len(t) > MAX_TERMS for t in terms):
        return None
    return terms


def _check(kind, widths: list[int], terms, seed: int = 0) -> bool:
    """Whether the traced terms reproduce the kind's residual and analytic Jacobian on a random
    row (so a kind whose arithmetic the tracer misread is never fused)."""
    rng = np.random.default_rng(seed)
    W = sum(widths)
    a = rng.uniform(0.5, 1.5, W) * rng.choice([-1.0, 1.0], W)
    cuts = np.cumsum([0, *widths])
    args = [a[None, cuts[i]:cuts[i + 1]].copy() for i in range(len(widths))]
    try:
        with np.errstate(all="ignore"):
            e = np.asarray(kind.compute_error(args), float).reshape(-1)
            jb = kind.compute_jacobian(args)
    except Exception:
        return False
    m = kind.n_eq()
    J = np.zeros((m, W))
    for i, blk in enumerate(jb):
        J[:, cuts[i]:cuts[i + 1]] = np.broadcast_to(np.asarray(blk, float), (1, m, widths[i]))[0]
    for eq, tt in enumerate(terms):
        val, grad = 0.0, np.zeros(W)
        for c, fs in tt:
            vals = [sum(v * (1.0 if col == ONE else a[col]) for col, v in f) for f in fs]
            val += c * float(np.prod(vals))
            for k, f in enumerate(fs):
                rest = c * float(np.prod(vals[:k] + vals[k + 1:]))
                for col, v in f:
                    if col != ONE:
                        grad[col] += rest * v
        scale = 1.0 + abs(e[eq]) + np.abs(J[eq]).max(initial=0.0)
        if abs(val - e[eq]) > 1e-12 * scale or np.abs(grad - J[eq]).max(initial=0.0) > 1e-12 * scale:
            return False
    return True


@dataclass
class GroupLayout:
    """What the problem hands over for one fusable group: the kind, its stacked gather (R, W),
    the argument widths, the residual position of each (row, equation) and the row weights."""

    kind: object
    ixcat: np.ndarray
    widths: list[int]
    rowpos: np.ndarray  # (R * n_eq,) in (row, equation) order
    weights: np.ndarray  # (R,)
    terms: list  # from :func:`fusable_terms`


class FusedKernel:
    """Φ and J of every fused row (see the module docstring). ``rows`` are the residual positions
    it writes; ``nz`` the length of ``z``; entries on constants (``z`` index ≥ ``nx``) carry no
    Jacobian value."""

    def __init__(self, groups: list[GroupLayout], nx: int, nz: int, nrows: int) -> None:
        self.nx, self.nz = nx, nz
        one = nz  # z_ext = [z, 1]
        form_cols, form_vals, form_len = [np.array([one])], [np.array([1.0])], [np.array([1])]
        nforms = 1  # form 0: the constant 1 (pads terms of lower degree)
        t_forms, t_coef, t_row = [], [], []
        e_term, e_k, e_u, e_col, e_row = [], [], [], [], []
        nterms = 0
        for g in groups:
            terms = g.terms
            R, m = g.ixcat.shape[0], g.kind.n_eq()
            keys: dict[FormKey, int] = {}
            for tt in terms:
                for _, fs in tt:
                    for f in fs:
                        keys.setdefault(f, len(keys))
            nf = len(keys)
            # the forms of every row: template entries repeated with row r's z indices
            tcols = [np.array([c for c, _ in f]) for f in keys]
            tvals = [np.array([v for _, v in f]) for f in keys]
            flen = np.array([len(c) for c in tcols])
            cols_t = np.concatenate(tcols)  # template columns, form by form
            vals_t = np.concatenate(tvals)
            # (R, entries): row-major, so row r's forms are nforms + r*nf + (0..nf-1)
            zc = np.where(cols_t[None, :] == ONE, one, g.ixcat[:, np.maximum(cols_t, 0)])
            form_cols.append(zc.ravel())
            form_vals.append(np.broadcast_to(vals_t, zc.shape).ravel())
            form_len.append(np.tile(flen, R))
            base_f = nforms + np.arange(R)[:, None] * nf  # (R, 1)
            nforms += R * nf
            # the terms of every row
            tpl = [(eq, c, [keys[f] for f in fs]) for eq, tt in enumerate(terms) for c, fs in tt]
            per_eq = {eq for eq, _, _ in tpl}
            tpl += [(eq, 0.0, []) for eq in range(m) if eq not in per_eq]  # an identically zero row
            T = len(tpl)
            F = np.zeros((T, MAX_DEGREE), np.int64) - 1
            for t, (_, _, fs) in enumerate(tpl):
                F[t, :len(fs)] = fs
            Frows = np.where(F[None, :, :] < 0, 0, base_f[:, :, None] + F[None, :, :])  # (R, T, D)
            t_forms.append(Frows.reshape(R * T, MAX_DEGREE))
            coef = np.array([c for _, c, _ in tpl])
            t_coef.append((coef[None, :] * g.weights[:, None]).ravel())
            eqs = np.array([eq for eq, _, _ in tpl])
            rp = g.rowpos.reshape(R, m)
            t_row.append(rp[:, eqs].ravel())
            # Jacobian entries: (term, factor k, form entry) with a column that is not ONE
            forms = list(keys)
            ent = [(t, k, col, v) for t, (_, _, fs) in enumerate(tpl) for k, f in enumerate(fs)
                   for col, v in forms[f] if col != ONE]
            if ent:
                et, ek, ec, ev = (np.array(a) for a in zip(*ent))
                E = len(ent)
                rr = np.repeat(np.arange(R), E)
                e_term.append(nterms + (rr * T + np.tile(et, R)))
                e_k.append(np.tile(ek, R))
                e_u.append(np.tile(ev, R))
                e_col.append(g.ixcat[rr, np.tile(ec, R)])
                e_row.append(rp[rr, np.tile(eqs[et], R)])
            nterms += R * T
        cols = np.concatenate(form_cols)
        vals = np.concatenate(form_vals)
        fid = np.repeat(np.arange(nforms), np.concatenate(form_len))
        # the constant parts of the forms (form 0 is the constant 1) are added after the sum, so
        # no evaluation has to append a 1 to z
        const = cols == one
        self.form_const = _bincount(fid[const], vals[const], minlength=nforms)
        cols, vals, fid = cols[~const], vals[~const], fid[~const]
        # a form of constants only gets one zero entry, so every form has a segment (reduceat)
        bare = np.setdiff1d(np.arange(nforms), fid)
        cols = np.concatenate([cols, np.zeros(bare.size, cols.dtype)])
        vals = np.concatenate([vals, np.zeros(bare.size)])
        fid = np.concatenate([fid, bare])
        o = np.argsort(fid, kind="stable")
        self.form_cols, self.form_vals, self.form_id = cols[o], vals[o], fid[o]
        self.form_start = np.searchsorted(self.form_id, np.arange(nforms))
        self.nforms = nforms
        F = np.concatenate(t_forms)
        # only as many factors as the fused kinds have (padding factors are form 0 = 1)
        used = int(max(1, (F > 0).any(axis=0).nonzero()[0].max(initial=0) + 1)) if F.size else 1
        coef = np.concatenate(t_coef)
        trow = np.concatenate(t_row)
        # terms ordered by residual row (a stable sort keeps each row's terms in trace order)
        order = np.argsort(trow, kind="stable")
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        F, coef, trow = F[order], coef[order], trow[order]
        self.rows, self.term_start, self.term_row = np.unique(trow, return_index=True, return_inverse=True)
        self.term_row = self.term_row.ravel()
        self.all_rows = bool(self.rows.size == nrows and np.array_equal(self.rows, np.arange(nrows)))
        self.F = [np.ascontiguousarray(F[:, k]) for k in range(used)]
        self.coef = coef
        self.nterms = nterms
        if e_term:
            term = rank[np.concatenate(e_term)]
            k = np.concatenate(e_k)
            u = np.concatenate(e_u)
            col = np.concatenate(e_col)
            row = np.concatenate(e_row)
            keep = col < nx
            term, k, u, col, row = term[keep], k[keep], u[keep], col[keep], row[keep]
            key = row.astype(np.int64) * nx + col
            o = np.argsort(key, kind="stable")  # values grouped by (row, unknown) entry
            key = key[o]
            self.e_q = (k[o] * nterms + term[o]).astype(np.int64)
            self.e_u = u[o]
            #: the unique (row, unknown) entries as row·nx + column, and each value's entry
            self.jac_key, self.e_start, self.e_entry = np.unique(key, return_index=True, return_inverse=True)
            self.e_entry = self.e_entry.ravel()
            self.e_dense = key  # each value's position in the flattened dense (m, nx) J
        else:
            self.e_q = np.zeros(0, np.int64)
            self.e_u = np.zeros(0)
            self.jac_key = np.zeros(0, np.int64)
            self.e_entry = np.zeros(0, np.int64)
            self.e_start = np.zeros(0, np.int64)
            self.e_dense = np.zeros(0, np.int64)
        self._offsets: dict[tuple[int, int], np.ndarray] = {}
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
            off = (ids[:, None] * T + np.arange(T)).ravel()
            if T <= 64:  # line searches and small batches: reuse; long sweeps: recompute
                self._offsets[key] = off
        return _bincount(off, v.ravel(), minlength=n * T).reshape(n, T)

    def _forms(self, z: np.ndarray) -> np.ndarray:
        if z.ndim == 1:
            g = z[self.form_cols] * self.form_vals
            return _bincount(self.form_id, g, minlength=self.nforms) + self.form_const
        g = z[self.form_cols] * self.form_vals[:, None]
        return self._sum(self.form_id, g, self.nforms) + self.form_const[:, None]

    def _terms(self, z: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        y = self._forms(z)
        return [y[f] for f in self.F], (self.coef if z.ndim == 1 else self.coef[:, None])

    def residual(self, z: np.ndarray) -> np.ndarray:
        """Φ at the fused rows ``self.rows``: ``(len(rows),)`` for ``z (nz,)``, ``(T, len(rows))``
        for ``Z (T, nz)``."""
        zt = z if z.ndim == 1 else np.ascontiguousarray(z.T)
        g, c = self._terms(zt)
        t = c * g[0]
        for f in g[1:]:
            t *= f
        return self._sum(self.term_row, t, self.rows.size).T

    def _values(self, zt: np.ndarray) -> np.ndarray:
        """Every Jacobian value (term, factor, form entry), in entry order, before the sum."""
        g, c = self._terms(zt)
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
        Q = np.concatenate(q, axis=0)
        return Q[self.e_q] * (self.e_u if zt.ndim == 1 else self.e_u[:, None])

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """∂Φ/∂x at the entries ``jac_key`` (row·nx + column): ``(n,)`` for ``z (nz,)``,
        ``(T, n)`` for ``Z (T, nz)``."""
        if not self.e_q.size:
            return np.zeros(z.shape[:-1] + (0,))
        if z.ndim == 1:
            return _bincount(self.e_entry, self._values(z), minlength=self.jac_key.size)
        return self._sum(self.e_entry, self._values(np.ascontiguousarray(z.T)), self.jac_key.size).T

    def along(self, z: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """Φ(x + t·Δx) of the fused rows as a polynomial in t: coefficients ``(D + 1, len(rows))``
        (lowest power first), D the largest number of factors of a term.

        Each term c·Π (y_l + t·δy_l) is expanded in t from the forms at ``z`` and their change
        δy along ``dx`` (the unknowns' part of z; constants do not move): a line search then costs
        about two residual evaluations for any number of trial points.
        """
        y = self._forms(z)
        n = self.nx
        sel = self.form_cols < n
        dy = _bincount(self.form_id[sel], dx[self.form_cols[sel]] * self.form_vals[sel],
                         minlength=self.nforms)
        poly = [self.coef.copy()]
        for f in self.F:
            g, h = y[f], dy[f]
            nxt = [poly[0] * g]
            for j in range(1, len(poly)):
                nxt.append(poly[j] * g + poly[j - 1] * h)
            nxt.append(poly[-1] * h)
            poly = nxt
        return np.stack([_bincount(self.term_row, p, minlength=self.rows.size) for p in poly])

    def jacobian_into(self, z: np.ndarray, size: int) -> np.ndarray:
        """The flattened dense J ``(size,)`` at one point (size ≥ m·nx; zeros off the fused
        entries), summed straight into place: one pass instead of summing then scattering."""
        return _bincount(self.e_dense, self._values(z), minlength=size)


def fusable_terms(kind, widths: list[int]) -> list | None:
    """The traced terms of ``kind`` when its rows can go through :class:`FusedKernel` (traced,
    and checked against the kind's own residual and Jacobian), else None."""
    terms = trace(kind, widths)
    return terms if terms is not None and _check(kind, widths, terms) else None
