"""Revolute pair: the bodies share the joint point and the axis vector; each arm (a point of the
child) stays on its circle about the axis — ``point_on_circle`` in space, ``distance`` in a
plane — and the joint angle, where given per precision point, is a ``joint_angle`` row
(``angle2d`` in a plane, measured from +x). MuJoCo: a hinge about the axis at the point."""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import GROUND, Context, JointDecl, JointKind, per_arm, target_fields, target_options


class Revolute(JointKind):
    name = "revolute"
    fields = ("point", "axis", "arm", "radius", "offset", "reference", "angle", "angle_deg", "tolerance",
              "weight")
    variable = "angle"

    @classmethod
    def expand(cls, ctx: Context, decl: JointDecl) -> list[dict[str, Any]]:
        spatial = ctx.dim == 3
        decl.point = ctx.point("point")
        ctx.held_by(decl.point, decl.child, "point")
        ctx.held_by(decl.point, decl.parent, "point")  # ground holds the fixed points
        if spatial:
            decl.axis = ctx.vector("axis")
            for b in (decl.parent, decl.child):
                if b == GROUND or not ctx.fixed(decl.axis, vector=True):
                    ctx.held_by(decl.axis, b, "axis", vector=True)
        elif ctx.has("axis"):
            ctx.fail("axis", "a planar revolute turns about z: drop 'axis'")
        arms = ctx.get("arm")
        if arms is None:
            arms = [p for p in ctx.body_points(decl.child) if p != decl.point]
            if not arms:  # a pin into a one-point body (a slider block): no arm, nothing to add
                for f in ("radius", "offset", "angle", "angle_deg", "reference", "tolerance", "weight"):
                    if ctx.has(f):
                        ctx.fail(f, f"body {decl.child!r} has no point besides {decl.point!r}: no arm to "
                                 "give it")
                return []
        elif isinstance(arms, str):
            arms = [arms]
        if not isinstance(arms, list) or not arms or not all(isinstance(a, str) for a in arms):
            ctx.fail("arm", f"expected a point of body {decl.child!r} or a list of them, got {arms!r}")
        for a in arms:
            if a not in ctx.points:
                ctx.fail("arm", f"{a!r} is not a point")
            if a == decl.point:
                ctx.fail("arm", f"{a!r} is the joint point: an arm has a radius")
            ctx.held_by(a, decl.child, "arm")
        decl.arms = list(arms)
        radius = per_arm(ctx, "radius", decl.arms)
        out: list[dict[str, Any]] = []
        if spatial:
            offset = per_arm(ctx, "offset", decl.arms, default=0.0)
            for a, r, h in zip(decl.arms, radius, offset):
                out.append({"kind": "point_on_circle", "label": f"{decl.name}:{a}", "point": a,
                            "centre": decl.point, "axis": decl.axis, "radius": r, "offset": h})
        else:
            if ctx.has("offset"):
                ctx.fail("offset", "a planar revolute has no axial offset: drop 'offset'")
            for a, r in zip(decl.arms, radius):
                out.append({"kind": "distance", "label": f"{decl.name}:{a}", "points": [decl.point, a],
                            "length": r})
        angles = target_fields(ctx, "angle", "angle_deg")
        if spatial:
            decl.reference = ctx.vector("reference", required=bool(angles))
            if decl.reference is not None and decl.parent != GROUND and not ctx.fixed(decl.reference, True):
                ctx.held_by(decl.reference, decl.parent, "reference", vector=True)
            _perpendicular(ctx, decl.axis, decl.reference)
        elif ctx.has("reference"):
            ctx.fail("reference", "a planar revolute measures its angle from +x: drop 'reference'")
        if angles:
            row = {"label": f"{decl.name}:angle", **angles}
            target_options(ctx, row, "angle")
            if spatial:
                row.update(kind="joint_angle", point=decl.arms[0], centre=decl.point, axis=decl.axis,
                           reference=decl.reference, radius=radius[0])
            else:
                row.update(kind="angle2d", point=decl.arms[0], origin=decl.point, length=radius[0])
            out.append(row)
        else:
            target_options(ctx, None, "angle")
        return out


def _perpendicular(ctx: Context, axis: str | None, reference: str | None) -> None:
    """A fixed reference must be perpendicular to a fixed axis: the angle is measured in the plane
    normal to the axis (a moving pair of vectors is the spec's to keep perpendicular)."""
    if axis is None or reference is None:
        return
    u, r = (ctx.vectors[n].get("fixed") for n in (axis, reference))
    if not (isinstance(u, list) and isinstance(r, list) and all(isinstance(x, (int, float)) for x in u + r)):
        return
    u, r = np.asarray(u, float), np.asarray(r, float)
    nu, nr = np.linalg.norm(u), np.linalg.norm(r)
    if nu > 0 and nr > 0 and abs(u @ r) > 1e-9 * nu * nr:
        ctx.fail("reference", f"{reference!r} is not perpendicular to the axis {axis!r} (angle "
                 f"{np.degrees(np.arccos(np.clip(u @ r / (nu * nr), -1, 1))):.6g} deg): the angle is "
                 "measured in the plane normal to the axis")
