"""The angle of a revolute pair at each precision point (spatial function generation, and the
driver of a spatial crank): the arm p − c of the turning body, seen along the axis u, makes the
angle θ with the reference direction r (a unit vector perpendicular to u, on the other body):

    (p − c)·r / ρ − cos θ = 0,      (p − c)·(u × r) / ρ − sin θ = 0.

θ turns right-handed about u (MuJoCo's hinge sign). The sin/cos-over-length form of ``angle2d``
(paper eq 37, the planar form a planar revolute uses instead): the rows are dimensionless, on an
arm of radius ρ the chord 2 sin(Δθ/2) of the angle missed, so a least-squares fit weighs angles,
not lengths (the form × ρ let a fit shrink every radius to its bound to make the rows small),
and a vanishing arm cannot satisfy them. With the arm's axial offset the joint's
``point_on_circle`` rows say the rest.
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind, cross3


class JointAngle(ConstraintKind):
    name = "joint_angle"
    role = "functional"
    length_power = 0
    fields = ("point", "centre", "axis", "reference", "radius", "angle", "angle_deg")
    required = ("point", "centre", "axis", "reference", "radius")
    lengths = ("radius",)
    entity_roles = {"point": "point", "centre": "point", "axis": "vector", "reference": "vector"}
    field_powers = {"point": None, "centre": None, "axis": None, "reference": None, "radius": 1,
                    "angle": 0, "angle_deg": 0}
    tolerance_power = 0  # degrees

    def arg_sizes(self) -> list[int]:
        return [3, 3, 3, 3, 1, 1]

    def n_eq(self) -> int:
        return 2

    @staticmethod
    def _frame(args):
        p, c, u, r, rho, th = args
        return p - c, u, r, cross3(u, r), rho[:, 0], th[:, 0]

    def compute_error(self, args):
        d, _, r, w, rho, th = self._frame(args)
        return np.stack([np.einsum("ri,ri->r", d, r) / rho - np.cos(th),
                         np.einsum("ri,ri->r", d, w) / rho - np.sin(th)], axis=1)

    def compute_jacobian(self, args):
        d, u, r, w, rho, th = self._frame(args)
        R = d.shape[0]
        k = (1.0 / rho)[:, None, None]
        dp = np.stack([r, w], axis=1) * k
        du = np.stack([np.zeros((R, 3)), cross3(r, d)], axis=1) * k   # d·(u×r) = u·(r×d)
        dr = np.stack([d, cross3(d, u)], axis=1) * k                  # d·(u×r) = r·(d×u)
        drho = -np.stack([np.einsum("ri,ri->r", d, r), np.einsum("ri,ri->r", d, w)],
                         axis=1)[:, :, None] * (k * k)
        dth = np.stack([np.sin(th), -np.cos(th)], axis=1)[:, :, None]
        return [dp, -dp, du, dr, drho, dth]

    def measure(self, args):
        """Angle off in degrees (wrapped to ±180), measured about the axis."""
        d, _, r, w, _, th = self._frame(args)
        off = np.arctan2(np.einsum("ri,ri->r", d, w), np.einsum("ri,ri->r", d, r)) - th
        return {"off": np.degrees((off + np.pi) % (2 * np.pi) - np.pi), "unit": "deg"}

    def target(self, fields: dict, index: list[np.ndarray], r: int, z: np.ndarray) -> dict:
        return {"kind": "angle", "point": fields["point"], "origin": fields["centre"],
                "value": np.array([np.degrees(float(z[index[5][r, 0]]))]),
                "axis": (fields["axis"], z[index[2][r]]), "reference": (fields["reference"], z[index[3][r]])}

    @classmethod
    def build(cls, fields, ctx):
        if ctx.dim != 3:
            ctx.fail("kind", "joint_angle needs a spatial mechanism (in a plane use angle2d)")
        return cls(3), [ctx.entity("point"), ctx.entity("centre"), ctx.entity("axis"),
                        ctx.entity("reference"), ctx.scalar("radius"),
                        ctx.angle("angle", "angle_deg", per_row=True)]
