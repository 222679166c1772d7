"""The bodies of the MuJoCo tree the exporter plans (:mod:`mjcf_export.topology`) and writes
(:mod:`mjcf_export.writer`): a body with its joints to its parent. Data only, below every module
that reads it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Joint:
    """A joint of a body, at the body origin. ``axis`` is a world (= local) unit vector."""

    kind: str                      # "hinge", "ball" or "slide"
    role: str                      # name suffix ("hinge", "ball", "slide_x", ...) or "drive"
    axis: np.ndarray | None = None
    ref: float = 0.0               # joint value of the written pose (rad or length)


@dataclass(eq=False)  # identity semantics: nodes are dict keys
class Node:
    """One MuJoCo body (world-aligned frame with origin ``origin`` in world coordinates)."""

    name: str                      # spec body name (``slider@P`` for a slider of point P)
    points: list[str]
    origin: np.ndarray
    parent: Node | None = None     # None: child of the world
    joints: list[Joint] = field(default_factory=list)
    held: set[str] = field(default_factory=set)  # points made coincident by the joint to the parent
    children: list[Node] = field(default_factory=list)
    attached: str = ""             # how it was attached (for the plan's description)
    slider: bool = False           # a one-point slider body made from coordinate constraints
    depth: int = 1                 # nesting level below the world (children of the world: 1)
