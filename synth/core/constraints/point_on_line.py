"""A point on a line (the primitive of prismatic and cylindrical pairs, paper §2):

    (p − o) × u = 0,

the line through point ``origin`` along ``direction`` (a unit vector, or a segment [i, j]). In 3D
three rows of which two are independent (like ``collinear``; the solvers accept the redundant
one); in 2D the one row (p − o) × u = (p−o)ₓu_y − (p−o)_y uₓ.
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind, cross3, skew
from .fields import segments


class PointOnLine(ConstraintKind):
    name = "point_on_line"
    length_power = 1  # default; build sets it from the direction operand
    fields = ("point", "origin", "direction")
    required = ("point", "origin", "direction")
    field_powers = {"point": None, "origin": None, "direction": None}

    @classmethod
    def row_power(cls, fields, is_vector):
        return 1 + segments(fields, ("direction",))

    @classmethod
    def point_on_line(cls, fields):
        return fields.get("point"), fields.get("origin"), fields.get("direction")

    def arg_sizes(self) -> list[int]:
        return [self.dim] * 4

    def n_eq(self) -> int:
        return 3 if self.dim == 3 else 1

    def compute_error(self, args):
        p, o, u1, u0 = args
        d, u = p - o, u1 - u0
        if self.dim == 3:
            return cross3(d, u)
        return (d[:, 0] * u[:, 1] - d[:, 1] * u[:, 0])[:, None]

    def compute_jacobian(self, args):
        p, o, u1, u0 = args
        d, u = p - o, u1 - u0
        if self.dim == 3:
            dd = -skew(u)  # d × u = −[u]× d
            du = skew(d)
        else:
            dd = np.stack([u[:, 1], -u[:, 0]], axis=1)[:, None, :]
            du = np.stack([-d[:, 1], d[:, 0]], axis=1)[:, None, :]
        return [dd, -dd, du, -du]

    @classmethod
    def build(cls, fields, ctx):
        p = ctx.entity("point")
        o = ctx.entity("origin")
        u1, u0 = ctx.operand("direction")
        kind = cls(ctx.dim)
        kind.length_power = cls.row_power(fields, ctx.is_vector)
        return kind, [p, o, u1, u0]
