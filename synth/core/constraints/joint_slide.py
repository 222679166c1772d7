"""The displacement of a prismatic (or cylindrical) pair at each precision point: the sliding
point p sits at signed distance s from the line's origin o along its unit direction u,

    (p − o)·u − s = 0,

one row per precision point (the pair's ``point_on_line`` rows keep p on the line). Also the
driver of a prismatic drive."""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind


class JointSlide(ConstraintKind):
    name = "joint_slide"
    role = "functional"
    length_power = 1
    fields = ("point", "origin", "axis", "value")
    required = ("point", "origin", "axis", "value")
    entity_roles = {"point": "point", "origin": "point", "axis": "vector"}
    field_powers = {"point": None, "origin": None, "axis": None, "value": 1}
    tolerance_power = 1  # the length unit

    def arg_sizes(self) -> list[int]:
        return [self.dim] * 3 + [1]

    def n_eq(self) -> int:
        return 1

    def compute_error(self, args):
        p, o, u, s = args
        return (np.einsum("ri,ri->r", p - o, u) - s[:, 0])[:, None]

    def compute_jacobian(self, args):
        p, o, u, s = args
        return [u[:, None, :], -u[:, None, :], (p - o)[:, None, :], -np.ones((p.shape[0], 1, 1))]

    def measure(self, args):
        return {"off": self.compute_error(args)[:, 0], "unit": "length"}

    def target(self, fields: dict, index: list[np.ndarray], r: int, z: np.ndarray) -> dict:
        return {"kind": "slide", "point": fields["point"], "origin": fields["origin"],
                "value": np.array([float(z[index[3][r, 0]])]), "axis": (fields["axis"], z[index[2][r]])}

    @classmethod
    def build(cls, fields, ctx):
        return cls(ctx.dim), [ctx.entity("point"), ctx.entity("origin"), ctx.entity("axis"),
                              ctx.scalar("value", per_row=True)]
