"""A fixed point on a line carried by one body (a MacPherson strut) as MuJoCo bodies and joints.

The natural-coordinate constraint is a point-on-line pair: a ``collinear`` of two segments with
one fixed point among their ends, or a ``point_on_line``, where the point on the line is fixed in
the world (the strut's top mount) and every entity of the line belongs to one moving rigid group (the upright
carrying the strut clamp and a second point of the strut axis: the lower ball joint, or a derived
point for an offset strut). It removes two degrees of freedom from the
body. MuJoCo has no such pair, so the export builds what the hardware is: a strut body hung from
the world by a ``ball`` at the fixed point, a ``slide`` along the line (the strut's own axis, which
need not pass through the lower ball joint: an offset strut; after the ball, so it
slides along the rotated line: MuJoCo applies a body's joints in order), and the strut welded to
the body that carries the line (the damper tube clamped to the upright).

Why a weld and not two ``connect`` s at two points of the line: the strut body has 4 degrees of
freedom (ball 3 + slide 1); the weld's 6 rows remove those 4 and 2 of the body, every row
independent, nothing left free, and the slide's value is then the strut's length change (where a
spring-damper would act). Two connects also give 6 rows, but one is redundant (the distance
between the two points is the same on both bodies) and the strut's spin about its own axis is left
with no stiffness. MuJoCo settles both equally here (measured on the MacPherson, ±150 mm, 41
stations: 245 steps, equality violation ≤ 4e-16, solver agreement ~1e-13 deg / mm for either),
so the choice is the model with no redundant row and no free mode: the clamp as it is built.

The reverse case, a moving point on a line fixed in the world, is a slide on the world and is
handled in :func:`mjcf_export.export._representation` (``lines``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from natsynth.synth.core.model import Model

from .errors import ExportError
from .kinds import parallel, point_on_line
from .text import quote
from .topology import Joint, Node, Plan

__all__ = ["Strut", "find_struts", "add_struts"]


@dataclass(frozen=True)
class Strut:
    """A point-on-line pair exported as a strut body."""

    label: str                          # the constraint
    mount: str                          # the fixed point on the line (ball joint of the strut body)
    through: str                        # a point of the body on the line
    direction: tuple[str, str] | None   # (tail, head) points of the body along the line; None: mount -> through
    carried: frozenset[str]             # every entity of the line (all on the carrying body)
    body: str                           # the rigid group carrying the line (a [[body]] name)


def _point_on_line(model: Model, c: Any) -> tuple[str, str, tuple[str, str] | None, set[str]] | None:
    """``(point on the line, a point of the line, its direction segment or None, the line's
    entities)`` of a point-on-line pair with exactly one fixed point, else None.

    Two segments ``a``, ``b`` the kind holds parallel (``collinear``, ``a × b = 0``): with the
    fixed point ``m`` in ``a = [m, p]``, ``m`` lies on the line through ``p`` along ``b`` (``b``
    may share ``p`` or not); in both segments, on the line through their other two points. A point
    the kind puts on a line (``point_on_line``): the line through ``origin`` along ``direction``
    (a segment, or a vector: then along mount -> origin in the pose).
    """
    def seg(v: Any) -> tuple[str, str] | None:
        ok = isinstance(v, list) and len(v) == 2 and all(isinstance(x, str) and "@" not in x for x in v)
        return (v[0], v[1]) if ok and all(x in model.entities and not model.entities[x].vector for x in v) else None

    def fixed(n: str) -> bool:
        return model.entities[n].kind == "fixed"

    par, pol = parallel(c), point_on_line(c)
    # in a plane a zero cross2d (three points aligned) is a slider-crank's guide
    # (export._on_line), not a strut's ball joint
    if par is not None and model.dim == 3:
        a, b = seg(par[0]), seg(par[1])
        if a is None or b is None:
            return None
        mounts = {n for n in (*a, *b) if fixed(n)}
        if len(mounts) != 1:
            return None  # two fixed points: a direction held parallel to the chassis, not a point on a line
        m = next(iter(mounts))
        if m in a and m in b:
            pa, pb = (x for x in (*a, *b) if x != m)
            return (m, pa, (pa, pb), {pa, pb}) if pa != pb else None
        own, other = (a, b) if m in a else (b, a)
        if own[0] == own[1]:
            return None
        partner = own[1] if own[0] == m else own[0]
        return m, partner, other, {partner, *other}
    if pol is not None:
        p, o, d = pol
        if not (isinstance(p, str) and isinstance(o, str) and p in model.entities and o in model.entities) \
                or not fixed(p) or model.entities[p].vector or model.entities[o].vector:
            return None
        if isinstance(d, str) and d in model.entities and model.entities[d].vector:
            return p, o, None, {o, d}
        if seg(d) is not None:
            return p, o, seg(d), {o, *seg(d)}
    return None


def find_struts(model: Model, bodies: list[tuple[str, list[str]]], lost: list[str]
                ) -> tuple[list[Strut], list[str]]:
    """The constraints of ``lost`` (labels MuJoCo would not enforce) that are a fixed point on a
    line carried by one moving body, as struts; and the labels left unrepresented.

    ``bodies`` are the export's rigid groups (:func:`mjcf_export.export._bodies`); a spec body's
    ``vectors`` count as carried by it. When several groups hold the line, the biggest carries it
    (the upright, not a rod between two of its points).
    """
    groups = {name: set(pts) for name, pts in bodies}
    for b in model.meta.get("body", []):
        if str(b["name"]) in groups:
            groups[str(b["name"])] |= set(b.get("vectors", []))
    by_label = {c.label: c for c in model.constraints}
    struts: list[Strut] = []
    left: list[str] = []
    for label in lost:
        c = by_label.get(label)
        found = _point_on_line(model, c) if c is not None and c.at is None else None
        if found is not None:
            mount, through, direction, carried = found
            carriers = [n for n, g in groups.items() if carried <= g and mount not in g]
            moving = any(not model.entities[n].vector and model.entities[n].kind != "fixed" for n in carried)
            if carriers and moving:
                body = max(carriers, key=lambda n: len(groups[n]))  # max keeps the first of a tie: spec order
                struts.append(Strut(label, mount, through, direction, frozenset(carried), body))
                continue
        left.append(label)
    return struts, left


def add_struts(pl: Plan, struts: list[Strut], coords: dict[str, np.ndarray]) -> None:
    """Add each strut to the plan: a body ``strut@MOUNT`` on the world with a ball at the mount and
    a slide along the line, and a weld ``(("strut", name), strut node, carrier node)`` in ``pl.welds``.

    The slide axis is the line's direction in the written (assembled) pose, pointing from the
    mount toward the body. Raises :class:`ExportError` when the carrier is not a MuJoCo body
    (a two-point rod written as a tendon has no frame to weld to) or the line has no direction in
    the pose.
    """
    scale = max((float(np.abs(c).max()) for c in coords.values()), default=1.0) or 1.0
    by_name = {n.name: n for n in pl.nodes}
    for s in struts:
        carrier = by_name.get(s.body)
        if carrier is None:
            raise ExportError(f"constraint {quote(s.label)}: the line of point {quote(s.mount)} is carried by "
                              f"{quote(s.body)}, which is written as a tendon (a two-point rod), so there is "
                              "no body to fix the strut to: pass rods='body'")
        tail, head = s.direction or (s.mount, s.through)
        axis = coords[head] - coords[tail]
        if axis @ (coords[s.through] - coords[s.mount]) < 0:
            axis = -axis  # from the mount toward the body: a positive slide lengthens the strut
        n = float(np.linalg.norm(axis))
        if not n > 1e-9 * scale:
            raise ExportError(f"constraint {quote(s.label)}: the line through {quote(s.mount)} has no direction "
                              "in the pose (its points coincide), so the strut has no axis to slide along")
        node = Node(f"strut@{s.mount}", [s.mount], coords[s.mount].copy(), held={s.mount},
                    attached=f"world at {s.mount} (strut {s.label}: ball, slide along the line, welded to "
                             f"{s.body})")
        node.joints = [Joint("ball", "ball"), Joint("slide", "slide", axis / n)]
        pl.roots.append(node)
        pl.nodes.append(node)
        pl.welds.append((("strut", node.name), node, carrier))
        pl.notes.append(f"strut {quote(node.name)} from constraint {quote(s.label)} (point {s.mount} on a line "
                        f"of body {quote(s.body)})")
