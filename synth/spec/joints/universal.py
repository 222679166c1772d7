"""Universal (Hooke) pair: the bodies share the centre point; the parent's axis and the child's
axis stay perpendicular, one ``dot`` row u_parent·u_child = 0 (paper §2). MuJoCo: two hinges on
the child at the centre, about the parent's axis and then the child's (MuJoCo turns a body's
later joint axes with its earlier joints, which is the cross of a Hooke joint)."""

from __future__ import annotations

from typing import Any

from .base import Context, JointDecl, JointKind


class Universal(JointKind):
    name = "universal"
    fields = ("point", "axes")

    @classmethod
    def expand(cls, ctx: Context, decl: JointDecl) -> list[dict[str, Any]]:
        if ctx.dim != 3:
            ctx.fail("kind", "a universal pair needs a spatial mechanism")
        decl.point = ctx.point("point")
        ctx.held_by(decl.point, decl.child, "point")
        ctx.held_by(decl.point, decl.parent, "point")  # ground holds the fixed points
        axes = ctx.get("axes")
        if not isinstance(axes, list) or len(axes) != 2:
            ctx.fail("axes", f"expected [parent axis, child axis], got {axes!r}")
        up, uc = ctx.vector("axes", axes[0]), ctx.vector("axes", axes[1])
        if up == uc:
            ctx.fail("axes", "names one vector twice: a universal pair has two perpendicular axes")
        ctx.held_by(up, decl.parent, "axes", vector=True)
        ctx.held_by(uc, decl.child, "axes", vector=True)
        decl.axes = (up, uc)
        return [{"kind": "dot", "label": f"{decl.name}:cross", "a": up, "b": uc, "value": 0.0}]
