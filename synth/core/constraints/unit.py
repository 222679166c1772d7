"""Unit vector: u·u − 1 = 0 (every natural-coordinate vector carries one)."""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind


class Unit(ConstraintKind):
    name = "unit"
    relates = "itself"
    fields = ("vector",)
    required = ("vector",)
    entity_roles = {"vector": "vector"}
    field_powers = {"vector": None}

    def arg_sizes(self) -> list[int]:
        return [self.dim]

    def n_eq(self) -> int:
        return 1

    def compute_error(self, args):
        (u,) = args
        return (np.einsum("ri,ri->r", u, u) - 1.0)[:, None]

    def compute_jacobian(self, args):
        (u,) = args
        return [2.0 * u[:, None, :]]

    @classmethod
    def build(cls, fields, ctx):
        return cls(ctx.dim), [ctx.entity("vector")]
