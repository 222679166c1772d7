"""Joint kinds: one module per kinematic pair, registered in :data:`JOINTS` by name.

:func:`expand_joints` turns a spec's ``[[joint]]`` tables into natural-coordinate constraints
(appended to ``[[constraint]]``), the checked declarations the exporter reads (``meta["joint"]``)
and, for ``[drive] kind = "joint"``, the drive table of the pair's variable.
"""

from __future__ import annotations

import copy
from typing import Any

from ...core.errors import SpecError
from ...core.model import check_name
from .base import COMMON, GROUND, Context, JointDecl, JointKind
from .cylindrical import Cylindrical
from .prismatic import Prismatic
from .revolute import Revolute
from .spherical import Spherical
from .universal import Universal

JOINTS: dict[str, type[JointKind]] = {k.name: k for k in (Revolute, Prismatic, Cylindrical, Spherical, Universal)}

__all__ = ["GROUND", "JOINTS", "JointDecl", "JointKind", "expand_joints"]


def expand_joints(doc: dict[str, Any]) -> tuple[dict[str, Any], list[JointDecl]]:
    """A copy of the parsed spec with every ``[[joint]]`` expanded (``doc`` unchanged when it has
    none), and the declarations. Errors name ``joint[i].field``."""
    joints = doc.get("joint")
    if joints is None:
        return doc, []
    if not isinstance(joints, list) or not joints:
        raise SpecError("joint", "expected [[joint]] entries")
    doc = copy.deepcopy(doc)
    cons = doc.setdefault("constraint", [])
    if not isinstance(cons, list):
        raise SpecError("constraint", "expected [[constraint]] entries")
    decls: list[JointDecl] = []
    for i, j in enumerate(joints):
        where = f"joint[{i}]"
        if not isinstance(j, dict):
            raise SpecError(where, "expected a table")
        kind = j.get("kind")
        if kind not in JOINTS:
            raise SpecError(f"{where}.kind", f"expected one of {', '.join(JOINTS)}, got {kind!r}")
        cls = JOINTS[kind]
        for f in j:
            if f not in cls.fields and f not in COMMON:
                raise SpecError(f"{where}.{f}", f"unknown field for a {kind} joint; allowed: "
                                f"{', '.join(COMMON + cls.fields)}")
        if "name" not in j:
            raise SpecError(f"{where}.name", "missing")
        name = check_name(j["name"], f"{where}.name", "joint name")
        if "@" in name or ":" in name:
            raise SpecError(f"{where}.name", f"bad name {name!r} (no '@' or ':')")
        if any(d.name == name for d in decls):
            raise SpecError(f"{where}.name", f"joint {name!r} is declared twice")
        ctx = Context(doc, i, j)
        bodies = j.get("bodies")
        if not isinstance(bodies, list) or len(bodies) != 2 or not all(isinstance(b, str) for b in bodies):
            raise SpecError(f"{where}.bodies", f"expected [parent, child] body names ('{GROUND}' for the "
                            f"fixed frame), got {bodies!r}")
        for b in bodies:
            if b != GROUND and b not in ctx.bodies:
                raise SpecError(f"{where}.bodies", f"unknown body {b!r}; declare it in [[body]] or use "
                                f"'{GROUND}'")
        if bodies[0] == bodies[1]:
            raise SpecError(f"{where}.bodies", f"joins body {bodies[0]!r} to itself")
        if bodies[1] == GROUND:
            raise SpecError(f"{where}.bodies", f"the child is '{GROUND}': write [\"{GROUND}\", "
                            f"\"{bodies[0]}\"] (parent first)")
        parent = bodies[0]
        if parent != GROUND and all(ctx.fixed(p) for p in ctx.body_points(parent)):
            parent = GROUND  # a [[body]] of fixed points only is part of the fixed frame
        if all(ctx.fixed(p) for p in ctx.body_points(bodies[1])) and bodies[1] != GROUND:
            raise SpecError(f"{where}.bodies", f"body {bodies[1]!r} has only fixed points: it cannot move "
                            "on a joint")
        decl = JointDecl(name, kind, parent, bodies[1])
        rows = cls.expand(ctx, decl)
        labels = {c.get("label") for c in cons if isinstance(c, dict)}
        for r in rows:
            if r["label"] in labels:
                raise SpecError(f"{where}.name", f"its constraint label {r['label']!r} is already used")
            decl.constraints.append(r["label"])
        cons.extend(rows)
        decls.append(decl)
    doc["drive"] = _joint_drive(doc.get("drive"), decls)
    return doc, decls


def _joint_drive(drive: Any, decls: list[JointDecl]) -> Any:
    """``[drive] kind = "joint", joint = NAME``: the drive table of the pair's variable (a planar
    revolute on ground is a crank; a spatial one a ``revolute`` drive about its axis; a prismatic
    or cylindrical pair a ``prismatic`` drive along its line)."""
    if not isinstance(drive, dict) or drive.get("kind") != "joint":
        return drive
    allowed = {"kind", "joint", "range_deg", "range"}
    for k in drive:
        if k not in allowed:
            raise SpecError(f"drive.{k}", f"unknown field for a joint drive; allowed: {', '.join(sorted(allowed))}")
    name = drive.get("joint")
    decl = next((d for d in decls if d.name == name), None)
    if decl is None:
        raise SpecError("drive.joint", f"unknown joint {name!r}; declared: {', '.join(d.name for d in decls)}")
    var = JOINTS[decl.kind].variable
    if var is None:
        raise SpecError("drive.joint", f"a {decl.kind} joint has no single variable to drive")
    if decl.parent != GROUND:
        raise SpecError("drive.joint", f"joint {name!r} joins two moving bodies; a drive turns or slides a "
                        f"body relative to '{GROUND}'")
    rng = {k: drive[k] for k in ("range_deg", "range") if k in drive}
    if var == "angle":
        if "range" in rng:
            raise SpecError("drive.range", "a revolute drive's range is range_deg")
        if decl.axis is None:  # planar: the crank drive
            return {"kind": "crank", "pivot": decl.point, "point": decl.arms[0], "joint": name, **rng}
        if decl.reference is None:
            raise SpecError("drive.joint", f"joint {name!r} needs a 'reference' (the direction its angle is "
                            "measured from) to be driven")
        return {"kind": "revolute", "joint": name, "pivot": decl.point, "point": decl.arms[0],
                "vector": decl.axis, "reference": decl.reference, **rng}
    if "range_deg" in rng:
        raise SpecError("drive.range_deg", "a prismatic drive's range is range (a length)")
    return {"kind": "prismatic", "joint": name, "pivot": decl.origin, "point": decl.point,
            "vector": decl.axis, **rng}
