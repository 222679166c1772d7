"""A point on a circle about an axis (what a revolute pair makes of a point of the turning body,
paper §2: the two bodies share the joint point c and the axis vector u):

    (p − c)·u − h = 0,          |p − c|² − h² − ρ² = 0,

the circle of radius ρ about the line through c along the unit vector u, in the plane at axial
offset h from c. Spatial only: in a plane a revolute about z is a plain ``distance``.
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind


class PointOnCircle(ConstraintKind):
    name = "point_on_circle"
    fields = ("point", "centre", "axis", "radius", "offset")
    required = ("point", "centre", "axis", "radius")
    lengths = ("radius",)
    entity_roles = {"point": "point", "centre": "point", "axis": "vector"}
    field_powers = {"point": None, "centre": None, "axis": None, "radius": 1, "offset": 1}

    @classmethod
    def circle(cls, fields):
        return fields.get("point"), fields.get("centre"), fields.get("radius")

    def arg_sizes(self) -> list[int]:
        return [3, 3, 3, 1, 1]

    def n_eq(self) -> int:
        return 2

    def row_powers(self) -> np.ndarray:
        return np.array([1, 2])  # an axial offset (length), a squared radius (length²)

    def compute_error(self, args):
        p, c, u, rho, h = args
        d = p - c
        axial = np.einsum("ri,ri->r", d, u) - h[:, 0]
        radial = np.einsum("ri,ri->r", d, d) - h[:, 0] ** 2 - rho[:, 0] ** 2
        return np.stack([axial, radial], axis=1)

    def compute_jacobian(self, args):
        p, c, u, rho, h = args
        d = p - c
        R = p.shape[0]
        z3 = np.zeros((R, 3))
        dp = np.stack([u, 2 * d], axis=1)
        du = np.stack([d, z3], axis=1)
        drho = np.stack([np.zeros(R), -2 * rho[:, 0]], axis=1)[:, :, None]
        dh = np.stack([-np.ones(R), -2 * h[:, 0]], axis=1)[:, :, None]
        return [dp, -dp, du, drho, dh]

    @classmethod
    def build(cls, fields, ctx):
        if ctx.dim != 3:
            ctx.fail("kind", "point_on_circle needs a spatial mechanism (in a plane a revolute "
                     "about z is a distance)")
        return cls(3), [ctx.entity("point"), ctx.entity("centre"), ctx.entity("axis"),
                        ctx.scalar("radius"), ctx.scalar("offset", default=0.0)]
