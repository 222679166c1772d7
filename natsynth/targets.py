"""The design requirements of a spec, one measurable target per precision point.

Every functional requirement becomes a :class:`Target` that a run measures on MuJoCo's own sites
at that precision point's input: a prescribed point (rigid-body guidance / path by elimination), a
``position`` row on a point (path generation, guidance, any subset of axes), an ``angle2d`` row
other than the input itself (function generation). A requirement MuJoCo cannot measure (a
``position`` row on a unit vector: MuJoCo has no site for a vector) is measured on the solver's
continuous sweep instead, and the check line says so. All values come from the spec (and the
design, where a target is a design variable), none from the solver's poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from synth.kinematics import Drive
from synth.model import Model
from synth.problem import Problem


@dataclass
class Target:
    """One requirement at one precision point.

    ``kind``: ``"position"`` (``point``'s coordinates ``components`` equal ``value``, length unit)
    or ``"angle"`` (planar angle of ``point − origin`` equals ``value``, degrees). ``tolerance``
    is the spec's own (in the target's unit) or None (the run's default applies)."""

    precision_point: str
    label: str
    kind: str
    point: str
    value: np.ndarray
    components: tuple[int, ...] = (0, 1, 2)
    origin: str | None = None
    tolerance: float | None = None
    vector: bool = False
    meta: dict = field(default_factory=dict)

    def describe(self) -> str:
        if self.kind == "angle":
            return f"{self.label}: angle {self.origin}→{self.point} = {float(self.value[0]):.6g} deg"
        axes = "".join("xyz"[c] for c in self.components)
        vals = ", ".join(f"{v:.6g}" for v in self.value)
        return f"{self.label}: {self.point}.{axes} = ({vals})"

    def measured(self, coords: dict[str, np.ndarray]) -> np.ndarray:
        """The quantity itself on ``coords``: the angle (deg) or the coordinates ``components``."""
        p = np.asarray(coords[self.point], float)
        if self.kind == "angle":
            d = p - np.asarray(coords[self.origin], float)
            return np.array([math.degrees(math.atan2(d[1], d[0]))])
        return p[list(self.components)]

    def error(self, coords: dict[str, np.ndarray]) -> float:
        """|measured − target| in the target's unit (length, or degrees for an angle)."""
        got = self.measured(coords)
        if self.kind == "angle":
            return abs(math.remainder(float(got[0]) - float(self.value[0]), 360.0))
        return float(np.linalg.norm(got - self.value))


def _z(problem: Problem, design: dict[str, float]) -> np.ndarray:
    """The extended vector of ``problem`` with the design's values (targets that are design
    variables take the synthesised value)."""
    x = problem.x0.copy()
    for name, i in problem.layout.design_index.items():
        if i < problem.nx and name in design:
            x[i] = design[name]
    return problem.z(x)


def precision_targets(model: Model, design: dict[str, float], drive: Drive | None = None,
                      problem: Problem | None = None) -> dict[str, list[Target]]:
    """Every functional target of ``model`` per precision point (the input's own ``angle2d`` row
    of a crank drive is the drive value, not a target). ``problem``: ``model`` compiled, if the
    caller has it (compiling thousands of precision points is not free)."""
    problem = problem or model.compile()
    z = _z(problem, design)
    out: dict[str, list[Target]] = {p: [] for p in model.precision_points}
    tols = {c.label: getattr(c, "tolerance", None) for c in model.constraints}
    for inst in problem.instances + problem.checks:
        name = inst.kind.name
        for r, pp in enumerate(inst.rows):
            if pp not in out:
                continue  # a row that ties precision points together: the solver's equation only
            if name == "position":
                point = inst.fields.get("point")
                ent = model.entities.get(point)
                if ent is None:
                    continue
                comps = tuple(inst.kind.components)
                out[pp].append(Target(pp, inst.label, "position", point, z[inst.index[1][r]],
                                      comps, tolerance=tols.get(inst.label), vector=ent.vector))
            elif name == "angle2d":
                point, origin = inst.fields.get("point"), inst.fields.get("origin")
                if drive is not None and drive.kind == "crank" and point == drive.point \
                        and origin == drive.pivot:
                    continue
                deg = math.degrees(float(z[inst.index[3][r, 0]]))
                out[pp].append(Target(pp, inst.label, "angle", point, np.array([deg]), (0, 1),
                                      origin=origin, tolerance=tols.get(inst.label)))
    for n, e in model.entities.items():
        if e.kind == "prescribed" and not e.vector:
            for pp in model.precision_points:
                v = np.asarray(e.initial[pp], float)
                out[pp].append(Target(pp, f"prescribed {n}", "position", n, v,
                                      tuple(range(model.dim))))
    return out


def crank_input(model: Model, design: dict[str, float], drive: Drive,
                problem: Problem | None = None) -> dict[str, float]:
    """The crank angle (rad) each precision point prescribes (its ``angle2d`` row on the driven
    point about the pivot), where the spec prescribes one."""
    problem = problem or model.compile()
    z = _z(problem, design)
    out: dict[str, float] = {}
    for inst in problem.instances + problem.checks:
        if inst.kind.name == "angle2d" and inst.fields.get("point") == drive.point \
                and inst.fields.get("origin") == drive.pivot:
            for r, pp in enumerate(inst.rows):
                out[pp] = float(z[inst.index[3][r, 0]])
    return out
