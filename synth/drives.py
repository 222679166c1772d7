"""The driver equation of kinematic analysis, one per drive kind, and the drive's radius.

A crank (planar) is an ``angle2d`` row, a spatial revolute drive a ``joint_angle`` row about its
axis, a prismatic drive a ``joint_slide`` row along its line, a coordinate drive a ``coordinate``
row; each sets the design variable ``var`` (the drive value). The radius of an angle row is the
design's, not the pose's: a least-squares design's poses need not have it exactly, and a driver
that disagrees with the arm's own constraint would not assemble.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .kinematics import Drive
    from .model import Model


def _value(v: Any, model: Model, design: dict[str, float]) -> float | None:
    if isinstance(v, str):
        return float(design.get(v, model.design[v].value)) if v in model.design else None
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def drive_radius(drive: Drive, model: Model, design: dict[str, float]) -> float | None:
    """The arm length of an angle drive in the design: the ``distance`` between pivot and point
    (planar) or the radius of the point's ``point_on_circle`` about the pivot (spatial); its
    literal or its design variable's value in ``design``. None when there is none."""
    if not drive.rotary:
        return None
    ends = {drive.point, drive.pivot}
    for c in model.constraints:
        if c.at is not None:
            continue
        pts = c.fields.get("points")
        if c.kind == "distance" and isinstance(pts, list) and set(pts) == ends:
            return _value(c.fields.get("length"), model, design)
        if c.kind == "point_on_circle" and c.fields.get("point") == drive.point \
                and c.fields.get("centre") == drive.pivot:
            return _value(c.fields.get("radius"), model, design)
    return None


def is_input(target: dict[str, Any], drive: Drive | None) -> bool:
    """Whether a row's target (:meth:`synth.constraints.base.ConstraintKind.target`) is the drive's
    own variable (a crank's angle, a driven pair's angle or slide): the input of the mechanism,
    not a requirement on it."""
    if drive is None or target.get("origin") != drive.pivot or target["point"] != drive.point:
        return False
    return (target["kind"] == "angle" and drive.rotary) or (target["kind"] == "slide" and drive.kind == "prismatic")


def input_instances(problem: Any) -> list[bool]:
    """Per constraint instance of ``problem``: whether its rows are the drive's own variable
    (:func:`is_input`); every False without a drive."""
    from .kinematics import Drive

    meta = problem.model.meta.get("drive")
    if not isinstance(meta, dict) or "point" not in meta:
        return [False] * len(problem.instances)
    drive = Drive.from_meta(meta)
    z = problem.z(problem.x0)
    out = []
    for inst in problem.instances:
        t = inst.kind.target(inst.fields, inst.index, 0, z) if inst.n_rows else None
        out.append(t is not None and is_input(t, drive))
    return out


def fixed_values(model: Model, design: dict[str, float]) -> dict[str, list[float]]:
    """Coordinates of the fixed entities (design-variable components take ``design``'s values)."""
    return {n: [float(design.get(x, model.design[x].value)) if isinstance(x, str) else float(x) for x in e.value]
            for n, e in model.entities.items() if e.kind == "fixed"}


def add_drive_row(m: Model, model: Model, design: dict[str, float], pose: dict[str, list[float]],
                  drive: Drive, var: str) -> None:
    """Add to the analysis model ``m`` the row that sets ``drive`` to the design variable ``var``."""
    coords = {**fixed_values(model, design), **pose}
    if drive.rotary:
        length = drive.radius(model, design)
        if length is None:
            d = np.subtract(coords[drive.point], coords[drive.pivot])
            if drive.kind == "revolute":  # the arm's distance from the axis
                u = np.asarray(coords[drive.vector], float)
                d = d - (d @ u) * u
            length = float(np.linalg.norm(d))
        if drive.kind == "crank":
            m.add("angle2d", label="drive", point=drive.point, origin=drive.pivot, length=length, angle=var)
        else:
            m.add("joint_angle", label="drive", point=drive.point, centre=drive.pivot, axis=drive.vector,
                  reference=drive.reference, radius=length, angle=var)
    elif drive.kind == "prismatic":
        m.add("joint_slide", label="drive", point=drive.point, origin=drive.pivot, axis=drive.vector, value=var)
    else:
        m.add("coordinate", label="drive", point=drive.point, axis=drive.axis, value=var)
