"""Spherical pair: the bodies share the centre point and nothing else, so in natural coordinates
it adds no equation (the rods and bodies around it carry the distances). MuJoCo: a ball joint at
the centre (a two-point rod between spherical pairs is a tendon, as without the declaration)."""

from __future__ import annotations

from typing import Any

from .base import Context, JointDecl, JointKind


class Spherical(JointKind):
    name = "spherical"
    fields = ("point",)

    @classmethod
    def expand(cls, ctx: Context, decl: JointDecl) -> list[dict[str, Any]]:
        decl.point = ctx.point("point")
        ctx.held_by(decl.point, decl.child, "point")
        ctx.held_by(decl.point, decl.parent, "point")  # ground holds the fixed points
        return []
