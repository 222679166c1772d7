"""Base of every joint kind: a kinematic pair between two bodies, written once in the spec
(``[[joint]]``) and expanded into natural-coordinate constraints (paper §2).

In natural coordinates two bodies joined by a pair *share* entities: a spherical pair shares a
point, a revolute pair a point and the axis vector, so the pair itself adds no equation; what it
adds is what the shared entities impose on the turning or sliding body's other points (a point of
a body turning about an axis stays on its circle) and the pair's variable (the angle, the
displacement) where the spec prescribes it per precision point. A kind declares its variable, so
the drive never lists kind names; how MJCF represents a pair is the exporter's own table
(``mjcf_export.joints.PAIRS``).

The expansion works on the parsed spec, before units are converted, so the constraints it writes
are converted like the ones a user writes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

from ...core.errors import SpecError

GROUND = "ground"
COMMON = ("name", "kind", "bodies", "description")


@dataclass
class JointDecl:
    """A checked ``[[joint]]``: what the exporter and the drive read (entity names only, no lengths)."""

    name: str
    kind: str
    parent: str                      # body name or "ground"
    child: str
    point: str | None = None         # the pair's point (on the axis / the centre / child's sliding point)
    origin: str | None = None        # prismatic / cylindrical: the line's point on the parent
    axis: str | None = None          # unit vector of the axis / line (None in a plane: z)
    axes: tuple[str, str] | None = None   # universal: parent's and child's axis
    arms: list[str] = field(default_factory=list)  # revolute: the child's points on circles
    reference: str | None = None     # revolute, spatial: zero-angle direction (on the parent)
    constraints: list[str] = field(default_factory=list)  # labels of the expanded constraints

    def as_meta(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


class Context:
    """What a joint kind sees while it expands: the spec's entities and bodies, and the
    ``joint[i]`` field prefix of every error."""

    def __init__(self, doc: dict[str, Any], index: int, j: dict[str, Any]) -> None:
        self.doc, self.j, self.where = doc, j, f"joint[{index}]"
        mech = doc.get("mechanism") if isinstance(doc.get("mechanism"), dict) else {}
        self.dim = mech.get("dim", 3)
        self.points = doc.get("points") if isinstance(doc.get("points"), dict) else {}
        self.vectors = doc.get("vectors") if isinstance(doc.get("vectors"), dict) else {}
        bodies = doc.get("body") if isinstance(doc.get("body"), list) else []
        self.bodies = {b["name"]: b for b in bodies if isinstance(b, dict) and isinstance(b.get("name"), str)}

    def fail(self, fieldname: str, problem: str):
        raise SpecError(f"{self.where}.{fieldname}", problem)

    def has(self, f: str) -> bool:
        return f in self.j

    def get(self, f: str, default: Any = None) -> Any:
        return self.j.get(f, default)

    def fixed(self, name: str, vector: bool = False) -> bool:
        table = self.vectors if vector else self.points
        e = table.get(name)
        return isinstance(e, dict) and "fixed" in e

    def body_points(self, body: str) -> list[str]:
        return [] if body == GROUND else list(self.bodies[body].get("points", []))

    def body_vectors(self, body: str) -> list[str]:
        return [] if body == GROUND else list(self.bodies[body].get("vectors", []))

    def on_body(self, name: str, body: str, vector: bool = False) -> bool:
        """Whether ``body`` carries the entity: ground carries the fixed ones."""
        if body == GROUND:
            return self.fixed(name, vector)
        return name in (self.body_vectors(body) if vector else self.body_points(body))

    def point(self, f: str, required: bool = True) -> str | None:
        return self._name(f, self.j.get(f), required, self.points, "a point")

    def vector(self, f: str, v: Any = None, required: bool = True) -> str | None:
        return self._name(f, self.j.get(f) if v is None else v, required, self.vectors, "a unit vector")

    def _name(self, f: str, v: Any, required: bool, names: Any, what: str) -> str | None:
        """Field ``f``'s value ``v`` as the name of one of ``names`` (None when absent and not
        required; else one line naming the field)."""
        if v is None:
            if required:
                self.fail(f, "missing")
            return None
        if not isinstance(v, str) or v not in names:
            self.fail(f, f"expected the name of {what}, got {v!r}")
        return v

    def held_by(self, name: str, body: str, f: str, vector: bool = False) -> None:
        if not self.on_body(name, body, vector):
            where = "is not fixed" if body == GROUND else f"is not among body {body!r}'s " \
                f"{'vectors' if vector else 'points'}"
            self.fail(f, f"{name!r} {where}: both bodies of a {self.j['kind']} pair hold it")


class JointKind:
    """A family of kinematic pairs. Subclasses set ``name``, ``fields`` and ``variable`` and
    implement :meth:`expand`."""

    name: ClassVar[str] = ""
    fields: ClassVar[tuple[str, ...]] = ()
    #: the pair's variable a drive or a per-precision-point target sets: "angle", "slide" or None
    variable: ClassVar[str | None] = None
    #: the child body may be one point (a slider block on its line)
    one_point_child: ClassVar[bool] = False

    @classmethod
    def expand(cls, ctx: Context, decl: JointDecl) -> list[dict[str, Any]]:
        """Check the declaration's fields, fill ``decl`` and return the constraint tables it adds."""
        raise NotImplementedError


def per_arm(ctx: Context, f: str, arms: list[str], default: Any = None) -> list[Any]:
    """A field given once (every arm) or as one value per arm."""
    v = ctx.get(f, default)
    if v is None:
        ctx.fail(f, "missing")
    if isinstance(v, list):
        if len(v) != len(arms):
            ctx.fail(f, f"expected one value per arm ({len(arms)}: {', '.join(arms)}), got {len(v)}")
        return v
    return [v] * len(arms)


def target_fields(ctx: Context, *names: str) -> dict[str, Any]:
    """The pair's variable per precision point, ``{pp: value}``, under one of the field names
    ``names`` (an angle may come in rad or in degrees: at most one of them)."""
    out = {}
    for f in names:
        if ctx.has(f):
            v = ctx.get(f)
            if not isinstance(v, dict) or not v:
                ctx.fail(f, "expected a table {precision point = value}")
            out[f] = v
    if len(out) > 1:
        ctx.fail(names[-1], f"give {' or '.join(repr(n) for n in names)}, not both")
    return out


#: fields of a pair's variable target that go onto its row as they are (checked there, like a
#: ``[[constraint]]``'s): ``tolerance`` (in the target's unit), ``weight`` (its least-squares weight)
TARGET_OPTIONS = ("tolerance", "weight")


def target_options(ctx: Context, row: dict[str, Any] | None, what: str) -> None:
    """Copy the pair's :data:`TARGET_OPTIONS` onto its target ``row``; without a target (``row``
    None) they have nothing to apply to."""
    for f in TARGET_OPTIONS:
        if ctx.has(f):
            if row is None:
                ctx.fail(f, f"there is no {what} target for it to apply to")
            v = ctx.get(f)
            if f == "weight" and (isinstance(v, bool) or not isinstance(v, (int, float))
                                  or not math.isfinite(v) or v <= 0):
                ctx.fail(f, f"expected a positive number, got {v!r}")
            row[f] = v
