"""Constant angle (paper eq 5): a·b − La·Lb·cos θ = 0.

La, Lb are the operand lengths (design variables, or 1 for unit vectors); θ in rad.
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind
from .fields import operand_power, segments


class Angle(ConstraintKind):
    name = "angle"
    length_power = 2  # default; build sets it from the operands
    fields = ("a", "b", "la", "lb", "angle", "angle_deg")
    required = ("a", "b")
    lengths = ("la", "lb")
    field_powers = {"a": None, "b": None, "la": operand_power("a"), "lb": operand_power("b"),
                    "angle": 0, "angle_deg": 0}
    tolerance_power = 0  # degrees

    @classmethod
    def row_power(cls, fields, is_vector):
        return segments(fields, ("a", "b"))

    def arg_sizes(self) -> list[int]:
        d = self.dim
        return [d, d, d, d, 1, 1, 1]

    def n_eq(self) -> int:
        return 1

    def compute_error(self, args):
        a1, a0, b1, b0, la, lb, th = args
        dot = np.einsum("ri,ri->r", a1 - a0, b1 - b0)
        return (dot - la[:, 0] * lb[:, 0] * np.cos(th[:, 0]))[:, None]

    def measure(self, args):
        """Angle between the operands minus θ, in degrees."""
        a1, a0, b1, b0, la, lb, th = args
        a, b = a1 - a0, b1 - b0
        c = np.einsum("ri,ri->r", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1),
                                                     1e-300)
        return {"off": np.degrees(np.arccos(np.clip(c, -1.0, 1.0)) - th[:, 0]), "unit": "deg"}

    def compute_jacobian(self, args):
        a1, a0, b1, b0, la, lb, th = args
        a = (a1 - a0)[:, None, :]
        b = (b1 - b0)[:, None, :]
        c = np.cos(th)[:, None, :]
        s = np.sin(th)[:, None, :]
        return [b, -b, a, -a, -lb[:, None, :] * c, -la[:, None, :] * c,
                la[:, None, :] * lb[:, None, :] * s]

    @classmethod
    def build(cls, fields, ctx):
        a1, a0 = ctx.operand("a")
        b1, b0 = ctx.operand("b")
        la = ctx.scalar("la", default=1.0)
        lb = ctx.scalar("lb", default=1.0)
        th = ctx.angle("angle", "angle_deg")
        kind = cls(ctx.dim)
        kind.length_power = cls.row_power(fields, ctx.is_vector)
        return kind, [a1, a0, b1, b0, la, lb, th]
