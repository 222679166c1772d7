"""Scalar triple product (handedness): (a × b)·c − V = 0.

For three edges of one rigid body V is a body constant whose sign is the body's handedness: a
mirror image of the body has −V. Holding V (or its sign, by bounds) keeps every precision pose
of the body proper — the guard the paper's suspension start lacks.
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind, cross3
from .fields import segments


class Triple(ConstraintKind):
    name = "triple"
    length_power = 3  # default; build sets it from the operands
    fields = ("a", "b", "c", "value")
    required = ("a", "b", "c", "value")
    field_powers = {"a": None, "b": None, "c": None, "value": "row"}
    # a body cannot turn into its mirror image along a continuous motion
    invariant_along_motion = True

    @classmethod
    def row_power(cls, fields, is_vector):
        return segments(fields, ("a", "b", "c"))

    def arg_sizes(self) -> list[int]:
        return [3] * 6 + [1]

    def n_eq(self) -> int:
        return 1

    def compute_error(self, args):
        a1, a0, b1, b0, c1, c0, v = args
        a, b, c = a1 - a0, b1 - b0, c1 - c0
        return (np.einsum("ri,ri->r", cross3(a, b), c) - v[:, 0])[:, None]

    def compute_jacobian(self, args):
        a1, a0, b1, b0, c1, c0, v = args
        a, b, c = a1 - a0, b1 - b0, c1 - c0
        da = cross3(b, c)[:, None, :]
        db = cross3(c, a)[:, None, :]
        dc = cross3(a, b)[:, None, :]
        return [da, -da, db, -db, dc, -dc, -np.ones_like(v)[:, None, :]]

    @classmethod
    def build(cls, fields, ctx):
        if ctx.dim != 3:
            ctx.fail("kind", "triple needs a spatial mechanism (dim = 3); use cross2d in 2D")
        a1, a0 = ctx.operand("a")
        b1, b0 = ctx.operand("b")
        c1, c0 = ctx.operand("c")
        kind = cls(3)
        kind.length_power = cls.row_power(fields, ctx.is_vector)
        return kind, [a1, a0, b1, b0, c1, c0, ctx.scalar("value")]
