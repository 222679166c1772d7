"""Fixed coordinate: r[axis] − value = 0 (also the driver of a translational input)."""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind
from .fields import point_power


class Coordinate(ConstraintKind):
    name = "coordinate"
    relates = "world"
    length_power = 1  # default; build sets it from the operands
    fields = ("point", "axis", "value")
    required = ("point", "axis", "value")
    field_powers = {"point": None, "axis": None, "value": "row"}

    @classmethod
    def row_power(cls, fields, is_vector):
        return point_power(fields, is_vector)

    def __init__(self, dim: int, axis: int) -> None:
        super().__init__(dim, axis=axis)
        self.axis = axis

    def arg_sizes(self) -> list[int]:
        return [self.dim, 1]

    def n_eq(self) -> int:
        return 1

    def compute_error(self, args):
        p, v = args
        return p[:, self.axis, None] - v

    def compute_jacobian(self, args):
        p, v = args
        jp = np.zeros((p.shape[0], 1, self.dim))
        jp[:, 0, self.axis] = 1.0
        return [jp, -np.ones_like(v)[:, None, :]]

    @classmethod
    def build(cls, fields, ctx):
        axis = ctx.axis("axis")
        kind = cls(ctx.dim, axis)
        idx = [ctx.entity("point"), ctx.scalar("value", per_row=True)]
        kind.length_power = cls.row_power(fields, ctx.is_vector)
        return kind, idx
