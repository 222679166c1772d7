"""Minimum-change term: w (v − v₀) for design variables or entity coordinates.

Keeps a design near its baseline (weighted ‖b − b₀‖) or a knuckle point near where it was; the
reference values are constants taken from the initial model unless given.
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind
from .fields import point_power


class Anchor(ConstraintKind):
    name = "anchor"
    # minimum change: a preference, never required to vanish
    role = "soft"
    relates = "world"
    fields = ("design", "point", "reference")
    required = ()
    # the reference has the power of what it anchors
    field_powers = {"design": None, "point": None, "reference": "anchored"}

    @classmethod
    def row_power(cls, fields, is_vector):
        return point_power(fields, is_vector)

    def __init__(self, dim: int, size: int) -> None:
        super().__init__(dim, size=size)
        self.size = size

    def arg_sizes(self) -> list[int]:
        return [self.size, self.size]

    def n_eq(self) -> int:
        return self.size

    def compute_error(self, args):
        v, ref = args
        return v - ref

    def compute_jacobian(self, args):
        v, ref = args
        eye = np.broadcast_to(np.eye(self.size), (v.shape[0], self.size, self.size))
        return [eye, -eye]

    @classmethod
    def build(cls, fields, ctx):
        if ("design" in fields) == ("point" in fields):
            ctx.fail("design", "anchor needs exactly one of 'design' (a design variable) "
                     "or 'point' (an entity)")
        if "design" in fields:
            v = ctx.scalar("design")
            return cls(ctx.dim, 1), [v, ctx.reference_of(v, "reference")]
        v = ctx.entity("point")
        kind = cls(ctx.dim, v.shape[1])
        kind.length_power = cls.row_power(fields, ctx.is_vector)
        return kind, [v, ctx.reference_of(v, "reference")]
