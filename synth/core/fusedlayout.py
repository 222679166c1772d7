"""The fused kernel's layout, row by row: each kind's traced terms as a :class:`Template`
(once per process), laid out for every row of a group by :class:`_Builder` — index arrays
built in a few array calls per group, already in the order :class:`synth.core.fused.FusedKernel`
keeps them (the compile of 10,000 precision points is these arrays).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .forms import FUNCS, MAX_DEGREE, ONE, FormKey, Term, fusable_terms

#: the template column of a bare form's zero entry: z column 0 in every row (see Template.laid)
BARE = -2

__all__ = ["BARE", "GroupLayout", "Template", "template", "unique_inverse"]


def _runs(a: np.ndarray, dtype=np.int64) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(a, return_inverse=True)`` of a sorted array, in one pass (numpy's unique
    hashes or sorts again: seconds at 10,000 precision points); the inverse in ``dtype``."""
    if not a.size:
        return a.copy(), np.zeros(0, dtype)
    start = np.empty(a.size, bool)
    start[0] = True
    np.not_equal(a[1:], a[:-1], out=start[1:])
    inverse = np.cumsum(start, dtype=dtype)
    inverse -= 1
    return a[start], inverse


def unique_inverse(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(a, return_inverse=True)`` of a 1-D integer array by a stable sort: the
    Jacobian's keys come in a few sorted runs (group by group, row by row), which the stable
    sort (timsort) merges in a fraction of the quicksort ``np.unique`` uses (~0.06 → 0.02 s
    at 10,000 precision points). The same arrays: unique values and inverse are unique."""
    order = np.argsort(a, kind="stable")
    uniq, run = _runs(a[order])
    inverse = np.empty(a.size, run.dtype)
    inverse[order] = run
    return uniq, inverse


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
        # form 0: the constant 1 (pads terms of fewer factors), a bare form (see Template.laid)
        self.form_cols = [np.array([0], idx)]
        self.form_vals = [np.array([0.0])]
        self.form_id = [np.zeros(1, np.int64)]  # each entry's form
        self.form_const = [np.array([1.0])]
        self.nforms = 1
        self.t_form, self.t_func, self.t_coef, self.t_row = [], [], [], []
        #: the factor slots some term uses; whether some term has a factor other than a form
        self.used, self.special = 1, False
        self.e_term, self.e_k, self.e_u, self.e_col, self.e_row = [], [], [], [], []
        self.nterms = 0

    def add(self, g: GroupLayout) -> None:
        tp = g.template
        R, m = g.ixcat.shape[0], g.kind.n_eq()
        nf, T = tp.n_forms, tp.F.shape[0]
        # every index in ``idx`` (int32 where every index fits: the lists are the build's peak
        # memory), computed in it: the same values, half the bytes moved
        idx = self.idx
        ix = g.ixcat.astype(idx, copy=False)
        r_ = np.arange(R, dtype=idx)[:, None]
        # every row's forms: the template's entries with row r's z indices (row r's forms are
        # nforms + r·nf + 0 … nf − 1)
        cols, vals, lens, const = tp.laid
        zc = ix[:, np.maximum(cols, 0)]
        zc[:, cols == BARE] = 0
        self.form_cols.append(zc.ravel())
        self.form_vals.append(np.broadcast_to(vals, zc.shape).ravel())
        fid = np.repeat(np.arange(nf), lens)  # the template's, then offset per row
        self.form_id.append(((self.nforms + np.arange(R) * nf)[:, None] + fid[None, :]).ravel())
        self.form_const.append(np.tile(const, R))
        # every row's terms (padding: form 0)
        tf = (self.nforms + r_ * nf)[:, :, None] + tp.F.astype(idx)[None]
        tf *= (tp.F >= 0).astype(idx)  # padding → 0
        self.t_form.append(tf.reshape(R * T, MAX_DEGREE))
        self.nforms += R * nf
        if R:
            self.used = max(self.used, int(np.flatnonzero((tp.F >= 0).any(axis=0)).max(initial=0) + 1))
            self.special = self.special or bool((tp.func > 0).any())
        self.t_func.append((R, tp.func))  # (laid out only when some term has a special factor)
        self.t_coef.append((tp.coef[None, :] * g.weights[:, None]).ravel())
        rp = g.rowpos.reshape(R, m).astype(idx, copy=False)
        self.t_row.append(rp[:, tp.eqs].ravel())
        # Jacobian entries: (term, factor k, form entry) with a column that is not a constant
        # (z index ≥ nx: no Jacobian value), in (row, entry) order
        E = tp.e_term.size
        if E:
            on_x = ix < self.nx  # (R, W): which of each row's z columns are unknowns
            if (on_x == on_x[0]).all():  # the same in every row (the rule): drop entries once
                sel = on_x[0][tp.e_col]
                e_term, col = tp.e_term[sel], ix[:, tp.e_col[sel]]
                k, u = np.tile(tp.e_k[sel].astype(np.int8), R), np.tile(tp.e_u[sel], R)
                self.e_term.append((r_ * T + (self.nterms + e_term).astype(idx)).ravel())
                self.e_row.append(rp[:, tp.eqs[e_term]].ravel())
                self.e_col.append(col.ravel())
            else:  # rows that differ (name@pp references): entry by entry
                col = ix[:, tp.e_col]
                keep = (col < self.nx).ravel()
                k, u = np.tile(tp.e_k.astype(np.int8), R)[keep], np.tile(tp.e_u, R)[keep]
                self.e_term.append((r_ * T + (self.nterms + tp.e_term).astype(idx)).ravel()[keep])
                self.e_row.append(rp[:, tp.eqs[tp.e_term]].ravel()[keep])
                self.e_col.append(col.ravel()[keep])
            self.e_k.append(k)
            self.e_u.append(u)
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

    @cached_property
    def laid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The forms as the kernel keeps them (``_layout_forms``): ``(cols, vals, lens, const)``
        without the entries on the constant 1 (summed into ``const`` per form, in entry order,
        as one bincount of every row would), and one zero entry on z column 0 (``BARE``) for a
        form with no other entry, in its place — so the builder lays out every row's forms
        already in their final order."""
        fid = np.repeat(np.arange(self.n_forms), self.lens)
        one = self.cols == ONE
        const = np.bincount(fid[one], self.vals[one], minlength=self.n_forms)
        cols, vals, fid = self.cols[~one], self.vals[~one], fid[~one]
        lens = np.bincount(fid, minlength=self.n_forms)
        bare = np.flatnonzero(lens == 0)
        if bare.size:
            at = np.searchsorted(fid, bare)
            cols, vals = np.insert(cols, at, BARE), np.insert(vals, at, 0.0)
            lens[bare] = 1
        return cols, vals, lens, const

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
