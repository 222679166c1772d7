"""Mechanism model in natural coordinates: entities, design variables and constraints.

A :class:`Model` is a description; :meth:`synth.core.problem.Problem.from_model` lays out the unknowns and returns a
:class:`synth.core.problem.Problem` whose residual and Jacobian the solvers use.
"""

from __future__ import annotations

import math
import numbers
import unicodedata
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .arguments import _what, flag, mapping, sequence, text
from .arguments import coords as _coords
from .arguments import coords_rows as _coords_rows
from .arguments import finite as _finite
from .constraints import KINDS
from .constraints.base import Instance
from .errors import SpecError

AXES = {"x": 0, "y": 1, "z": 2}
ENTITY_KINDS = ("moving", "fixed", "prescribed")
#: Longest name (point, vector, design variable, precision point, label, body, mechanism): names
#: go into MJCF attributes, CSV headers, plot titles and error lines.
MAX_NAME = 200
#: Most precision points in one model (each is a full copy of the moving coordinates).
MAX_PRECISION_POINTS = 100_000



def check_name(name: Any, where: str, what: str = "name") -> str:
    """A name is non-empty printable text of at most :data:`MAX_NAME` characters: no control
    characters (NUL, BEL, newline, ...), which would break the MJCF, CSV headers and error lines.
    Other text (``-->``, ``<``, spaces, any script) is allowed; writers escape it."""
    if not isinstance(name, str) or not name:
        raise SpecError(where, f"expected a non-empty {what}, got {name!r}")
    if len(name) > MAX_NAME:
        raise SpecError(where, f"{what} is {len(name)} characters long; at most {MAX_NAME}")
    for c in name:
        if unicodedata.category(c) in ("Cc", "Cs", "Zl", "Zp"):
            raise SpecError(where, f"{what} {name!r} contains the control character U+{ord(c):04X}")
    return name


@dataclass
class Entity:
    """A point or a unit vector.

    ``kind`` is ``moving`` (unknown at each precision point; ``initial`` per precision point),
    ``fixed`` (``value``: one coordinate list, entries float or design-variable name) or
    ``prescribed`` (``initial``: known coordinates per precision point).
    """

    name: str
    vector: bool
    kind: str
    value: list[float | str] | None = None
    initial: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class DesignVariable:
    """A design variable b_k (length m, angle rad, dot-product constant m², coefficient −)."""

    name: str
    value: float
    lower: float = -math.inf
    upper: float = math.inf
    fixed: bool = False


@dataclass
class ConstraintDecl:
    kind: str
    fields: dict[str, Any]
    weight: float = 1.0
    label: str = ""
    at: list[str] | None = None
    #: a functional target is met within this (deg for angles, the length unit otherwise)
    tolerance: float | None = None


class Model:
    """A mechanism to synthesise: ``dim`` 2 or 3, named precision points."""

    def __init__(self, dim: int, precision_points: list[str], name: str = "mechanism") -> None:
        if isinstance(dim, (bool, np.bool_)) or not isinstance(dim, numbers.Integral) or dim not in (2, 3):
            raise SpecError("mechanism.dim", f"must be 2 or 3, got {dim!r}")
        dim = int(dim)
        precision_points = sequence(precision_points, "mechanism.precision_points", "precision point names")
        # the mechanism name is only a label of outputs, each of which escapes it; the spec loader
        # restricts it (synth.spec.load), and derived models (analysis, assembly) carry it on unchecked
        if not isinstance(name, str):
            raise SpecError("mechanism.name", f"expected a string, got {name!r}")
        if len(precision_points) > MAX_PRECISION_POINTS:
            raise SpecError("mechanism.precision_points", f"{len(precision_points)} precision points; "
                            f"at most {MAX_PRECISION_POINTS}")
        pps = [str(p) for p in precision_points]
        if not pps:
            raise SpecError("mechanism.precision_points", "needs at least one precision point")
        joined = "".join(pps)
        # all names at once when none can be wrong (printable text excludes every control
        # category check_name refuses); otherwise name by name, the first wrong one named
        if not (joined.isprintable() and "@" not in joined and 0 < min(map(len, pps))
                and max(map(len, pps)) <= MAX_NAME):
            for p in pps:
                check_name(p, "mechanism.precision_points", "precision point name")
                if "@" in p:
                    raise SpecError("mechanism.precision_points", f"bad name {p!r} (no '@')")
        if len(set(pps)) != len(pps):
            raise SpecError("mechanism.precision_points", "precision point names repeat")
        self.dim = dim
        self.name = name
        self.precision_points = pps
        #: membership tests of precision point names (a list scan per key made the build quadratic)
        self._pp_set = frozenset(pps)
        self.entities: dict[str, Entity] = {}
        self.design: dict[str, DesignVariable] = {}
        self.constraints: list[ConstraintDecl] = []
        #: Export / validation metadata (bodies, drive, outputs, wheel); synth does not read it.
        self.meta: dict[str, Any] = {}

    # -- building -------------------------------------------------------------------------
    def _check_new(self, name: str, where: str) -> None:
        check_name(name, where)
        if "@" in name:
            raise SpecError(where, f"bad name {name!r} (no '@': it is reserved for name@pp)")
        if name in self.entities or name in self.design:
            raise SpecError(where, f"name {name!r} is already used")

    def _entity(self, name, vector, fixed, initial, prescribed, where) -> Entity:
        self._check_new(name, where)
        given = [k for k, v in (("fixed", fixed), ("initial", initial),
                                ("prescribed", prescribed)) if v is not None]
        if len(given) != 1:
            raise SpecError(where, "give exactly one of 'fixed', 'initial' (moving) or "
                            f"'prescribed'; got {given or 'none'}")
        if fixed is not None:
            fixed = sequence(fixed, f"{where}.fixed", f"{self.dim} numbers or design variable names")
            if len(fixed) != self.dim:
                raise SpecError(f"{where}.fixed", f"expected {self.dim} coordinates, got {fixed!r}")
            vals: list[float | str] = []
            for i, v in enumerate(fixed):
                if isinstance(v, str):
                    vals.append(v)  # a design variable, resolved at compile time
                else:
                    vals.append(_finite(v, f"{where}.fixed[{i}]"))
            e = Entity(name, vector, "fixed", value=vals)
        else:
            kind = "moving" if initial is not None else "prescribed"
            data = initial if initial is not None else prescribed
            fname = f"{where}.{'initial' if initial is not None else 'prescribed'}"
            per_pp: dict[str, np.ndarray] = {}
            if isinstance(data, dict):
                pps = self.precision_points
                if data.keys() != self._pp_set:  # (the common case: exactly the names, checked at once)
                    for k in data:
                        if str(k) not in self._pp_set:
                            raise SpecError(f"{fname}.{k}", f"unknown precision point {k!r}")
                    for p in pps:
                        if p not in data:
                            raise SpecError(fname, f"missing precision point {p!r}")
                table = _coords_rows(list(map(data.__getitem__, pps)), self.dim)
                if table is not None:  # every row plain: one array, a row (view) per point
                    per_pp = dict(zip(pps, table))
                else:  # row by row, the first wrong entry named
                    per_pp = {p: _coords(data[p], self.dim, f"{fname}.{p}") for p in pps}
            else:
                c = _coords(data, self.dim, fname)
                per_pp = {p: c.copy() for p in self.precision_points}
            e = Entity(name, vector, kind, initial=per_pp)
        self.entities[name] = e
        return e

    def point(self, name: str, *, fixed=None, initial=None, prescribed=None,
              where: str | None = None) -> Entity:
        """Add a point: ``fixed=[x, y(, z)]`` (entries may name design variables),
        ``initial=`` coordinates (moving; one list or ``{pp: list}``) or ``prescribed={pp: list}``."""
        return self._entity(name, False, fixed, initial, prescribed, where or f"points.{name}")

    def vector(self, name: str, *, fixed=None, initial=None, prescribed=None,
               where: str | None = None) -> Entity:
        """Add a unit vector (same forms as :meth:`point`; add a ``unit`` constraint for moving ones)."""
        return self._entity(name, True, fixed, initial, prescribed, where or f"vectors.{name}")

    def design_variable(self, name: str, value: float, *, lower: float | None = None,
                        upper: float | None = None, fixed: bool = False,
                        where: str | None = None) -> DesignVariable:
        """Add a design variable with its initial value, optional bounds and hold flag."""
        where = where or f"design.{name}"
        self._check_new(name, where)
        v = _finite(value, f"{where}.value")
        lo = -math.inf if lower is None else _finite(lower, f"{where}.lower")
        hi = math.inf if upper is None else _finite(upper, f"{where}.upper")
        if lo > hi:
            raise SpecError(f"{where}.lower", f"lower bound {lo} exceeds upper bound {hi}")
        fixed = flag(fixed, f"{where}.fixed")
        if not (lo <= v <= hi):  # a held value outside its bounds is as wrong as a start there
            raise SpecError(f"{where}.value", f"{'held' if fixed else 'initial'} value {v} lies "
                            f"outside [{lo}, {hi}]")
        dv = DesignVariable(name, v, lo, hi, fixed)
        self.design[name] = dv
        return dv

    def add(self, kind: str, *, weight: float = 1.0, label: str = "",
            at: list[str] | None = None, tolerance: float | None = None,
            **fields: Any) -> ConstraintDecl:
        """Add a constraint of a registered kind (see :data:`synth.core.constraints.KINDS`).

        ``tolerance``: how far a target may miss and still be met, in the target's own unit
        (degrees for angle / angle2d, the length unit for position and distance; see
        :mod:`synth.solvers.outcome`). Without it a target must hold to the hard tolerance.
        """
        where = f"constraint[{len(self.constraints)}]"
        text(kind, f"{where}.kind")
        text(label, f"{where}.label")
        if kind not in KINDS:
            raise SpecError(f"{where}.kind", f"unknown kind {kind!r}; known: {', '.join(KINDS)}")
        KINDS[kind].check_fields(fields, where)
        w = _finite(weight, f"{where}.weight")
        if w <= 0:
            raise SpecError(f"{where}.weight", f"must be positive, got {weight!r}")
        if at is not None:
            at = sequence(at, f"{where}.at", "precision points")
            if not at:
                raise SpecError(f"{where}.at", "expected a non-empty list of precision points")
            at = [str(a) for a in at]
            for a in at:
                if a not in self._pp_set:
                    raise SpecError(f"{where}.at", f"unknown precision point {a!r}")
        if tolerance is not None:
            tolerance = _finite(tolerance, f"{where}.tolerance")
            if tolerance <= 0:
                raise SpecError(f"{where}.tolerance", f"must be positive, got {tolerance!r}")
        # an array of names or numbers is the list it holds (the kinds read lists)
        fields = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in fields.items()}
        decl = ConstraintDecl(kind, fields, w, label or f"{kind}[{len(self.constraints)}]", at,
                              tolerance)
        self.constraints.append(decl)
        return decl

    # -- derived models ---------------------------------------------------------------------
    def with_design(self, values: dict[str, float]) -> Model:
        """A copy with design variables set to ``values`` (others unchanged)."""
        mapping(values, "design", "design variable names to numbers")
        m = self.copy()
        for k, v in values.items():
            if k in m.design:
                m.design[k].value = _finite(v, f"design.{k}.value")
        return m

    def copy(self) -> Model:
        """An independent copy (what ``copy.deepcopy`` gives, without its memo and reduce
        protocol: the motion strategy copies models a dozen times per synthesis, and the generic
        deep copy was 7 % of it)."""
        return _clone(self)

def model_arg(value: Any, fieldname: str, compiled: tuple[type, ...] = ()) -> Any:
    """A :class:`Model` (or one of the ``compiled`` types); a path or a dict is
    refused with the way to make one."""
    if isinstance(value, (Model, *compiled)):
        return value
    hint = " (load a spec file with natsynth.synth.load_spec)" if isinstance(value, (str, Mapping)) \
        or hasattr(value, "__fspath__") else ""
    raise SpecError(fieldname, f"expected a natsynth.synth.Model, got {_what(value)}{hint}")


def _walk_strings(v: Any):
    if isinstance(v, str):
        yield v
    elif isinstance(v, list):
        for x in v:
            yield from _walk_strings(x)


def _has_at(fields: dict[str, Any]) -> bool:
    return any("@" in s for v in fields.values() for s in _walk_strings(v))


def _at_pps(fields: dict[str, Any]) -> set[str]:
    return {s.partition("@")[2] for v in fields.values() for s in _walk_strings(v) if "@" in s}


__all__ = ["Model", "Entity", "DesignVariable", "ConstraintDecl", "Instance"]


#: what a model holds, copied attribute by attribute by :func:`_clone`
_RECORDS = (Entity, DesignVariable, ConstraintDecl)
_ATOMS = (str, int, float, bool, type(None), frozenset, np.floating, np.integer)


def _clone(v: Any) -> Any:
    """Deep copy of a model's contents: dicts, lists, tuples, arrays, numbers and strings are
    rebuilt or shared (immutable) directly; anything else goes through ``copy.deepcopy``."""
    if isinstance(v, _ATOMS):
        return v
    t = type(v)
    if t is dict:
        return {k: _clone(x) for k, x in v.items()}
    if t is list:
        return [_clone(x) for x in v]
    if t is tuple:
        return tuple(_clone(x) for x in v)
    if t is np.ndarray:
        return v.copy() if v.dtype != object else _deepcopy(v)
    if t is Model or t in _RECORDS:
        out = object.__new__(t)
        out.__dict__.update({k: _clone(x) for k, x in v.__dict__.items()})
        return out
    return _deepcopy(v)


def _deepcopy(v: Any) -> Any:
    import copy

    return copy.deepcopy(v)
