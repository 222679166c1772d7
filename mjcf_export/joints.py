"""Declared ``[[joint]]`` pairs (:mod:`synth.spec.joints`) as MuJoCo joints: the world geometry of each
pair in the written pose, for :func:`mjcf_export.topology.plan`.

A revolute becomes a hinge about its axis at its point, a prismatic a slide along its line, a
cylindrical a slide and a hinge on the line, a spherical a ball, a universal two hinges (the
parent's axis, then the child's: MuJoCo turns a body's later joint axes with its earlier ones).
The joint of the drive is named ``drive``; its ``ref`` is the drive value of the pose, so its
``qpos`` is the absolute drive value (the pair's angle about its axis from its reference, or its
displacement along its line).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from natsynth.synth.core.drive import Drive
from natsynth.synth.core.model import Model

from .errors import ExportError
from .text import quote

GROUND = "ground"


@dataclass
class JointGeom:
    """One declared pair in world coordinates. ``parent`` is None for ground."""

    name: str
    kind: str
    parent: str | None
    child: str
    origin: np.ndarray                       # the child's joint frame origin (world)
    joints: list[tuple[str, np.ndarray | None]]  # (hinge | slide | ball, world unit axis), parent → child
    held: set[str] = field(default_factory=set)  # points the pair makes coincident (its shared point)
    drive: bool = False
    ref: float = 0.0                         # drive value of the pose (rad or length)


def _vector(model: Model, name: str, values: dict[str, float], pose: dict[str, Any], where: str) -> np.ndarray:
    e = model.entities[name]
    if e.kind == "fixed":
        v = [values.get(x, math.nan) if isinstance(x, str) else x for x in e.value]
    else:
        v = pose.get(name)
    u = np.zeros(3)
    if v is not None:
        u[: model.dim] = np.asarray(v, float)
    n = float(np.linalg.norm(u))
    if not (math.isfinite(n) and n > 0):
        raise ExportError(f"joint {quote(where)}: axis {quote(name)} has no direction in the pose")
    return u / n


#: How MJCF represents each kinematic pair a spec declares (``[[joint]] kind``; the pair's
#: equations are synth.spec.joints'): the joints written on the child body, parent to child, each
#: (MJCF joint type, which declared axis it turns or slides along: None for a ball, "axis", or
#: "axes[0]"/"axes[1]" of a universal), and whether the pair's own variable is a slide (then its
#: point moves with the child, so it is not a shared point of the tree). The exporter's table, not
#: the spec language's: a new pair kind is exported once it has a row here.
PAIRS: dict[str, tuple[tuple[tuple[str, str | None], ...], bool]] = {
    "revolute": ((("hinge", "axis"),), False),
    "prismatic": ((("slide", "axis"),), True),
    "cylindrical": ((("slide", "axis"), ("hinge", "axis")), True),
    "spherical": ((("ball", None),), False),
    "universal": ((("hinge", "axes[0]"), ("hinge", "axes[1]")), False),
}


def joint_geometry(model: Model, values: dict[str, float], pose: dict[str, Any],
                   coords: dict[str, np.ndarray]) -> list[JointGeom]:
    """The declared pairs of ``model`` in the pose (``pose``: every entity, vectors too;
    ``coords``: point → world coordinates (3,))."""
    drive = model.meta.get("drive") or {}
    out = []
    for j in model.meta.get("joint", []):
        if j["kind"] not in PAIRS:
            raise ExportError(f"joint {j['name']!r}: no MJCF representation of a {j['kind']!r} pair "
                              f"(mjcf_export.joints.PAIRS knows {', '.join(PAIRS)})")
        mjcf, sliding = PAIRS[j["kind"]]
        axes = {"axis": j.get("axis"), "axes[0]": (j.get("axes") or [None, None])[0],
                "axes[1]": (j.get("axes") or [None, None])[1]}
        joints = []
        for typ, role in mjcf:
            if role is None:
                joints.append((typ, None))
            elif axes[role] is None:  # planar: about z
                joints.append((typ, np.array([0.0, 0.0, 1.0])))
            else:
                joints.append((typ, _vector(model, axes[role], values, pose, j["name"])))
        g = JointGeom(j["name"], j["kind"], None if j["parent"] == GROUND else j["parent"], j["child"],
                      coords[j["point"]].copy(), joints, set() if sliding else {j["point"]})
        if drive.get("joint") == j["name"]:
            g.drive = True
            full = {**{n: list(np.asarray(v, float)[: model.dim]) for n, v in coords.items()}, **pose}
            for n, e in model.entities.items():
                if e.vector and e.kind == "fixed":
                    full[n] = list(_vector(model, n, values, pose, j["name"])[: model.dim])
            g.ref = Drive.from_meta(drive).value(full)
        out.append(g)
    return out
