"""Prismatic pair: a cylindrical pair that cannot turn. The child's point stays on the parent's
line (``point_on_line``); a child of more than one point must also keep its orientation:
``lock = [parent vector, child vector]`` whose dot product stays ``lock_value`` (paper §2: the
bodies share the line's direction and fix the angle of a second pair of vectors; in a plane the
child shares no vector, so the lock is the planar angle of a child vector). A one-point child (a
slider block carrying a pin) needs no lock. MuJoCo: one slide along the axis."""

from __future__ import annotations

from typing import Any

from .base import Context, JointDecl, JointKind
from .cylindrical import line_pair


class Prismatic(JointKind):
    name = "prismatic"
    fields = ("point", "origin", "axis", "displacement", "tolerance", "weight", "lock", "lock_value")
    variable = "slide"
    one_point_child = True

    @classmethod
    def expand(cls, ctx: Context, decl: JointDecl) -> list[dict[str, Any]]:
        out = line_pair(ctx, decl)
        others = [p for p in ctx.body_points(decl.child) if p != decl.point]
        lock = ctx.get("lock")
        if lock is None:
            if others or ctx.has("lock_value"):
                ctx.fail("lock", f"body {decl.child!r} has points besides {decl.point!r} "
                         f"({', '.join(others)}): a prismatic pair must keep its orientation; give "
                         "lock = [parent vector, child vector] and lock_value (their dot product)"
                         if others else "give lock with lock_value")
            return out
        if not isinstance(lock, list) or len(lock) != 2:
            ctx.fail("lock", f"expected [parent vector, child vector], got {lock!r}")
        vp = ctx.vector("lock", lock[0])
        vc = ctx.vector("lock", lock[1])
        ctx.held_by(vp, decl.parent, "lock", vector=True)
        ctx.held_by(vc, decl.child, "lock", vector=True)
        if not ctx.has("lock_value"):
            ctx.fail("lock_value", "missing (the dot product of the lock vectors)")
        out.append({"kind": "dot", "label": f"{decl.name}:lock", "a": vp, "b": vc, "value": ctx.get("lock_value")})
        return out
