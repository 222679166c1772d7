"""Spatial collinearity / parallelism (paper eq 13): a × b = 0.

Three scalar rows of which two are independent; the solvers accept the redundant one.
"""

from __future__ import annotations

from .base import ConstraintKind, cross3, segments, skew


class Collinear(ConstraintKind):
    name = "collinear"
    length_power = 2  # default; build sets it from the operands
    fields = ("a", "b")
    required = ("a", "b")

    def arg_sizes(self) -> list[int]:
        return [3, 3, 3, 3]

    def n_eq(self) -> int:
        return 3

    def compute_error(self, args):
        a1, a0, b1, b0 = args
        return cross3(a1 - a0, b1 - b0)

    def compute_jacobian(self, args):
        a1, a0, b1, b0 = args
        # a × b = −[b]× a = [a]× b
        da = -skew(b1 - b0)
        db = skew(a1 - a0)
        return [da, -da, db, -db]

    @classmethod
    def build(cls, fields, ctx):
        if ctx.dim != 3:
            ctx.fail("kind", "collinear needs a spatial mechanism (dim = 3); use cross2d in 2D")
        a1, a0 = ctx.operand("a")
        b1, b0 = ctx.operand("b")
        kind = cls(3)
        kind.length_power = segments(fields, ("a", "b"))
        return kind, [a1, a0, b1, b0]
