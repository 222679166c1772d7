"""Cylindrical pair: the child's point stays on the parent's line (``point_on_line``: the line
through ``origin`` along ``axis``); the child may turn about and slide along it. The displacement
(point − origin)·axis, where given per precision point, is a ``joint_slide`` row. MuJoCo: a slide
along the axis and a hinge about it."""

from __future__ import annotations

from typing import Any

from .base import GROUND, Context, JointDecl, JointKind, target_fields, target_options


def line_pair(ctx: Context, decl: JointDecl) -> list[dict[str, Any]]:
    """The rows shared by prismatic and cylindrical pairs: the point on the line, and the
    displacement targets."""
    decl.point = ctx.point("point")
    ctx.held_by(decl.point, decl.child, "point")
    decl.origin = ctx.point("origin")
    ctx.held_by(decl.origin, decl.parent, "origin")
    decl.axis = ctx.vector("axis")
    if decl.parent == GROUND or not ctx.fixed(decl.axis, vector=True):
        ctx.held_by(decl.axis, decl.parent, "axis", vector=True)
    out: list[dict[str, Any]] = [{"kind": "point_on_line", "label": f"{decl.name}:line", "point": decl.point,
                                  "origin": decl.origin, "direction": decl.axis}]
    slide = target_fields(ctx, "displacement")
    if slide:
        row = {"kind": "joint_slide", "label": f"{decl.name}:displacement", "point": decl.point,
               "origin": decl.origin, "axis": decl.axis, "value": slide["displacement"]}
        target_options(ctx, row, "displacement")
        out.append(row)
    else:
        target_options(ctx, None, "displacement")
    return out


class Cylindrical(JointKind):
    name = "cylindrical"
    fields = ("point", "origin", "axis", "displacement", "tolerance", "weight")
    variable = "slide"
    one_point_child = True

    @classmethod
    def expand(cls, ctx: Context, decl: JointDecl) -> list[dict[str, Any]]:
        if ctx.dim != 3:
            ctx.fail("kind", "a cylindrical pair needs a spatial mechanism (in a plane use prismatic)")
        return line_pair(ctx, decl)
