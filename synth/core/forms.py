"""Tracing a constraint kind's residual into products of linear forms (what :mod:`synth.core.fused`
evaluates for all rows at once).

``compute_error`` is run on one row of symbolic arguments (:class:`Sym`, numpy object arrays):
each residual equation comes out as a sum of terms ``c · f₁(y₁) · f₂(y₂) ⋯`` where every ``yᵢ`` is
a linear form of the arguments (a difference ``p − q``, a lone unknown, with a constant part) and
``f`` is the identity, ``1/y``, ``cos y`` or ``sin y`` (angle2d divides by its bar length and
takes the cosine of its angle). Differences are kept as forms, never expanded, so the fused
kernel rounds as the kind does. Anything else (a norm, a comparison, a division by a sum of
products, a degree above :data:`MAX_DEGREE`) raises :class:`NotFusable` and the kind keeps its
own code. :func:`fusable_terms` also checks the trace against the kind's own residual and
analytic Jacobian on a random row.
"""

from __future__ import annotations

import math

import numpy as np

#: terms with more factors than this (e.g. a 6 × 6 determinant) stay on the kind's own code
MAX_DEGREE = 3
#: nor more product terms per equation than this
MAX_TERMS = 64
ONE = -1  # the column of the constant 1 in a traced linear form
#: the functions a factor may apply to its form: f(y) and f′(y, f(y)), as numpy functions, so
#: one table serves a traced row (floats, the build-time check) and the kernel (arrays)
FACTORS = {
    "id": (lambda y: y, lambda y, v: np.ones_like(y)),
    "inv": (lambda y: 1.0 / y, lambda y, v: -v * v),
    "cos": (np.cos, lambda y, v: -np.sin(y)),
    "sin": (np.sin, lambda y, v: np.cos(y)),
}
FUNCS = tuple(FACTORS)

FormKey = tuple[tuple[int, float], ...]
Factor = tuple[str, FormKey]
Term = tuple[float, tuple[Factor, ...]]


class NotFusable(TypeError):
    """The traced arithmetic left the products-of-linear-forms class."""


def _key(lin: dict[int, float]) -> FormKey:
    return tuple(sorted((c, v) for c, v in lin.items() if v != 0.0))


class Sym:
    """One traced equation: a linear part plus terms with factors.

    ``lin`` maps an argument column (``ONE`` for the constant) to its coefficient; ``prods``
    holds the terms that are not linear, ``(coef, ((func, form), ...))``. Only what the kinds'
    vectorised arithmetic uses is defined; anything else raises, which marks the kind as not
    fusable.
    """

    __slots__ = ("lin", "prods")

    def __init__(self, lin: dict[int, float] | None = None, prods: list[Term] | None = None) -> None:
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

    def _form(self) -> FormKey | None:
        """The whole Sym as one linear form (constant part included), or None if it has terms."""
        return None if self.prods else _key(self.lin)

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

    def terms(self) -> list[Term]:
        """Every term as (coef, factors): the linear part as one identity factor (its constant
        inside the form, so ``(p − q + c)`` is formed first, as the kind does), a lone constant
        as a term without factors."""
        out = list(self.prods)
        if any(c != ONE for c in self.lin):
            out.append((1.0, (("id", _key(self.lin)),)))
        elif self.lin.get(ONE, 0.0) != 0.0:
            out.append((self.lin[ONE], ()))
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
        for c1, f1 in self.terms():
            for c2, f2 in o.terms():
                f = f1 + f2
                if len(f) > MAX_DEGREE:
                    raise NotFusable(f"a term of degree {len(f)} > {MAX_DEGREE}")
                if not f:
                    out.lin[ONE] = out.lin.get(ONE, 0.0) + c1 * c2
                elif len(f) == 1 and f[0][0] == "id":
                    for c, v in f[0][1]:
                        out.lin[c] = out.lin.get(c, 0.0) + c1 * c2 * v
                else:
                    out.prods.append((c1 * c2, f))
        return out

    __rmul__ = __mul__

    def _apply(self, func: str) -> Sym:
        k = self.constant()
        if k is not None:
            return Sym({ONE: float(FACTORS[func][0](k))})
        form = self._form()
        if form is None:
            raise NotFusable(f"{func} of a product")
        return Sym(prods=[(1.0, ((func, form),))])

    def __truediv__(self, o: object) -> Sym:
        o = Sym.lift(o)
        k = o.constant()
        if k is not None:
            return self.scaled(1.0 / k)
        return self * o._apply("inv")

    def __rtruediv__(self, o: object) -> Sym:
        return Sym.lift(o) * self._apply("inv")

    def cos(self) -> Sym:  # np.cos of an object array calls this
        return self._apply("cos")

    def sin(self) -> Sym:
        return self._apply("sin")

    def __pow__(self, n: object) -> Sym:
        if not isinstance(n, (int, np.integer)) and not (isinstance(n, float) and n.is_integer()):
            raise NotFusable(f"a power {n!r}")
        n = int(n)
        if n < 0:
            return Sym({ONE: 1.0}) / (self ** -n)
        out = Sym({ONE: 1.0})
        for _ in range(n):
            out = out * self
        return out


def factor_value(func: str, y: float) -> tuple[float, float]:
    """f(y) and f′(y) of a factor (:data:`FACTORS`)."""
    f, df = FACTORS[func]
    v = f(y)
    return float(v), float(df(y, v))


def trace(kind, widths: list[int]) -> list[list[Term]] | None:
    """The terms of each of ``kind``'s equations on one symbolic row, or None (not fusable)."""
    cols = iter(range(sum(widths)))
    args = [np.array([[Sym({next(cols): 1.0}) for _ in range(w)]], dtype=object) for w in widths]
    try:
        with np.errstate(all="ignore"):
            e = kind.compute_error(args)
        e = np.asarray(e, dtype=object).reshape(-1)
        if e.size != kind.n_eq():
            return None
        terms = [Sym.lift(v).terms() for v in e]
    except (NotFusable, TypeError, AttributeError, ValueError, ZeroDivisionError):
        return None
    if any(len(t) > MAX_TERMS for t in terms):
        return None
    return terms


def _evaluate(terms: list[Term], a: np.ndarray) -> tuple[float, np.ndarray]:
    """Value and gradient of one traced equation at argument values ``a``."""
    val, grad = 0.0, np.zeros(a.size)
    for c, fs in terms:
        ys = [sum(v * (1.0 if col == ONE else a[col]) for col, v in f) for _, f in fs]
        fd = [factor_value(fn, y) for (fn, _), y in zip(fs, ys)]
        val += c * math.prod(v for v, _ in fd)
        for k, (_, f) in enumerate(fs):
            rest = c * math.prod(v for j, (v, _) in enumerate(fd) if j != k) * fd[k][1]
            for col, v in f:
                if col != ONE:
                    grad[col] += rest * v
    return val, grad


def _check(kind, widths: list[int], terms: list[list[Term]], seed: int = 0) -> bool:
    """Whether the traced terms reproduce the kind's residual and analytic Jacobian on a random
    row (so a kind whose arithmetic the tracer misread is never fused)."""
    # generic values without numpy.random (its import is ~35 ms of every compile's process):
    # fractional parts of multiples of the golden ratio in [0.5, 1.5), signs mixed
    W = sum(widths)
    k = np.arange(1, W + 1)
    a = (0.5 + (k * 0.6180339887498949 + 0.1 * seed) % 1.0) * np.where(k % 3 == 2, -1.0, 1.0)
    cuts = np.cumsum([0, *widths])
    args = [a[None, cuts[i]:cuts[i + 1]].copy() for i in range(len(widths))]
    try:
        with np.errstate(all="ignore"):
            e = np.asarray(kind.compute_error(args), float).reshape(-1)
            jb = kind.compute_jacobian(args)
        m = kind.n_eq()
        J = np.zeros((m, W))
        for i, blk in enumerate(jb):
            J[:, cuts[i]:cuts[i + 1]] = np.broadcast_to(np.asarray(blk, float), (1, m, widths[i]))[0]
        for eq, tt in enumerate(terms):
            val, grad = _evaluate(tt, a)
            scale = 1.0 + abs(e[eq]) + np.abs(J[eq]).max(initial=0.0)
            if abs(val - e[eq]) > 1e-12 * scale or np.abs(grad - J[eq]).max(initial=0.0) > 1e-12 * scale:
                return False
    except (ArithmeticError, ValueError, TypeError):
        return False
    return True


def fusable_terms(kind, widths: list[int]) -> list[list[Term]] | None:
    """The traced terms of ``kind`` when its rows can go through :class:`synth.core.fused.FusedKernel`
    (traced, and checked against the kind's own residual and Jacobian), else None."""
    terms = trace(kind, widths)
    return terms if terms is not None and _check(kind, widths, terms) else None
