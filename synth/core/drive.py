"""The driven input of a mechanism (``[drive]``): its kind, its value in a configuration, the
crank's radius in a design, and which constraint rows are the drive's own variable (the input,
not a requirement). The analysis adds its driver row (:mod:`synth.analysis.drives`); the
constrained least squares leaves the input rows to the fit (:mod:`synth.solvers.constrained`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .constraints import KINDS

if TYPE_CHECKING:
    from .model import Model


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
