"""Spatial collinearity / parallelism (paper eq 13): a × b = 0.

Three scalar rows of which two are independent; the solvers accept the redundant one. ``rows``
(e.g. ``["x", "y"]``) keeps only those components of a × b: the two rows that do not hold the
dominant component of the line's direction are independent while it stays dominant (a near-vertical
strut keeps x and y), which makes a square system for methods that need one (the motion strategy).
"""

from __future__ import annotations

from .base import ConstraintKind, cross3, skew
from .fields import segments


class Collinear(ConstraintKind):
    name = "collinear"
    length_power = 2  # default; build sets it from the operands
    fields = ("a", "b", "rows")
    required = ("a", "b")
    field_powers = {"a": None, "b": None, "rows": None}

    def __init__(self, dim: int, rows: tuple[int, ...] = (0, 1, 2)) -> None:
        super().__init__(dim, rows=rows)
        self.rows = list(rows)

    @classmethod
    def row_power(cls, fields, is_vector):
        return segments(fields, ("a", "b"))

    @classmethod
    def parallel(cls, fields):
        return fields.get("a"), fields.get("b")

    def arg_sizes(self) -> list[int]:
        return [3, 3, 3, 3]

    def n_eq(self) -> int:
        return len(self.rows)

    def compute_error(self, args):
        a1, a0, b1, b0 = args
        return cross3(a1 - a0, b1 - b0)[:, self.rows]

    def compute_jacobian(self, args):
        a1, a0, b1, b0 = args
        # a × b = −[b]× a = [a]× b
        da = -skew(b1 - b0)[:, self.rows]
        db = skew(a1 - a0)[:, self.rows]
        return [da, -da, db, -db]

    @classmethod
    def build(cls, fields, ctx):
        if ctx.dim != 3:
            ctx.fail("kind", "collinear needs a spatial mechanism (dim = 3); use cross2d in 2D")
        a1, a0 = ctx.operand("a")
        b1, b0 = ctx.operand("b")
        rows = ctx.components("rows")
        if len(rows) < 2:
            ctx.fail("rows", "keep at least two rows: a line through a point has two conditions")
        kind = cls(3, rows)
        kind.length_power = cls.row_power(fields, ctx.is_vector)
        return kind, [a1, a0, b1, b0]
