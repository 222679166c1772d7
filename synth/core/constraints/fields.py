"""What a constraint kind is in the spec's language: its fields, what each field must name, the
length power of each field and of its rows, and how it binds them (``build``).

:class:`KindFields` is the half of a kind that reads a ``[[constraint]]`` table; the math half
(residual, Jacobian, what the rows mean) is :class:`synth.core.constraints.base.ConstraintKind`,
which every kind is and which inherits this. Nothing here computes a residual.

Length powers (read by :mod:`synth.spec.units` for the mm → m conversion at load and by
:mod:`synth.solvers.scaling` for the characteristic-unit scaling) are, per field, one of

* an int: the field's values are lengths to that power (0: not a length);
* ``"row"``: the power of the constraint's rows (:meth:`KindFields.row_power`);
* ``"anchored"``: the power of what the constraint anchors — the design variable its ``design``
  field names (known once every other constraint has been read, so such constraints are
  converted last), else the row's power;
* a function ``(fields, is_vector) -> power`` (an int, or a list of ints for a list field);
* None: an entity reference or a flag, not a number to convert.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from ..errors import SpecError

#: the length power of one field (see the module docstring)
Power = int | str | Callable[[dict, Callable[[Any], bool]], "int | list[int]"] | None
#: the markers a field's power may be besides an int, a function or None
POWER_MARKERS = ("row", "anchored")
#: what an entity field may be declared to name (``KindFields.entity_roles``)
ENTITY_ROLES = ("point", "vector")


class KindFields:
    """The spec fields of a kind and what they mean for the loader (see the module docstring).

    ``fields``: the fields the spec may give (besides kind/name/weight/at/tolerance);
    ``required``: those it must give; ``lengths``: fields that are lengths, which the loader
    requires positive; ``entity_roles``: field -> ``"point"`` / ``"vector"`` for an entity field
    that only makes sense for one of them (absent: either; ``points`` fields and segment ends are
    always points); ``field_powers``: the length power of every field; ``tolerance_power``: the
    unit of a ``tolerance`` (0 degrees, 1 the length unit, ``"row"`` the row's power).
    """

    name: ClassVar[str] = ""
    fields: ClassVar[tuple[str, ...]] = ()
    required: ClassVar[tuple[str, ...]] = ()
    lengths: ClassVar[tuple[str, ...]] = ()
    entity_roles: ClassVar[dict[str, str]] = {}
    field_powers: ClassVar[dict[str, Power]] = {}
    tolerance_power: ClassVar[int | str] = "row"
    #: the length power of the rows when no field changes it (``row_power``'s default)
    length_power: int = 0

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        # a kind says the length power of each of its fields, or units would not convert them
        if set(cls.field_powers) != set(cls.fields):
            raise TypeError(f"{cls.__name__}.field_powers must give the length power of every field "
                            f"of {cls.__name__}.fields and nothing else")
        bad = [f for f, p in cls.field_powers.items()
               if not (p is None or callable(p) or p in POWER_MARKERS
                       or (isinstance(p, int) and not isinstance(p, bool)))]
        if bad:
            raise TypeError(f"{cls.__name__}.field_powers[{bad[0]!r}] is not a length power")
        if any(r not in ENTITY_ROLES or f not in cls.fields for f, r in cls.entity_roles.items()):
            raise TypeError(f"{cls.__name__}.entity_roles maps fields to one of {ENTITY_ROLES}")

    @classmethod
    def check_fields(cls, fields: dict[str, Any], where: str) -> None:
        """Refuse a field the kind does not know and a missing required one (one-line SpecError)."""
        for f in fields:
            if f not in cls.fields:
                raise SpecError(f"{where}.{f}", f"unknown field for kind {cls.name!r}; "
                                f"allowed: {', '.join(cls.fields) or 'none'}")
        for f in cls.required:
            if f not in fields:
                raise SpecError(f"{where}.{f}", f"missing (kind {cls.name!r} needs "
                                f"{', '.join(cls.required)})")

    @classmethod
    def row_power(cls, fields: dict[str, Any], is_vector: Callable[[Any], bool]) -> int:
        """Length power of the rows of a constraint with spec fields ``fields`` (``is_vector(ref)``:
        the reference names a unit vector). ``build`` sets the instance's ``length_power`` from it
        where the rows have one power that depends on the operands; the default is the class's."""
        return cls.length_power

    @classmethod
    def build(cls, fields: dict[str, Any], ctx: Any) -> tuple[Any, list[np.ndarray]]:
        """Make the kind and its argument index arrays (each ``(R, size)``) from spec fields,
        through a :class:`synth.core.build.BuildContext`."""
        raise NotImplementedError


def operand_power(name: str) -> Callable[[dict, Callable[[Any], bool]], int]:
    """The power of a length that goes with operand ``name``: 1 when the operand is a segment,
    0 when it is a unit vector (a field power)."""
    return lambda c, isv: 0 if isinstance(c.get(name), str) else 1


def segments(fields: dict[str, Any], names: tuple[str, ...]) -> int:
    """How many of the operands ``names`` are segments ``[p, q]`` (a length each) rather than
    unit vectors (dimensionless): the length power of a product of operands."""
    return sum(1 for n in names if n in fields and not isinstance(fields[n], str))


def point_power(fields: dict[str, Any], is_vector: Callable[[Any], bool]) -> int:
    """The power of a row that is a coordinate of field ``point``: 1 for a point, 0 for a vector."""
    return 0 if is_vector(fields.get("point")) else 1


def strings_in(v: Any):
    """Every string a field value holds (a name, a list of names, a table's values), depth first."""
    if isinstance(v, str):
        yield v
    elif isinstance(v, (list, tuple)):
        for x in v:
            yield from strings_in(x)
    elif isinstance(v, dict):
        for x in v.values():
            yield from strings_in(x)


def describes_configuration(kind: Any, fields: dict[str, Any], at: list[str] | None = None) -> bool:
    """Whether one declared constraint is a fact about a single configuration of the mechanism
    (kinematic analysis keeps it): its kind is ``per_configuration``, it is not restricted to
    some precision points (``at``), it ties no precision points together (``name@pp``) and no
    field has a value per precision point (``{pp: value}``, e.g. a branch guard)."""
    return (kind.per_configuration and at is None
            and not any("@" in s for v in fields.values() for s in strings_in(v))
            and not any(isinstance(v, dict) for v in fields.values()))
