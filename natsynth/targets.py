"""The design requirements of a spec, one measurable target per precision point.

Every functional requirement becomes a :class:`Target` that a run measures on MuJoCo's own sites
at that precision point's input: a prescribed point (rigid-body guidance / path by elimination), a
``position`` row on a point (path generation, guidance, any subset of axes), an ``angle2d`` row
other than the input itself (function generation). A requirement MuJoCo cannot measure (a
``position`` row on a unit vector: MuJoCo has no site for a vector) is measured on the solver's
continuous sweep instead (a crank's precision point: the solver's analysis of the design at its
input, natsynth.checks.circuit), and the check line says so. All values come from the spec (and the
design, where a target is a design variable), none from the solver's poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from natsynth.synth.analysis.kinematics import Drive
from natsynth.synth.core.drive import is_input
from natsynth.synth.core.model import Model
from natsynth.synth.core.problem import Problem


@dataclass
class Target:
    """One requirement at one precision point.

    ``kind``: ``"position"`` (``point``'s coordinates ``components`` equal ``value``, length unit),
    ``"angle"`` (the angle of ``point − origin`` equals ``value``, degrees: planar from +x, or
    about the unit vector ``axis`` from ``reference`` in space) or ``"slide"`` ((point − origin)·axis
    equals ``value``, length unit). ``axis`` / ``reference`` are ``(entity name, value in the design)``:
    a configuration that has the entity (the solver's) uses its own, MuJoCo's sites use the value,
    which is right only for a fixed vector (``vector`` is then False). ``tolerance`` is the spec's
    own (in the target's unit) or None (the run's default applies)."""

    precision_point: str
    label: str
    kind: str
    point: str
    value: np.ndarray
    components: tuple[int, ...] = (0, 1, 2)
    origin: str | None = None
    tolerance: float | None = None
    vector: bool = False
    axis: tuple[str, np.ndarray] | None = None
    reference: tuple[str, np.ndarray] | None = None
    meta: dict = field(default_factory=dict)

    def describe(self) -> str:
        if self.kind == "angle":
            about = f" about {self.axis[0]} from {self.reference[0]}" if self.axis is not None else ""
            return f"{self.label}: angle {self.origin}→{self.point}{about} = {float(self.value[0]):.6g} deg"
        if self.kind == "slide":
            return f"{self.label}: ({self.point} − {self.origin})·{self.axis[0]} = {float(self.value[0]):.6g}"
        axes = "".join("xyz"[c] for c in self.components)
        vals = ", ".join(f"{v:.6g}" for v in self.value)
        return f"{self.label}: {self.point}.{axes} = ({vals})"

    @staticmethod
    def _vec(ref: tuple[str, np.ndarray], coords: dict[str, np.ndarray], n: int) -> np.ndarray:
        v = coords.get(ref[0])
        return np.asarray(ref[1] if v is None else v, float)[:n]

    def measured(self, coords: dict[str, np.ndarray]) -> np.ndarray:
        """The quantity itself on ``coords``: the angle (deg), the displacement or the coordinates."""
        p = np.asarray(coords[self.point], float)
        if self.kind in ("angle", "slide"):
            d = p - np.asarray(coords[self.origin], float)
            if self.kind == "slide":
                return np.array([float(d @ self._vec(self.axis, coords, len(d)))])
            if self.axis is None:
                return np.array([math.degrees(math.atan2(d[1], d[0]))])
            u, r = self._vec(self.axis, coords, 3), self._vec(self.reference, coords, 3)
            return np.array([math.degrees(math.atan2(float(d @ np.cross(u, r)), float(d @ r)))])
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
    problem = problem or Problem.from_model(model)
    z = _z(problem, design)
    out: dict[str, list[Target]] = {p: [] for p in model.precision_points}
    tols = {c.label: getattr(c, "tolerance", None) for c in model.constraints}
    moving = {n for n, e in model.entities.items() if e.kind != "fixed"}
    for inst in problem.instances + problem.checks:
        for r, pp in enumerate(inst.rows):
            if pp not in out:
                continue  # a row that ties precision points together: the solver's equation only
            t = inst.kind.target(inst.fields, inst.index, r, z)
            if t is None or is_input(t, drive):
                continue
            vecs = [t[k][0] for k in ("axis", "reference") if t.get(k) is not None]
            out[pp].append(Target(pp, inst.label, t["kind"], t["point"], np.asarray(t["value"], float),
                                  t.get("components", (0, 1)), origin=t.get("origin"),
                                  tolerance=tols.get(inst.label),
                                  vector=bool(t.get("vector")) or any(v in moving for v in vecs),
                                  axis=t.get("axis"), reference=t.get("reference")))
    for n, e in model.entities.items():
        if e.kind == "prescribed" and not e.vector:
            for pp in model.precision_points:
                v = np.asarray(e.initial[pp], float)
                out[pp].append(Target(pp, f"prescribed {n}", "position", n, v,
                                      tuple(range(model.dim))))
    return out


def unchecked(model: Model, problem: Problem | None = None) -> list[str]:
    """Labels of the functional requirements no :class:`Target` measures (a kind without
    ``target``): a run that left them out must not call the design PASS."""
    problem = problem or Problem.from_model(model)
    z = _z(problem, {})  # only whether a target exists matters, not its value
    return [inst.label for inst in problem.instances
            if inst.kind.role == "functional" and inst.kind.target(inst.fields, inst.index, 0, z) is None]


def crank_input(model: Model, design: dict[str, float], drive: Drive,
                problem: Problem | None = None) -> dict[str, float]:
    """The input angle (rad) each precision point prescribes (the drive's own angle row: a crank's
    ``angle2d``, a driven revolute's ``joint_angle``), where the spec prescribes one."""
    problem = problem or Problem.from_model(model)
    z = _z(problem, design)
    out: dict[str, float] = {}
    for inst in problem.instances + problem.checks:
        for r, pp in enumerate(inst.rows):
            t = inst.kind.target(inst.fields, inst.index, r, z)
            if t is not None and t["kind"] == "angle" and is_input(t, drive):
                out[pp] = float(np.radians(t["value"][0]))
    return out
