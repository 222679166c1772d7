"""The driver equation of kinematic analysis, one per drive kind (the drive itself, its radius
and which rows are its input: :mod:`synth.core.drive`).

A crank (planar) is an ``angle2d`` row, a spatial revolute drive a ``joint_angle`` row about its
axis, a prismatic drive a ``joint_slide`` row along its line, a coordinate drive a ``coordinate``
row; each sets the design variable ``var`` (the drive value). The radius of an angle row is the
design's, not the pose's: a least-squares design's poses need not have it exactly, and a driver
that disagrees with the arm's own constraint would not assemble.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.drive import Drive

if TYPE_CHECKING:
    from ..core.model import Model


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
