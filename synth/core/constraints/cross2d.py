"""Planar cross product (paper eqs 4, 34, 35): (p2 − p1) × (p3 − p1) − W = 0.

W is twice the signed area of triangle 1-2-3: its sign is the triangle's orientation, so holding
W's sign fixes a dyad's assembly mode. With W = 0 it aligns three points (eq 4, and across
precision points eq 35). A per-precision-point value, each a design variable bounded away from
zero, is a branch guard: the dyad cannot pass a limit position between precision points.
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind


class Cross2D(ConstraintKind):
    name = "cross2d"
    fields = ("points", "value")
    required = ("points",)
    length_power = 2
    field_powers = {"points": None, "value": "row"}

    @classmethod
    def parallel(cls, fields):
        # W = 0: the three points on one line, p2 − p1 parallel to p3 − p1
        pts = fields.get("points")
        if fields.get("value", 0) != 0 or not isinstance(pts, list) or len(pts) != 3:
            return None
        return [pts[0], pts[1]], [pts[0], pts[2]]

    def arg_sizes(self) -> list[int]:
        return [2, 2, 2, 1]

    def n_eq(self) -> int:
        return 1

    def compute_error(self, args):
        p1, p2, p3, w = args
        a = p2 - p1
        b = p3 - p1
        return (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] - w[:, 0])[:, None]

    def compute_jacobian(self, args):
        p1, p2, p3, w = args
        a = p2 - p1
        b = p3 - p1
        d2 = np.stack([b[:, 1], -b[:, 0]], axis=1)
        d3 = np.stack([-a[:, 1], a[:, 0]], axis=1)
        return [(-d2 - d3)[:, None, :], d2[:, None, :], d3[:, None, :],
                -np.ones_like(w)[:, None, :]]

    @classmethod
    def build(cls, fields, ctx):
        if ctx.dim != 2:
            ctx.fail("kind", "cross2d needs a planar mechanism (dim = 2)")
        p1, p2, p3 = ctx.points("points", 3)
        # per precision point values allow a sign guard: value = {pp = "g_pp"} with g_pp bounded
        return cls(2), [p1, p2, p3, ctx.scalar("value", default=0.0, per_row=True)]
