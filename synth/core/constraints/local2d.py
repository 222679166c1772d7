"""Planar body-fixed point (paper eqs 6-7): r = r₁ + ξ (r₂ − r₁) + η (r₂ − r₁)⊥.

ξ, η are local coordinates scaled by |r₂ − r₁| (the paper's ξ/d₁₂, η/d₁₂), so the equations stay
bilinear; e⊥ is e turned +90°.
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind


class Local2D(ConstraintKind):
    name = "local2d"
    fields = ("point", "origin", "axis", "xi", "eta")
    required = ("point", "origin", "axis", "xi", "eta")
    length_power = 1
    entity_roles = {"point": "point", "origin": "point", "axis": "point"}
    # ξ, η are in units of |r₂ − r₁| (the paper's ξ/d₁₂): dimensionless
    field_powers = {"point": None, "origin": None, "axis": None, "xi": 0, "eta": 0}

    def arg_sizes(self) -> list[int]:
        return [2, 2, 2, 1, 1]

    def n_eq(self) -> int:
        return 2

    def compute_error(self, args):
        r, r1, r2, xi, eta = args
        e = r2 - r1
        perp = np.stack([-e[:, 1], e[:, 0]], axis=1)
        return r - r1 - xi * e - eta * perp

    def compute_jacobian(self, args):
        r, r1, r2, xi, eta = args
        R = r.shape[0]
        e = r2 - r1
        perp = np.stack([-e[:, 1], e[:, 0]], axis=1)
        eye = np.broadcast_to(np.eye(2), (R, 2, 2))
        rot = np.array([[0.0, -1.0], [1.0, 0.0]])
        de = -(xi[:, 0, None, None] * eye + eta[:, 0, None, None] * rot)
        return [eye, -eye - de, de, -e[:, :, None], -perp[:, :, None]]

    @classmethod
    def build(cls, fields, ctx):
        if ctx.dim != 2:
            ctx.fail("kind", "local2d needs a planar mechanism; use lincomb in 3D")
        return cls(2), [ctx.entity("point"), ctx.entity("origin"), ctx.entity("axis"),
                        ctx.scalar("xi"), ctx.scalar("eta")]
