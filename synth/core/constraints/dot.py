"""Dot product constant (paper eqs 9, 11, 15-17): a·b − c = 0.

``a`` and ``b`` are operands: a unit vector, or a segment ``[i, j]`` meaning r_j − r_i.
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind
from .fields import segments


class Dot(ConstraintKind):
    name = "dot"
    length_power = 2  # default; build sets it from the operands
    fields = ("a", "b", "value")
    required = ("a", "b", "value")
    field_powers = {"a": None, "b": None, "value": "row"}

    @classmethod
    def row_power(cls, fields, is_vector):
        return segments(fields, ("a", "b"))

    def arg_sizes(self) -> list[int]:
        d = self.dim
        return [d, d, d, d, 1]

    def n_eq(self) -> int:
        return 1

    def compute_error(self, args):
        a1, a0, b1, b0, c = args
        return (np.einsum("ri,ri->r", a1 - a0, b1 - b0) - c[:, 0])[:, None]

    def compute_jacobian(self, args):
        a1, a0, b1, b0, c = args
        a = (a1 - a0)[:, None, :]
        b = (b1 - b0)[:, None, :]
        return [b, -b, a, -a, -np.ones_like(c)[:, None, :]]

    @classmethod
    def build(cls, fields, ctx):
        a1, a0 = ctx.operand("a")
        b1, b0 = ctx.operand("b")
        kind = cls(ctx.dim)
        kind.length_power = cls.row_power(fields, ctx.is_vector)
        return kind, [a1, a0, b1, b0, ctx.scalar("value")]
