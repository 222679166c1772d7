"""Position of a point or vector at targets (paper eqs 20-21): path generation and rigid-body
guidance. ``components`` picks a subset of axes (e.g. only the lateral one)."""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind
from .fields import point_power


class Position(ConstraintKind):
    name = "position"
    role = "functional"
    length_power = 1  # default; build sets it from the operands
    fields = ("point", "target", "components")
    required = ("point", "target")
    relates = "world"
    field_powers = {"point": None, "target": "row", "components": None}

    @classmethod
    def row_power(cls, fields, is_vector):
        return point_power(fields, is_vector)

    def __init__(self, dim: int, components: tuple[int, ...]) -> None:
        super().__init__(dim, components=components)
        self.components = components

    def arg_sizes(self) -> list[int]:
        return [self.dim, len(self.components)]

    def n_eq(self) -> int:
        return len(self.components)

    def compute_error(self, args):
        p, t = args
        return p[:, list(self.components)] - t

    def measure(self, args):
        """Distance from the target (length; dimensionless for a unit vector)."""
        p, t = args
        off = np.linalg.norm(p[:, list(self.components)] - t, axis=1)
        return {"off": off, "unit": "length" if self.length_power == 1 else "1"}

    def target(self, fields, index, r, z):
        return {"kind": "position", "point": fields["point"], "value": z[index[1][r]],
                "components": tuple(self.components), "vector": self.length_power == 0}

    def compute_jacobian(self, args):
        p, t = args
        m = len(self.components)
        jp = np.zeros((p.shape[0], m, self.dim))
        jp[:, np.arange(m), list(self.components)] = 1.0
        return [jp, -np.broadcast_to(np.eye(m), (p.shape[0], m, m))]

    @classmethod
    def build(cls, fields, ctx):
        comps = ctx.components("components")
        kind = cls(ctx.dim, comps)
        idx = [ctx.entity("point"), ctx.per_row("target", len(comps))]
        kind.length_power = cls.row_power(fields, ctx.is_vector)
        return kind, idx
