"""Assembly of a design over all its precision points, and continuous sweeps of its motion.

Generic machinery of the motion strategy (:mod:`synth.strategies.motion`), for any mechanism driven by a
``coordinate`` drive (a suspension's wheel-centre height, a slider's stroke):

* :func:`drive_values` — the drive value each precision point asks for;
* :func:`configuration_constraints` — the constraints that describe one configuration;
* :func:`sweep_travel` — a continuous sweep from a reference pose both ways (branch jumps refused);
* :func:`assemble` — Newton for all precision points at once (one block-diagonal sparse system);
* :func:`kinematic_poses` — the configurations at every precision point on the motion through a
  reference pose (sweep, interpolate, assemble);
* :func:`design_from_pose` — the design variables a configuration implies.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.batch import sorted_unique
from ..core.constraints import KINDS, describes_configuration
from ..core.constraints.position import Position
from ..core.errors import SpecError
from ..core.model import Entity, Model
from ..core.problem import Problem
from ..core.reuse import compile_model
from ..solvers.common import normal_step
from ..solvers.front import solve
from ..solvers.newton import newton
from .kinematics import Analysis, Drive

Coords = dict[str, list[float]]

ANALYSIS_KEYS = {"reference", "start", "motion_check", "camber_target_deg", "camber_tolerance_deg",
                 "lateral_tolerance", "min_rod_clearance", "rod_length_ratio", "branch_tolerance",
                 "sweep_step", "poses"}


def coordinate_drive(model: Model) -> Drive:
    """The model's ``[drive]``, which must be a ``coordinate`` drive here."""
    meta = model.meta.get("drive")
    if not meta:
        raise SpecError("drive", "missing: the motion strategy sweeps the declared input")
    if meta.get("kind") != "coordinate":
        raise SpecError("drive.kind", f"the motion strategy needs a 'coordinate' drive (e.g. the "
                        f"wheel-centre height), got {meta.get('kind')!r}")
    return Drive.from_meta(meta)


def analysis_config(model: Model) -> dict[str, Any]:
    """The ``[analysis]`` section, checked."""
    cfg = dict(model.meta.get("analysis", {}))
    for k in cfg:
        if k not in ANALYSIS_KEYS:
            raise SpecError(f"analysis.{k}", f"unknown field; allowed: {', '.join(sorted(ANALYSIS_KEYS))}")
    if cfg.get("start", "spec") not in ("spec", "kinematic"):
        raise SpecError("analysis.start", f"expected 'spec' or 'kinematic', got {cfg['start']!r}")
    if cfg.get("poses", "unknowns") not in ("unknowns", "analysis"):
        raise SpecError("analysis.poses", f"expected 'unknowns' or 'analysis', got {cfg['poses']!r}")
    ref = cfg.get("reference")
    if ref is not None and str(ref) not in model.precision_points:
        raise SpecError("analysis.reference", f"unknown precision point {ref!r}")
    return cfg


def position_targets(problem: Problem, point: str, axis: int) -> dict[str, float]:
    """Targets a ``position`` row sets for coordinate ``axis`` of ``point``, per precision point."""
    z = problem.z(problem.x0)
    out: dict[str, float] = {}
    for inst in problem.instances + problem.checks:
        if isinstance(inst.kind, Position) and inst.fields.get("point") == point \
                and axis in inst.kind.components:
            j = inst.kind.components.index(axis)
            for label, v in zip(inst.rows, z[inst.index[1][:, j]]):
                out[label] = float(v)
    return out


def drive_values(model: Model, problem: Problem | None = None) -> dict[str, float]:
    """Drive value of every precision point for a ``coordinate`` drive (e.g. the wheel-centre
    height of a suspension): the driven coordinate's ``position`` target if a row sets it, else
    its prescribed / initial value."""
    drive = coordinate_drive(model)
    problem = problem or Problem.from_model(model)
    axis = "xyz".index(drive.axis)
    coords = problem.coordinates(problem.x0)
    vals = {p: float(coords[p][drive.point][axis]) for p in model.precision_points}
    vals.update(position_targets(problem, drive.point, axis))
    return vals


def reference_point(model: Model, travel: dict[str, float]) -> str:
    """``[analysis] reference``, else the precision point whose drive value is nearest 0."""
    ref = model.meta.get("analysis", {}).get("reference")
    if ref is not None:
        return str(ref)
    return min(model.precision_points, key=lambda p: abs(travel[p]))


def configuration_constraints(model: Model) -> list:
    """The constraints that describe one configuration of the mechanism (kinematic analysis):
    geometric ones at every configuration, without the handedness rows — a rigid body cannot turn
    into its mirror image along a continuous motion, so there ``triple`` is a redundant equation
    whose design value is only as consistent with the body's other constants as the synthesis
    tolerance (and would then refuse to assemble)."""
    return [c for c in model.constraints
            if describes_configuration(KINDS[c.kind], c.fields, c.at)
            and not KINDS[c.kind].invariant_along_motion]


def analysis(model: Model, design: dict[str, float], pose: Coords) -> Analysis:
    """:class:`synth.analysis.kinematics.Analysis` of ``model`` (drive from ``[drive]``) at ``design``."""
    # Analysis builds its own model from this one and only reads it: a shallow copy with the
    # configuration's constraints will do
    m = copy.copy(model)
    m.constraints = configuration_constraints(model)
    return Analysis(m, design, pose, Drive.from_meta(model.meta["drive"]))


@dataclass
class Travel:
    """A continuous sweep of the wheel travel: entity coordinates per station (valid where ok)."""

    values: np.ndarray                      # (K,) drive values, ascending
    coords: dict[str, np.ndarray]           # entity -> (K, dim)
    ok: np.ndarray                          # (K,) bool
    message: str
    reference_value: float
    reference_moved: float                  # how far assembling moved the reference pose

    def at(self, k: int) -> Coords:
        return {n: [float(v) for v in c[k]] for n, c in self.coords.items()}


def _entity_arrays(an: Analysis, Q: np.ndarray) -> dict[str, np.ndarray]:
    """Entity coordinates ``(K, dim)`` from analysis unknowns ``Q`` ``(K, nx)`` (vectorised)."""
    p = an.problem
    Z = p.z_rows(Q)
    return {n: Z[:, ix[0]] for n, ix in p.layout.entity_index.items()}


def sweep_travel(model: Model, design: dict[str, float], pose: Coords, values: np.ndarray,
                 reference_value: float | None = None) -> Travel:
    """Sweep continuously from ``pose`` (assembled at its own drive value) up through the values
    above it and down through those below; a branch jump or limit position stops that side."""
    an = analysis(model, design, pose)
    v0 = an.drive.value(pose) if reference_value is None else reference_value
    q0, ok0 = an.solve(v0, an.q0)
    values = sorted_unique(np.append(np.asarray(values, float), v0))
    K = len(values)
    Q = np.full((K, an.problem.nx), np.nan)
    ok = np.zeros(K, bool)
    moved = float(np.abs(q0 - an.q0).max()) if ok0 else math.inf
    messages = []
    if not ok0:
        return Travel(values, _entity_arrays(an, Q), ok, f"the reference pose does not assemble "
                      f"at drive {v0:.6g}", v0, moved)
    k0 = int(np.searchsorted(values, v0))
    Q[k0], ok[k0] = q0, True
    for idx in (np.arange(k0 + 1, K), np.arange(k0 - 1, -1, -1)):
        if idx.size == 0:
            continue
        s = an.sweep(values[idx], q_start=q0, value_start=v0)
        Q[idx[s.ok]], ok[idx[s.ok]] = s.q[s.ok], True
        if not s.complete:
            messages.append(s.message)
    return Travel(values, _entity_arrays(an, Q), ok, "; ".join(messages) or "complete", v0, moved)


def _frozen_model(model: Model, design: dict[str, float], travel: dict[str, float],
                  seeds: dict[str, Coords]) -> Model:
    """Kinematic analysis of every precision point at once: the design held, prescribed entities
    moving, one driver row per precision point (its travel), seeded from ``seeds``."""
    m = Model(model.dim, list(model.precision_points), name=f"{model.name}:assembly")
    for e in model.entities.values():
        if e.kind == "fixed":
            m.entities[e.name] = Entity(e.name, e.vector, "fixed", value=list(e.value or []))
        else:
            m.entities[e.name] = Entity(e.name, e.vector, "moving", initial={
                p: np.asarray(seeds[p][e.name], float) for p in model.precision_points})
    for v in model.design.values():
        m.design_variable(v.name, design.get(v.name, v.value), fixed=True)
    m.constraints = configuration_constraints(model)
    drive = model.meta["drive"]
    m.add("coordinate", label="drive", point=drive["point"], axis=drive.get("axis", "z"),
          value={p: float(travel[p]) for p in model.precision_points})
    return m


def assemble(model: Model, design: dict[str, float], travel: dict[str, float],
             seeds: dict[str, Coords], tol: float = 1e-12,
             max_iter: int = 20) -> tuple[dict[str, Coords], bool]:
    """Newton-Raphson for all precision points together (block-diagonal sparse system): the
    configurations of ``design`` at each precision point's travel nearest to ``seeds``."""
    p = compile_model(_frozen_model(model, design, travel, seeds))
    x = p.x0.copy()
    scale = max(float(np.abs(p.z(x)).max()), 1.0)

    def step(x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, None]:
        J = p.jacobian(x)
        if J.shape[0] == J.shape[1]:
            import scipy.sparse.linalg as spla  # deferred: costly import, sparse path only
            return spla.spsolve(J.tocsc(), -r), None
        return normal_step(J, r)[0], None  # redundant rows: the regularised normal equations
    res = newton(p.residual, x, step, tol=tol * scale**2, max_iter=max_iter)
    return p.coordinates(res.x), res.solved


def kinematic_poses(model: Model, design: dict[str, float], reference_pose: Coords,
                    travel: dict[str, float], step: float = 0.005,
                    reference_value: float | None = None) -> tuple[dict[str, Coords], Travel]:
    """Configurations at every precision point's travel on the motion through ``reference_pose``.

    A continuous sweep at stations ``step`` apart (branch jumps refused) gives the motion; each
    precision point is seeded by linear interpolation between stations and assembled (all at
    once), so no loop runs over the precision points.
    """
    pps = model.precision_points
    tv = np.array([travel[p] for p in pps])
    lo, hi = float(tv.min()), float(tv.max())
    n = max(int(math.ceil((hi - lo) / step)), 1)
    stations = np.linspace(lo, hi, n + 1)
    v0 = float(Drive.from_meta(model.meta["drive"]).value(reference_pose)) \
        if reference_value is None else reference_value
    tr = sweep_travel(model, design, reference_pose, stations, v0)
    seeds = _interpolate(tr, tv, pps)
    poses, _ = assemble(model, design, travel, seeds)
    return poses, tr


def _interpolate(tr: Travel, tv: np.ndarray, pps: list[str]) -> dict[str, Coords]:
    """Entity coordinates at drive values ``tv`` by linear interpolation along a sweep."""
    good = tr.ok
    v = tr.values[good]
    out: dict[str, Coords] = {p: {} for p in pps}
    for name, c in tr.coords.items():
        cg = c[good]
        cols = np.stack([np.interp(tv, v, cg[:, j]) for j in range(cg.shape[1])], axis=1)
        for i, p in enumerate(pps):
            out[p][name] = cols[i].tolist()
    return out


def design_from_pose(model: Model, pose: Coords, pp: str | None = None) -> dict[str, float]:
    """The design variables a configuration implies ("rebuild the mechanism from a pose").

    Every entity is held at ``pose``; the geometric equations of precision point ``pp`` (default
    the first) are solved for the free design variables by Gauss-Newton from their spec values
    (rod lengths, knuckle constants, local coordinates; lengths keep the sign they start with)."""
    pp = pp or model.precision_points[0]
    m = Model(model.dim, [pp], name=f"{model.name}:rebuild")
    for e in model.entities.values():
        if e.kind == "fixed":
            m.entities[e.name] = Entity(e.name, e.vector, "fixed", value=list(e.value or []))
        else:
            m.entities[e.name] = Entity(e.name, e.vector, "prescribed",
                                        initial={pp: np.asarray(pose[e.name], float)})
    m.design = copy.deepcopy(model.design)
    m.constraints = configuration_constraints(model)
    p = Problem.from_model(m)
    res = solve(p, method="gn", step_fraction=0.0, line_search_points=1, max_iter=50)
    if not res.solved or res.objective_final > 1e-20:
        raise ValueError(f"the pose does not determine a consistent design: {res.message}, "
                         f"ΦᵀΦ = {res.objective_final:.3g}")
    return res.design


# ---------------------------------------------------------------------------------------------
# motion check
# ---------------------------------------------------------------------------------------------
