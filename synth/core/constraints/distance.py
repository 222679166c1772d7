"""Constant distance, squared form (paper eqs 1-3, 8, 10, 14): |p − q|² − L² = 0."""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind


class Distance(ConstraintKind):
    name = "distance"
    fields = ("points", "length")
    required = ("points", "length")
    lengths = ("length",)
    length_power = 2
    field_powers = {"points": None, "length": 1}
    tolerance_power = 1  # the length unit

    @classmethod
    def length_between(cls, fields):
        return fields.get("points"), fields.get("length")

    def arg_sizes(self) -> list[int]:
        return [self.dim, self.dim, 1]

    def n_eq(self) -> int:
        return 1

    def compute_error(self, args):
        p, q, L = args
        d = p - q
        return (np.einsum("ri,ri->r", d, d) - L[:, 0] ** 2)[:, None]

    def measure(self, args):
        """|p − q| − |L| (length)."""
        p, q, L = args
        return {"off": np.linalg.norm(p - q, axis=1) - np.abs(L[:, 0]), "unit": "length"}

    def compute_jacobian(self, args):
        p, q, L = args
        d = 2.0 * (p - q)
        return [d[:, None, :], -d[:, None, :], (-2.0 * L)[:, None, :]]

    @classmethod
    def build(cls, fields, ctx):
        p, q = ctx.points("points", 2)
        return cls(ctx.dim), [p, q, ctx.scalar("length")]
