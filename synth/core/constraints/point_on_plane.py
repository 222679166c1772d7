"""A point on a plane: (p − o) · n = 0, the plane through point ``origin`` with normal ``normal``
(a unit vector, or a segment [i, j]). One row; spatial mechanisms (in 2D a plane is a line: use
``point_on_line``)."""

from __future__ import annotations

from .base import ConstraintKind
from .fields import segments


class PointOnPlane(ConstraintKind):
    name = "point_on_plane"
    length_power = 1  # default; build sets it from the normal operand
    fields = ("point", "origin", "normal")
    required = ("point", "origin", "normal")
    field_powers = {"point": None, "origin": None, "normal": None}

    @classmethod
    def row_power(cls, fields, is_vector):
        return 1 + segments(fields, ("normal",))

    def arg_sizes(self) -> list[int]:
        return [self.dim] * 4

    def n_eq(self) -> int:
        return 1

    def compute_error(self, args):
        p, o, n1, n0 = args
        return ((p - o) * (n1 - n0)).sum(axis=1, keepdims=True)

    def compute_jacobian(self, args):
        p, o, n1, n0 = args
        dp = (n1 - n0)[:, None, :]
        dn = (p - o)[:, None, :]
        return [dp, -dp, dn, -dn]

    @classmethod
    def build(cls, fields, ctx):
        if ctx.dim != 3:
            ctx.fail("kind", "point_on_plane needs a spatial mechanism (dim = 3); in 2D use point_on_line")
        p = ctx.entity("point")
        o = ctx.entity("origin")
        n1, n0 = ctx.operand("normal")
        kind = cls(3)
        kind.length_power = cls.row_power(fields, ctx.is_vector)
        return kind, [p, o, n1, n0]
