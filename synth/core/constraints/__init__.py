"""Constraint kinds: one module per kind, registered in :data:`KINDS` by name."""

from .anchor import Anchor
from .angle import Angle
from .angle2d import Angle2D
from .base import ConstraintKind, Instance
from .collinear import Collinear
from .coordinate import Coordinate
from .cross2d import Cross2D
from .distance import Distance
from .dot import Dot
from .joint_angle import JointAngle
from .joint_slide import JointSlide
from .lincomb import LinComb
from .linedet import LineDet
from .local2d import Local2D
from .point_on_circle import PointOnCircle
from .point_on_line import PointOnLine
from .point_on_plane import PointOnPlane
from .position import Position
from .triple import Triple
from .unit import Unit

KINDS: dict[str, type[ConstraintKind]] = {
    k.name: k
    for k in (Distance, Dot, Angle, Unit, Cross2D, Collinear, LinComb, Local2D, Coordinate,
              Triple, Position, Angle2D, Anchor, LineDet, PointOnLine, PointOnPlane,
              PointOnCircle, JointAngle, JointSlide)
}

__all__ = ["KINDS", "ConstraintKind", "Instance"] + [k.__name__ for k in KINDS.values()]
