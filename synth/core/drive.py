"""The driven input of a mechanism (``[drive]``, :class:`Drive`): its kind and value in a
configuration, the crank's radius in a design, which constraint rows are the drive's own variable
(the input, not a requirement: the constrained least squares leaves them to the fit), its driver
equation, and the model of one configuration that kinematic analysis solves and the exporter
checks a pose against (:func:`configuration_model`). Core, because the least squares below the
analysis and the exporter beside it both need it.

A crank (planar) is an ``angle2d`` row, a spatial revolute drive a ``joint_angle`` row about its
axis, a prismatic drive a ``joint_slide`` row along its line, a coordinate drive a ``coordinate``
row; each sets the design variable ``var`` (the drive value). The radius of an angle row is the
design's, not the pose's: a least-squares design's poses need not have it exactly, and a driver
that disagrees with the arm's own constraint would not assemble.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .constraints import KINDS
from .model import Model, _has_at


@dataclass
class Drive:
    """The driven input: ``crank`` (planar: angle of point−pivot from +x, rad), ``coordinate``
    (a world coordinate of a point), or the variable of a ground pair (``[drive] kind = "joint"``,
    :mod:`synth.spec.joints`): ``revolute`` (spatial: angle of point−pivot about the unit vector
    ``vector`` from ``reference``, right-handed, rad) or ``prismatic`` ((point − pivot)·vector,
    length)."""

    kind: str
    point: str
    pivot: str | None = None
    axis: str = "z"
    vector: str | None = None
    reference: str | None = None
    joint: str | None = None

    @classmethod
    def from_meta(cls, meta: dict[str, Any]) -> Drive:
        return cls(meta["kind"], meta["point"], meta.get("pivot"), meta.get("axis", "z"),
                   meta.get("vector"), meta.get("reference"), meta.get("joint"))

    @property
    def rotary(self) -> bool:
        """An angle (rad, periodic) rather than a length."""
        return self.kind in ("crank", "revolute")

    def radius(self, model: Model, design: dict[str, float]) -> float | None:
        """The crank's length in the design (see :func:`drive_radius`)."""
        return drive_radius(self, model, design)

    def value(self, coords: dict[str, list[float]]) -> float:
        """Drive value of a configuration ``{entity: coordinates}``."""
        p = np.asarray(coords[self.point], float)
        if self.kind == "crank":
            d = p - np.asarray(coords[self.pivot])
            return math.atan2(d[1], d[0])
        if self.kind == "revolute":
            d = p - np.asarray(coords[self.pivot], float)
            u, r = np.asarray(coords[self.vector], float), np.asarray(coords[self.reference], float)
            return math.atan2(float(d @ np.cross(u, r)), float(d @ r))
        if self.kind == "prismatic":
            return float((p - np.asarray(coords[self.pivot], float)) @ np.asarray(coords[self.vector], float))
        return float(p["xyz".index(self.axis)])


def _value(v: Any, model: Model, design: dict[str, float]) -> float | None:
    if isinstance(v, str):
        return float(design.get(v, model.design[v].value)) if v in model.design else None
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def drive_radius(drive: Drive, model: Model, design: dict[str, float]) -> float | None:
    """The arm length of an angle drive in the design: the length a constraint holds between
    pivot and point (planar, a ``distance``) or the radius of the circle a constraint keeps the
    point on about the pivot (spatial, a ``point_on_circle``); its literal or its design
    variable's value in ``design``. None when there is none."""
    if not drive.rotary:
        return None
    ends = {drive.point, drive.pivot}
    for c in model.constraints:
        if c.at is not None:
            continue
        kind = KINDS[c.kind]
        rod, circle = kind.length_between(c.fields), kind.circle(c.fields)
        if rod is not None and isinstance(rod[0], list) and set(rod[0]) == ends:
            return _value(rod[1], model, design)
        if circle is not None and circle[:2] == (drive.point, drive.pivot):
            return _value(circle[2], model, design)
    return None


def is_input(target: dict[str, Any], drive: Drive | None) -> bool:
    """Whether a row's target (:meth:`synth.core.constraints.base.ConstraintKind.target`) is the drive's
    own variable (a crank's angle, a driven pair's angle or slide): the input of the mechanism,
    not a requirement on it."""
    if drive is None or target.get("origin") != drive.pivot or target["point"] != drive.point:
        return False
    return (target["kind"] == "angle" and drive.rotary) or (target["kind"] == "slide" and drive.kind == "prismatic")


def input_instances(problem: Any) -> list[bool]:
    """Per constraint instance of ``problem``: whether its rows are the drive's own variable
    (:func:`is_input`); every False without a drive."""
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


def configuration_model(model: Model, design: dict[str, float], pose: dict[str, list[float]],
                        drive: Drive | None, var: str) -> Model:
    """One configuration of ``model`` (the model kinematic analysis solves): every design variable
    held at ``design``, every entity that is not fixed an unknown starting at ``pose``, the
    constraints that describe one configuration, and the row that holds ``drive`` at ``pose``'s
    own value (the held design variable ``var``; none without a drive)."""
    m = Model(model.dim, ["0"], name=f"{model.name}:analysis")
    for e in model.entities.values():
        if e.kind == "fixed":
            m._entity(e.name, e.vector, list(e.value), None, None, f"points.{e.name}")
        else:
            m._entity(e.name, e.vector, None, list(pose[e.name]), None, f"points.{e.name}")
    for v in model.design.values():
        m.design_variable(v.name, design.get(v.name, v.value), fixed=True)
    for c in model.constraints:
        # requirements, constraints that tie precision points, or with values per precision
        # point (e.g. a branch guard) do not describe one configuration of the mechanism
        if KINDS[c.kind].functional or _has_at(c.fields) or c.at is not None \
                or any(isinstance(v, dict) for v in c.fields.values()):
            continue
        m.add(c.kind, label=c.label, **c.fields)
    if drive is not None:
        m.design_variable(var, drive.value({**fixed_values(model, design), **pose}), fixed=True)
        add_drive_row(m, model, design, pose, drive, var)
    return m
