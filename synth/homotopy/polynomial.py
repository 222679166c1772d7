"""Polynomial export of a compiled model: the residual rows Φ(x) as exact polynomials in x.

Natural coordinates make every geometric constraint linear or quadratic, so a precision-point
synthesis is a polynomial system in x = [q¹ … qᴺ, b]. Each kind's polynomial is obtained by
running the kind's own ``compute_error`` on arrays of :class:`Poly` (numpy object arrays), so
the export cannot drift from the residual the solvers use (tests compare both at random points).
The one exception is ``angle2d``, whose residual divides by the bar length L: its polynomial is
the residual times L, ``(p − o) − L (cos ψ, sin ψ)`` (same zeros for L ≠ 0).

A square system is made from the rows by a random linear combination *per block* of rows that
touch the same precision points, keeping as many rows of each block as the Jacobian rank grows
at a reference solution; the block structure keeps the multihomogeneous start system small
(variable groups: the coordinates of each precision point, and the design variables).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from ..core.constraints import KINDS
from ..core.constraints.base import NoPolynomialForm
from ..core.problem import Problem

Monomial = tuple[tuple[int, int], ...]  # ((variable id, exponent), ...) sorted by id


class NotPolynomial(ValueError):
    """A constraint of the model has no polynomial form (e.g. ``linedet``, an angle as unknown)."""


class Poly:
    """A sparse polynomial over integer variable ids (unknowns < nx, parameters ≥ nx)."""

    __slots__ = ("terms",)

    def __init__(self, terms: dict[Monomial, complex] | None = None) -> None:
        self.terms = {m: c for m, c in (terms or {}).items() if c != 0}

    @classmethod
    def var(cls, i: int) -> Poly:
        return cls({((int(i), 1),): 1.0})

    @classmethod
    def const(cls, c: complex) -> Poly:
        return cls({(): c})

    @staticmethod
    def _lift(o: object) -> Poly:
        if isinstance(o, Poly):
            return o
        if isinstance(o, (int, float, complex, np.number)):
            return Poly.const(complex(o) if isinstance(o, complex) else float(o))
        raise NotPolynomial(f"cannot treat {type(o).__name__} as a polynomial")

    def __add__(self, o: object) -> Poly:
        o = self._lift(o)
        t = dict(self.terms)
        for m, c in o.terms.items():
            t[m] = t.get(m, 0.0) + c
        return Poly(t)

    __radd__ = __add__

    def __neg__(self) -> Poly:
        return Poly({m: -c for m, c in self.terms.items()})

    def __sub__(self, o: object) -> Poly:
        return self + (-self._lift(o))

    def __rsub__(self, o: object) -> Poly:
        return self._lift(o) + (-self)

    def __mul__(self, o: object) -> Poly:
        o = self._lift(o)
        t: dict[Monomial, complex] = {}
        for m1, c1 in self.terms.items():
            for m2, c2 in o.terms.items():
                e = dict(m1)
                for v, k in m2:
                    e[v] = e.get(v, 0) + k
                m = tuple(sorted(e.items()))
                t[m] = t.get(m, 0.0) + c1 * c2
        return Poly(t)

    __rmul__ = __mul__

    def __truediv__(self, o: object) -> Poly:
        if isinstance(o, Poly):
            if set(o.terms) - {()}:
                raise NotPolynomial("division by a non-constant polynomial")
            o = o.terms.get((), 0.0)
        return self * (1.0 / o)

    def __pow__(self, n: int) -> Poly:
        if int(n) != n or n < 0:
            raise NotPolynomial(f"power {n!r} is not a non-negative integer")
        out = Poly.const(1.0)
        for _ in range(int(n)):
            out = out * self
        return out

    def cos(self) -> Poly:
        raise NotPolynomial("cos of an unknown")

    sin = cos

    def degree(self, variables: set[int] | None = None) -> int:
        """Total degree, or the degree in ``variables`` only."""
        return max((sum(k for v, k in m if variables is None or v in variables)
                    for m in self.terms), default=0)

    def variables(self) -> set[int]:
        return {v for m in self.terms for v, _ in m}

    def evaluate(self, values: np.ndarray) -> complex:
        """Value at ``values[id]`` for every variable id (complex or real)."""
        s = 0.0
        for m, c in self.terms.items():
            p = c
            for v, k in m:
                p = p * values[v] ** k
            s = s + p
        return s

    def diff(self, v: int) -> Poly:
        """∂/∂(variable v)."""
        t: dict[Monomial, complex] = {}
        for m, c in self.terms.items():
            for j, (u, k) in enumerate(m):
                if u == v:
                    key = m[:j] + (((u, k - 1),) if k > 1 else ()) + m[j + 1:]
                    t[key] = t.get(key, 0.0) + c * k
        return Poly(t)

    def substitute(self, values: dict[int, complex]) -> Poly:
        """Replace the variables in ``values`` by numbers (parameters → constants)."""
        t: dict[Monomial, complex] = {}
        for m, c in self.terms.items():
            keep = []
            for v, k in m:
                if v in values:
                    c = c * values[v] ** k
                else:
                    keep.append((v, k))
            key = tuple(keep)
            t[key] = t.get(key, 0.0) + c
        return Poly(t)

    def __repr__(self) -> str:
        return " + ".join(f"{c:g}*" + "*".join(f"v{v}^{k}" for v, k in m) for m, c in self.terms.items()) or "0"


def _symbolic(a: np.ndarray) -> bool:
    return any(isinstance(v, Poly) for v in a.ravel())


def _rows_of(inst, z: np.ndarray) -> np.ndarray:
    # arguments made only of numbers go in as float arrays, so np.cos of a given angle works
    args = [z[ix] if _symbolic(z[ix]) else z[ix].astype(float) for ix in inst.index]
    try:
        e = inst.kind.polynomial_error(args)
    except NoPolynomialForm as err:   # the kind says it has none
        raise NotPolynomial(str(err)) from None
    except (TypeError, AttributeError) as err:   # numpy refused an object array
        raise NotPolynomial(f"{inst.kind.name}: {err}") from None
    return np.asarray(e, dtype=object).reshape(inst.n_rows * inst.kind.n_eq()) * inst.weight


@dataclass
class PolySystem:
    """The rows of Φ as polynomials, their blocks, and the square-down.

    ``rows[k]`` equals ``problem.residual(x)[k]`` (angle2d rows times L). ``blocks`` maps a block
    key (the sorted precision-point indices a row touches) to its rows; ``R`` is the
    ``(nx, m)`` square-down matrix, block by block; ``square`` the resulting ``nx`` polynomials.
    Variable ids ≥ ``nx`` are parameters (constant slots of ``z`` kept symbolic).
    """

    problem: Problem
    rows: list[Poly]
    groups: list[list[int]]
    group_names: list[str]
    blocks: dict[tuple[int, ...], list[int]]
    params: list[int] = field(default_factory=list)
    R: np.ndarray | None = None
    square: list[Poly] = field(default_factory=list)
    kept: dict[tuple[int, ...], int] = field(default_factory=dict)
    note: str = ""
    #: z slot of the factor row k was multiplied by (angle2d: L), −1 for none
    row_factor: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    #: design variables that only appear squared (lengths): the polynomials are in λ = L²
    squared: list[int] = field(default_factory=list)

    @property
    def nx(self) -> int:
        return self.problem.nx

    @property
    def names(self) -> list[str]:
        return self.problem.x_names

    def degrees(self, polys: list[Poly] | None = None) -> np.ndarray:
        """``d[i, j]``: degree of polynomial i in variable group j."""
        polys = self.square if polys is None else polys
        gs = [set(g) for g in self.groups]
        return np.array([[p.degree(g) for g in gs] for p in polys], dtype=int)

    def total_degree(self) -> int:
        """Bézout number of the square system (paths of a total-degree start system)."""
        return math.prod(max(p.degree(set(range(self.nx))), 1) for p in self.square)

    def multihomogeneous_count(self) -> int | None:
        """Multihomogeneous Bézout number for the variable groups: the coefficient of
        Πⱼ αⱼ^{nⱼ} in Πᵢ Σⱼ dᵢⱼ αⱼ (None when the count would take too long to enumerate)."""
        return mhom_bezout(self.degrees(), [len(g) for g in self.groups])

    def to_poly_x(self, x: np.ndarray) -> np.ndarray:
        """x of the model → unknowns of the polynomials (L → λ = L² for :attr:`squared`)."""
        y = np.array(x, dtype=complex)
        y[self.squared] = y[self.squared] ** 2
        return y

    def from_poly_x(self, y: np.ndarray) -> np.ndarray:
        """Unknowns of the polynomials → x of the model, L = √λ (principal root: L ≥ 0 for
        λ ≥ 0; a negative λ gives an imaginary length, a non-real solution)."""
        x = np.array(y, dtype=complex)
        x[self.squared] = np.sqrt(x[self.squared])
        return x

    def full_residual(self, x: np.ndarray) -> np.ndarray:
        """Φ(x) of the model as the solvers see it, times the row factors (so it equals
        :meth:`row_values`); complex x allowed."""
        z = self._values(x, None)
        f = np.where(self.row_factor >= 0, z[np.maximum(self.row_factor, 0)], 1.0)
        return self.problem.residual(np.asarray(x)) * f

    def square_residual(self, x: np.ndarray, params: np.ndarray | None = None) -> np.ndarray:
        """The square polynomials at polynomial unknowns ``x`` (see :meth:`to_poly_x`)."""
        vals = self._values(x, params)
        return np.array([p.evaluate(vals) for p in self.square])

    def row_values(self, x: np.ndarray, params: np.ndarray | None = None) -> np.ndarray:
        """Every row at polynomial unknowns ``x``."""
        vals = self._values(x, params)
        return np.array([p.evaluate(vals) for p in self.rows])

    def _values(self, x: np.ndarray, params: np.ndarray | None) -> np.ndarray:
        z = np.concatenate([np.asarray(x, complex), self.problem.consts.astype(complex)])
        if params is not None:
            z[self.params] = params
        return z


def mhom_bezout(d: np.ndarray, sizes: list[int], max_states: int = 2_000_000) -> int | None:
    n_states = math.prod(s + 1 for s in sizes)
    if n_states * max(len(d), 1) > max_states * 10 or d.shape[0] != sum(sizes):
        return None
    rows = [tuple(int(v) for v in r) for r in d]

    @cache
    def count(i: int, left: tuple[int, ...]) -> int:
        if i == len(rows):
            return 1
        s = 0
        for j, dj in enumerate(rows[i]):
            if dj and left[j]:
                s += dj * count(i + 1, left[:j] + (left[j] - 1,) + left[j + 1:])
        return s

    out = count(0, tuple(sizes))
    count.cache_clear()
    return out


def export(problem: Problem, params: list[int] | None = None, halve_lengths: bool = True) -> PolySystem:
    """Every residual row of ``problem`` as a :class:`Poly` (``params``: constant slots of ``z``
    to keep as symbols, for a parameter homotopy; ``halve_lengths``: design variables that only
    appear squared become λ = L², see :attr:`PolySystem.squared`)."""
    params = list(params or [])
    z = np.empty(problem.nx + problem.consts.size, dtype=object)
    z[:problem.nx] = [Poly.var(i) for i in range(problem.nx)]
    z[problem.nx:] = problem.consts
    for s in params:
        z[s] = Poly.var(s)
    rows: list[Poly] = []
    factor: list[int] = []
    for inst in problem.instances:
        if inst.kind.name not in KINDS:  # pragma: no cover - registry is the source of kinds
            raise NotPolynomial(inst.kind.name)
        for p in _rows_of(inst, z):
            rows.append(p if isinstance(p, Poly) else Poly.const(float(p)))
        n = inst.n_rows * inst.kind.n_eq()
        # rows that are the residual times an argument (angle2d's L): remember its slot
        k = inst.kind.polynomial_factor
        factor += np.repeat(inst.index[k][:, 0], inst.kind.n_eq()).tolist() if k is not None else [-1] * n
    lay = problem.layout
    pps = problem.model.precision_points
    groups: list[list[int]] = [[] for _ in pps]
    for ix in lay.entity_index.values():
        for i in range(len(pps)):
            groups[i] += [int(k) for k in ix[i] if k < lay.n_q]
    groups = [sorted(set(g)) for g in groups]
    design = list(range(lay.n_q, lay.nx))
    group_names = [f"q@{p}" for p in pps]
    if design:
        groups.append(design)
        group_names.append("design")
    nonempty = [k for k, g in enumerate(groups) if g]
    groups = [groups[k] for k in nonempty]
    group_names = [group_names[k] for k in nonempty]
    where = {v: gi for gi, g in enumerate(groups) for v in g}
    blocks: dict[tuple[int, ...], list[int]] = {}
    n_pp_groups = sum(1 for n in group_names if n != "design")
    for k, p in enumerate(rows):
        key = tuple(sorted({where[v] for v in p.variables() if v < problem.nx} & set(range(n_pp_groups))))
        blocks.setdefault(key, []).append(k)
    squared = _squared_only(rows, range(lay.n_q, lay.nx)) if halve_lengths else []
    if squared:
        rows = [_halve(p, set(squared)) for p in rows]
    return PolySystem(problem, rows, groups, group_names, blocks, params, row_factor=np.array(factor, int),
                      squared=squared)


def _squared_only(rows: list[Poly], candidates) -> list[int]:
    """Variables whose every exponent is even (a length L that enters only as L²): L and −L
    solve alike, so solving for λ = L² halves the solution count per such variable."""
    exps: dict[int, set[int]] = {}
    for p in rows:
        for m in p.terms:
            for v, k in m:
                exps.setdefault(v, set()).add(k)
    return [v for v in candidates if v in exps and all(k % 2 == 0 for k in exps[v])]


def _halve(p: Poly, vs: set[int]) -> Poly:
    return Poly({tuple((v, k // 2 if v in vs else k) for v, k in m): c for m, c in p.terms.items()})


def _rank(J: np.ndarray, rtol: float = 1e-9) -> int:
    if J.size == 0:
        return 0
    s = np.linalg.svd(J, compute_uv=False)
    return int((s > rtol * max(s[0], 1e-300)).sum())


def square_down(ps: PolySystem, x_ref: np.ndarray | None, seed: int = 0) -> PolySystem:
    """Reduce the rows to ``nx`` polynomials by a random combination within each block.

    ``x_ref`` is a solution of the full system (e.g. the project's own Gauss-Newton result): a
    block keeps as many rows as it adds to the rank of J there, blocks taken in order (design-only
    rows, then precision point by precision point). Without a reference, or when the kept rows
    do not add up to ``nx``, every row is mixed into every equation (always valid, but the
    multihomogeneous count is then no smaller than the total degree); ``note`` says which.
    """
    m, nx = len(ps.rows), ps.nx
    rng = np.random.default_rng(seed)
    keys = sorted(ps.blocks, key=lambda k: (len(k) != 0, len(k) > 1, k))
    kept: dict[tuple[int, ...], int] = {}
    if m == nx:
        kept = {k: len(ps.blocks[k]) for k in keys}
    elif x_ref is not None:
        J = ps.problem.jacobian_dense(np.asarray(x_ref, float))
        rows: list[int] = []
        r0 = 0
        for k in keys:
            r1 = _rank(J[rows + ps.blocks[k]])
            kept[k] = r1 - r0
            rows += ps.blocks[k]
            r0 = r1
        if sum(kept.values()) != nx:
            ps.note = (f"rank of J at the reference is {r0} < {nx} unknowns: rows mixed globally")
            kept = {}
    elif m > nx:
        ps.note = "no reference solution: rows mixed globally"
    if m < nx:
        raise NotPolynomial(f"{m} equations for {nx} unknowns: the solutions are not isolated")
    R = np.zeros((nx, m))
    if kept:
        r = 0
        for k in keys:
            idx = ps.blocks[k]
            n = kept[k]
            if n == len(idx):
                R[r:r + n, idx] = np.eye(n)   # nothing redundant: keep the rows exactly
            elif n:
                R[r:r + n, idx] = rng.standard_normal((n, len(idx)))
            r += n
        ps.kept = kept
    else:
        R = rng.standard_normal((nx, m))
        ps.kept = {(): nx}
    ps.R = R
    ps.square = [sum((ps.rows[j] * R[i, j] for j in np.flatnonzero(R[i])), Poly()) for i in range(nx)]
    return ps


def polynomial_system(problem: Problem, x_ref: np.ndarray | None = None, seed: int = 0,
                      params: list[int] | None = None, halve_lengths: bool = True) -> PolySystem:
    """Export and square down (see :func:`export`, :func:`square_down`)."""
    return square_down(export(problem, params, halve_lengths), x_ref, seed)
