"""How MJCF holds the rows of each constraint kind: the exporter's table, read off what a kind
declares about its rows (:class:`natsynth.synth.core.constraints.base.ConstraintKind`), so a new
kind is exported (or refused) by what it is, with no list of kind names here or in synth.

The representations (:func:`representation`):

``INTRINSIC``
    Always held: the rows are a property of one entity on its own (``relates == "itself"``: a
    unit vector is a direction of a body frame).
``SLIDER``
    The rows tie an entity to the world frame (``relates == "world"``): a held world coordinate
    of a moving point becomes a slide body on that axis; anything else such a kind says has no
    MuJoCo joint and is reported unrepresented.
``LINE``
    The rows put a point on a line (``point_on_line`` declared): a moving point on a line fixed in
    the world becomes a slide along it; otherwise held by rigidity like ``RIGID``.
``RIGID``
    The rows relate entities to one another: held by rigidity when every entity they name is on
    one body (or fixed), else unrepresented (a fixed point on a body's line, declared
    ``point_on_line`` or ``parallel``, may still be a strut: :mod:`mjcf_export.strut`).

Only constraints that describe one configuration reach the table (the export's analysis model:
geometric kinds); a declared ``[[joint]]`` holds the rows it expands into, whatever their kind.
"""

from __future__ import annotations

from typing import Any

from natsynth.synth.core.constraints import KINDS, ConstraintKind

INTRINSIC, SLIDER, LINE, RIGID = "intrinsic", "slider", "line", "rigid"


def kind_of(c: Any) -> type[ConstraintKind] | None:
    """The registered kind of constraint declaration ``c`` (None for an unknown kind name)."""
    return KINDS.get(c.kind) if isinstance(c.kind, str) else None


def representation(kind: type[ConstraintKind], fields: dict[str, Any]) -> str:
    """How MJCF holds a constraint of ``kind`` with ``fields`` (see the module docstring)."""
    if kind.relates == "itself":
        return INTRINSIC
    if kind.relates == "world":
        return SLIDER
    if kind.point_on_line(fields) is not None:
        return LINE
    return RIGID


def rod(c: Any) -> list[Any] | None:
    """The two points of a constraint that holds them at a fixed distance (a rod when no body
    holds them together), as the spec names them; None for any other constraint."""
    kind = kind_of(c)
    between = kind.length_between(c.fields) if kind is not None else None
    pair = between[0] if between is not None else None
    return pair if isinstance(pair, list) and len(pair) == 2 else None


def parallel(c: Any) -> tuple[Any, Any] | None:
    """The operands a constraint holds parallel (points on one line), or None."""
    kind = kind_of(c)
    return kind.parallel(c.fields) if kind is not None else None


def point_on_line(c: Any) -> tuple[Any, Any, Any] | None:
    """``(point, origin, direction)`` of a constraint that puts a point on a line, or None."""
    kind = kind_of(c)
    return kind.point_on_line(c.fields) if kind is not None else None
