"""Planar angle in sin/cos-over-length form (paper eq 37):

    (x − x_o)/L − cos ψ = 0,   (y − y_o)/L − sin ψ = 0.

Dividing by L keeps a vanishing bar from satisfying the equations (eq 36's flaw). Used for
function generation (ψ given per precision point) and as the crank driver in kinematic analysis.
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind, NoPolynomialForm


class Angle2D(ConstraintKind):
    name = "angle2d"
    role = "functional"
    fields = ("point", "origin", "length", "angle_deg", "angle")
    required = ("point", "origin", "length")
    lengths = ("length",)
    field_powers = {"point": None, "origin": None, "length": 1, "angle": 0, "angle_deg": 0}
    tolerance_power = 0  # degrees
    relates = "world"  # ψ is measured from the world x axis
    polynomial_factor = 2  # the residual is over L

    def arg_sizes(self) -> list[int]:
        return [2, 2, 1, 1]

    def n_eq(self) -> int:
        return 2

    def compute_error(self, args):
        p, o, L, psi = args
        d = (p - o) / L
        return d - np.concatenate([np.cos(psi), np.sin(psi)], axis=1)

    def polynomial_error(self, args):
        """The residual × L: (p − o) − L (cos ψ, sin ψ); ψ must be a number (the angle is given)."""
        p, o, L, psi = args
        if psi.dtype == object:  # still holds a polynomial: cos ψ has none
            raise NoPolynomialForm("angle2d with an unknown angle ψ")
        return (p - o) - L * np.concatenate([np.cos(psi), np.sin(psi)], axis=1)

    def measure(self, args):
        """Angle off in degrees (wrapped to ±180) and radius off |p − o| − L (length)."""
        p, o, L, psi = args
        d = p - o
        off = np.arctan2(d[:, 1], d[:, 0]) - psi[:, 0]
        off = (off + np.pi) % (2 * np.pi) - np.pi
        radius = np.abs(L[:, 0])
        return {"off": np.degrees(off), "unit": "deg",
                # |d| as np.linalg.norm(d, axis=1) computes it (√ of add.reduce of d·d), without its wrapper
                "radius_off": np.sqrt(np.add.reduce(d * d, axis=1)) - radius, "radius": radius}

    def target(self, fields, index, r, z):
        return {"kind": "angle", "point": fields["point"], "origin": fields["origin"],
                "value": np.array([np.degrees(float(z[index[3][r, 0]]))])}

    def compute_jacobian(self, args):
        p, o, L, psi = args
        R = p.shape[0]
        eye = np.broadcast_to(np.eye(2), (R, 2, 2)) / L[:, :, None]
        dL = (-(p - o) / L**2)[:, :, None]
        dpsi = np.concatenate([np.sin(psi), -np.cos(psi)], axis=1)[:, :, None]
        return [eye, -eye, dL, dpsi]

    @classmethod
    def build(cls, fields, ctx):
        if ctx.dim != 2:
            ctx.fail("kind", "angle2d needs a planar mechanism")
        return cls(2), [ctx.entity("point"), ctx.entity("origin"), ctx.scalar("length"),
                        ctx.angle("angle", "angle_deg", per_row=True)]
