"""Wheel-suspension kinematics in natural coordinates, and synthesis that is valid on the motion.

The paper's §4.3 synthesis (rigid-body guidance of the wheel axis through three precision poses)
reaches a tiny ΦᵀΦ with a mechanism that is useless: nothing in the formulation says that the three
poses belong to one continuous motion, so the optimum puts them on different assembly modes (one
a mirror image), lets rod lengths go negative and rods collide. This module supplies what the
formulation lacks, all driven by the spec:

* **wheel measures** from natural coordinates — camber, toe, lateral / longitudinal wheel-centre
  displacement (ISO 8855, the same sign conventions as :mod:`validate.geometry`), rod-to-rod
  clearance (segment-segment distance), knuckle hardpoint moves; vectorised over configurations;
* **kinematic starting poses** — every precision pose taken from a continuous sweep of the start
  design from the reference (equilibrium) pose, instead of whatever the spec lists;
* **continuation** (§3.4) — precision points added in order of wheel travel, each stage started
  from the previous design with the new poses from a sweep of it;
* **motion check** — after solving, a continuous sweep from the reference pose must pass through
  every synthesised precision pose (same branch), and the wheel measures along it are compared
  with the targets;
* **poses by analysis** (``[analysis] poses = "analysis"``) — every design step solves the
  precision poses by kinematic analysis and differentiates through it (:class:`MotionProblem`),
  so the geometric equations hold exactly and the poses stay on the design's motion; the
  least squares is then over the design variables only (:func:`solve_on_motion`).

Handedness (``triple``), the assembly-mode guard (``linedet``), bounds and minimum change
(``anchor``) are ordinary spec rows; the switches read here live in ``[analysis]`` (``reference``,
``start``, ``poses``, ``motion_check``, tolerances) and ``[solver] continuation``.
:func:`synthesize_suspension` composes them. ``docs/five_link.md`` has the measured story.

Lengths are in the model's unit (m for the suspension examples), angles in rad unless a name
ends in ``_deg``. The drive is a ``coordinate`` drive: the wheel-centre height.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse.linalg as spla

from .constraints import KINDS
from .errors import SpecError
from .kinematics import Analysis, Drive
from .model import Entity, Model, _at_pps, _has_at
from .outcome import assess
from .problem import Problem
from .result import STOP_OF_STATUS, RankReport, SynthesisResult
from .solve import solve
from .solvers.common import normal_step
from .spec import solver_options

ANALYSIS_KEYS = {"reference", "start", "motion_check", "camber_target_deg", "camber_tolerance_deg",
                 "lateral_tolerance", "min_rod_clearance", "rod_length_ratio", "branch_tolerance",
                 "sweep_step", "poses"}

Coords = dict[str, list[float]]


# ---------------------------------------------------------------------------------------------
# wheel measures (vectorised over configurations)
# ---------------------------------------------------------------------------------------------
def wheel_angles(centre: np.ndarray, axis_point: np.ndarray,
                 side: str = "left") -> tuple[np.ndarray, np.ndarray]:
    """Camber and toe (rad) from the wheel centre and an inboard point of the spin axis.

    ``centre``, ``axis_point``: arrays ``(..., 3)``. With ``a = centre − axis_point`` (the
    outboard spin axis): camber ``atan2(−a_z, |a_xy|)`` (> 0: top of the wheel leans outboard),
    toe ``atan2(a_x, ±a_y)`` (> 0: toe-in; + on the left, − on the right side).
    """
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    a = np.asarray(centre, float) - np.asarray(axis_point, float)
    camber = np.arctan2(-a[..., 2], np.hypot(a[..., 0], a[..., 1]))
    toe = np.arctan2(a[..., 0], (1.0 if side == "left" else -1.0) * a[..., 1])
    return camber, toe


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray,
                     q1: np.ndarray) -> np.ndarray:
    """Shortest distance between segments p0-p1 and q0-q1 (arrays ``(..., 3)``, broadcast).

    Closest points by the clamped parametric solution (Ericson, Real-Time Collision Detection,
    §5.1.9), vectorised; segments are assumed to have non-zero length (rods do).
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    b = np.einsum("...i,...i->...", d1, d2)
    c = np.einsum("...i,...i->...", d1, r)
    f = np.einsum("...i,...i->...", d2, r)
    den = a * e - b * b
    # parallel segments (den = 0): any s works; take s = 0 and let the clamps below fix t
    s = np.where(den > 1e-14 * a * e, np.clip((b * f - c * e) / np.where(den > 0, den, 1.0), 0, 1),
                 0.0)
    t = (b * s + f) / e
    s = np.where(t < 0, np.clip(-c / a, 0, 1), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = np.clip(t, 0, 1)
    d = (p0 + s[..., None] * d1) - (q0 + t[..., None] * d2)
    return np.sqrt(np.einsum("...i,...i->...", d, d))


# ---------------------------------------------------------------------------------------------
# what the model says: rods, knuckle, wheel, drive, travel of each precision point
# ---------------------------------------------------------------------------------------------
@dataclass
class SuspensionLayout:
    """The parts of a suspension model the measures need (names of points and variables)."""

    drive: Drive
    centre: str
    axis_point: str
    side: str
    #: (rod name, chassis point, knuckle point, length: design variable name or number)
    rods: list[tuple[str, str, str, Any]]
    knuckle: list[str]

    @classmethod
    def of(cls, model: Model) -> SuspensionLayout:
        meta = model.meta
        if meta.get("drive", {}).get("kind") != "coordinate":
            raise SpecError("drive", "a suspension needs a 'coordinate' drive (wheel-centre height)")
        if "wheel" not in meta:
            raise SpecError("wheel", "a suspension needs a [wheel] section (centre, axis_point)")
        wheel = meta["wheel"]
        ents = model.entities
        lengths = {}
        for c in model.constraints:
            if c.kind == "distance" and isinstance(c.fields.get("points"), list):
                lengths[frozenset(c.fields["points"])] = c.fields.get("length")
        rods, knuckle = [], []
        for b in meta.get("body", []):
            pts = list(b["points"])
            fixed = [p for p in pts if ents[p].kind == "fixed"]
            if len(pts) == 2 and len(fixed) == 1:
                other = pts[1] if pts[0] == fixed[0] else pts[0]
                rods.append((str(b["name"]), fixed[0], other, lengths.get(frozenset(pts))))
            elif wheel["centre"] in pts:
                knuckle = pts
        if not knuckle:
            knuckle = [wheel["centre"], wheel["axis_point"]]
        return cls(Drive.from_meta(meta["drive"]), wheel["centre"], wheel["axis_point"],
                   wheel.get("side", "left"), rods, knuckle)


def _config(model: Model) -> dict[str, Any]:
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


def _targets(problem: Problem, point: str, axis: int) -> dict[str, float]:
    """Targets a ``position`` row sets for coordinate ``axis`` of ``point``, per precision point."""
    z = problem.z(problem.x0)
    out: dict[str, float] = {}
    for inst in problem.instances + problem.checks:
        if inst.kind.name == "position" and inst.fields.get("point") == point \
                and axis in inst.kind.components:
            j = inst.kind.components.index(axis)
            for label, v in zip(inst.rows, z[inst.index[1][:, j]]):
                out[label] = float(v)
    return out


def travel_of(model: Model, problem: Problem | None = None) -> dict[str, float]:
    """Drive value (wheel-centre height) of every precision point: its ``position`` target if a
    row sets it, else the prescribed / initial coordinate."""
    lay = SuspensionLayout.of(model)
    problem = problem or model.compile()
    axis = "xyz".index(lay.drive.axis)
    coords = problem.coordinates(problem.x0)
    vals = {p: float(coords[p][lay.drive.point][axis]) for p in model.precision_points}
    vals.update(_targets(problem, lay.drive.point, axis))
    return vals


def _reference(model: Model, travel: dict[str, float]) -> str:
    ref = model.meta.get("analysis", {}).get("reference")
    if ref is not None:
        return str(ref)
    return min(model.precision_points, key=lambda p: abs(travel[p]))


# ---------------------------------------------------------------------------------------------
# kinematic analysis: sweeps and all-precision-point assembly
# ---------------------------------------------------------------------------------------------
def _analysis_constraints(model: Model) -> list:
    """The constraints of kinematic analysis: geometric ones at every configuration, without the
    handedness rows — a rigid body cannot turn into its mirror image along a continuous motion, so
    there ``triple`` is a redundant equation whose design value is only as consistent with the
    body's other constants as the synthesis tolerance (and would then refuse to assemble)."""
    return [c for c in model.constraints
            if not (KINDS[c.kind].functional or _has_at(c.fields) or c.at is not None
                    or c.kind == "triple")]


def analysis(model: Model, design: dict[str, float], pose: Coords) -> Analysis:
    """:class:`synth.kinematics.Analysis` of ``model`` (drive from ``[drive]``) at ``design``."""
    m = model.copy()
    m.constraints = _analysis_constraints(m)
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
    Z = np.hstack([Q, np.broadcast_to(p.consts, (Q.shape[0], p.consts.size))])
    return {n: Z[:, ix[0]] for n, ix in p.layout.entity_index.items()}


def sweep_travel(model: Model, design: dict[str, float], pose: Coords, values: np.ndarray,
                 reference_value: float | None = None) -> Travel:
    """Sweep continuously from ``pose`` (assembled at its own drive value) up through the values
    above it and down through those below; a branch jump or limit position stops that side."""
    an = analysis(model, design, pose)
    v0 = an.drive.value(pose) if reference_value is None else reference_value
    q0, ok0 = an.solve(v0, an.q0)
    values = np.unique(np.append(np.asarray(values, float), v0))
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
    m.constraints = _analysis_constraints(model)
    drive = model.meta["drive"]
    m.add("coordinate", label="drive", point=drive["point"], axis=drive.get("axis", "z"),
          value={p: float(travel[p]) for p in model.precision_points})
    return m


def assemble(model: Model, design: dict[str, float], travel: dict[str, float],
             seeds: dict[str, Coords], tol: float = 1e-12,
             max_iter: int = 20) -> tuple[dict[str, Coords], bool]:
    """Newton-Raphson for all precision points together (block-diagonal sparse system): the
    configurations of ``design`` at each precision point's travel nearest to ``seeds``."""
    p = _frozen_model(model, design, travel, seeds).compile()
    x = p.x0.copy()
    scale = max(float(np.abs(p.z(x)).max()), 1.0)
    ok = False
    for _ in range(max_iter):
        r = p.residual(x)
        if np.abs(r).max() <= tol * scale**2:
            ok = True
            break
        J = p.jacobian(x)
        if J.shape[0] == J.shape[1]:
            dx = spla.spsolve(J.tocsc(), -r)
        else:  # redundant rows: least squares through the regularised normal equations
            dx, _ = normal_step(J, r)
        if not np.all(np.isfinite(dx)):
            break
        x = x + dx
    return p.coordinates(x), ok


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
    m.constraints = _analysis_constraints(model)
    p = m.compile()
    res = solve(p, method="gn", step_fraction=0.0, line_search_points=1, max_iter=50)
    if not res.solved or res.objective_final > 1e-20:
        raise ValueError(f"the pose does not determine a consistent design: {res.message}, "
                         f"ΦᵀΦ = {res.objective_final:.3g}")
    return res.design


# ---------------------------------------------------------------------------------------------
# motion check
# ---------------------------------------------------------------------------------------------
@dataclass
class MotionReport:
    """What a continuous sweep of the design from the reference pose does.

    Lengths in m, angles in deg. ``branch_ok``: every precision pose lies on the motion;
    ``targets_ok``: camber and lateral displacement at every precision point's travel within the
    tolerances of their targets; ``ok``: both, the rod-length ratios and the rod clearance.
    """

    reference: str
    precision_points: list[dict[str, Any]]
    travel: np.ndarray
    camber_deg: np.ndarray
    toe_deg: np.ndarray
    lateral: np.ndarray
    longitudinal: np.ndarray
    worst_camber_error_deg: float
    worst_lateral_error: float
    rod_clearance: float
    rod_clearance_pair: tuple[str, str] | None
    rod_clearance_travel: float | None
    rod_length_ratio: dict[str, float]
    knuckle_moves: dict[str, float]
    branch_ok: bool
    targets_ok: bool
    ok: bool
    sweep_message: str
    problems: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items()}
        for k in ("travel", "camber_deg", "toe_deg", "lateral", "longitudinal"):
            d[k] = [float(x) for x in d[k]]
        return d


def _curves(lay: SuspensionLayout, coords: dict[str, np.ndarray], centre0: np.ndarray):
    camber, toe = wheel_angles(coords[lay.centre], coords[lay.axis_point], lay.side)
    return (np.degrees(camber), np.degrees(toe), coords[lay.centre][:, 1] - centre0[1],
            coords[lay.centre][:, 0] - centre0[0])


def _lateral_targets(model: Model, problem: Problem, lay: SuspensionLayout,
                     reference: str) -> dict[str, float]:
    """Lateral (y) wheel-centre displacement each precision point asks for, from the centre's
    ``position`` targets or prescribed coordinates, relative to the reference point."""
    y = {p: float(c[lay.centre][1]) for p, c in problem.coordinates(problem.x0).items()}
    ent = model.entities[lay.centre]
    if ent.kind != "prescribed":
        t = _targets(problem, lay.centre, 1)
        y = {p: t[p] for p in t}
    if reference not in y:
        return {}
    return {p: v - y[reference] for p, v in y.items()}


def motion_check(model: Model, result: SynthesisResult, baseline: Model | None = None,
                 step: float | None = None) -> MotionReport:
    """Sweep the synthesised design from its reference pose through the travel of every precision
    point and report branch, targets, rod lengths, rod clearance and knuckle moves.

    ``model`` is the synthesis model (targets, tolerances in ``[analysis]``); ``baseline`` the
    model as loaded (original rod lengths and knuckle hardpoints; default ``model``).
    """
    cfg = _config(model)
    lay = SuspensionLayout.of(model)
    baseline = baseline or model
    problem = model.compile()
    travel = travel_of(model, problem)
    reference = _reference(model, travel)
    step = float(cfg.get("sweep_step", 0.005)) if step is None else step
    tol_branch = float(cfg.get("branch_tolerance", 1e-3))
    cam_target = float(cfg.get("camber_target_deg", 0.0))
    cam_tol = float(cfg.get("camber_tolerance_deg", 0.05))
    lat_tol = float(cfg.get("lateral_tolerance", 0.0005))
    clear_min = float(cfg.get("min_rod_clearance", 0.005))
    ratio_lo, ratio_hi = cfg.get("rod_length_ratio", [0.5, 2.0])
    design = result.design
    synth = result.coordinates
    pps = model.precision_points
    tv = np.array([travel[p] for p in pps])
    poses, tr = kinematic_poses(model, design, synth[reference], travel, step, travel[reference])
    problems = []
    if not tr.ok.all():
        problems.append(f"sweep: {tr.message}")
    if tr.reference_moved > tol_branch:
        problems.append(f"the reference pose is {tr.reference_moved * 1e3:.3g} mm from an assembly "
                        f"of the design")
    # precision poses against the motion (vectorised over precision points)
    names = [n for n in model.entities if model.entities[n].kind != "fixed"]
    A = np.array([[poses[p][n] for n in names] for p in pps])      # (N, E, d)
    S = np.array([[synth[p][n] for n in names] for p in pps])
    dist = np.linalg.norm(A - S, axis=2).max(axis=1)               # (N,)
    inside = (tv >= tr.values[tr.ok].min() - 1e-12) & (tv <= tr.values[tr.ok].max() + 1e-12) \
        if tr.ok.any() else np.zeros(len(pps), bool)
    same = inside & (dist <= tol_branch)
    centre0 = np.asarray(poses[reference][lay.centre])
    pose_arr = {n: A[:, i, :] for i, n in enumerate(names)}
    cam, toe, lat, lon = _curves(lay, pose_arr, centre0)
    lat_t = _lateral_targets(model, problem, lay, reference)
    rows = []
    for i, p in enumerate(pps):
        lt = lat_t.get(p)
        rows.append({"precision_point": p, "travel": float(tv[i]), "on_motion": bool(same[i]),
                     "reached": bool(inside[i]), "pose_distance": float(dist[i]),
                     "camber_deg": float(cam[i]), "toe_deg": float(toe[i]),
                     "lateral": float(lat[i]), "longitudinal": float(lon[i]),
                     "lateral_target": lt,
                     "camber_ok": bool(abs(cam[i] - cam_target) <= cam_tol),
                     "lateral_ok": bool(lt is not None and abs(lat[i] - lt) <= lat_tol)})
        if not same[i]:
            problems.append(f"precision point {p}: " + (
                f"the synthesised pose is {dist[i] * 1e3:.3g} mm from the motion's pose at travel "
                f"{tv[i]:.4g} (another branch or assembly mode, or not a configuration of the "
                f"design)" if inside[i]
                else f"the motion does not reach travel {tv[i]:.4g}"))
    branch_ok = bool(same.all())
    targets_ok = all(r["camber_ok"] and r["lateral_ok"] for r in rows)
    if not targets_ok:
        bad = [r["precision_point"] for r in rows if not (r["camber_ok"] and r["lateral_ok"])]
        problems.append(f"targets missed on the motion at precision point(s) {', '.join(bad)}")
    # curves along the sweep (stations between the extreme precision points)
    g = tr.ok
    cs, ts, ls, ns = _curves(lay, {n: c[g] for n, c in tr.coords.items()}, centre0)
    worst_cam = float(np.abs(cs - cam_target).max()) if cs.size else math.inf
    worst_lat = math.inf
    if lat_t and len(lat_t) == len(pps):
        order = np.argsort(tv)
        lt_curve = np.interp(tr.values[g], tv[order], np.array([lat_t[p] for p in pps])[order])
        worst_lat = float(np.abs(ls - lt_curve).max())
    # rods: lengths and clearance along the sweep
    ratio = {}
    for name, _c, _k, L in lay.rods:
        if isinstance(L, str) and L in baseline.design:
            ratio[name] = abs(design[L]) / abs(baseline.design[L].value)
    for name, r in ratio.items():
        if not (ratio_lo <= r <= ratio_hi):
            problems.append(f"rod {name}: length ratio {r:.3g} outside [{ratio_lo}, {ratio_hi}]")
    clear, pair, at_travel = math.inf, None, None
    if len(lay.rods) > 1 and g.any():
        P0 = np.stack([tr.coords[c][g] for _, c, _, _ in lay.rods], axis=1)   # (K, R, 3)
        P1 = np.stack([tr.coords[k][g] for _, _, k, _ in lay.rods], axis=1)
        i, j = np.triu_indices(len(lay.rods), 1)
        D = segment_distance(P0[:, i], P1[:, i], P0[:, j], P1[:, j])          # (K, pairs)
        k, m = np.unravel_index(int(np.argmin(D)), D.shape)
        clear = float(D[k, m])
        pair = (lay.rods[i[m]][0], lay.rods[j[m]][0])
        at_travel = float(tr.values[g][k])
        if clear < clear_min:
            problems.append(f"rods {pair[0]} and {pair[1]} come {clear * 1e3:.3g} mm close at "
                            f"travel {at_travel:.4g} (minimum {clear_min * 1e3:.3g} mm)")
    # knuckle hardpoint moves at the reference pose, against the baseline's reference pose
    base = baseline.compile()
    base_pose = base.coordinates(base.x0)[reference] if reference in baseline.precision_points \
        else {}
    moves = {n: float(np.linalg.norm(np.subtract(poses[reference][n], base_pose[n])))
             for n in lay.knuckle if n in base_pose and not model.entities[n].vector}
    sweep_ok = bool(tr.ok.all()) and tr.reference_moved <= tol_branch
    ratio_ok = all(ratio_lo <= r <= ratio_hi for r in ratio.values())
    ok = branch_ok and targets_ok and sweep_ok and ratio_ok and clear >= clear_min
    return MotionReport(reference, rows, tr.values[g], cs, ts, ls, ns, worst_cam, worst_lat,
                        clear, pair, at_travel, ratio, moves, branch_ok, targets_ok, ok,
                        tr.message, problems)


# ---------------------------------------------------------------------------------------------
# synthesis strategy
# ---------------------------------------------------------------------------------------------
def _drive_rows(model: Model, travel: dict[str, float]) -> Model:
    """The model with one driver row per precision point (wheel-centre height = its travel)."""
    m = model.copy()
    drive = m.meta["drive"]
    m.add("coordinate", label="__drive__", point=drive["point"], axis=drive.get("axis", "z"),
          value={p: float(travel[p]) for p in m.precision_points})
    return m


class MotionProblem:
    """Synthesis with the precision poses eliminated by kinematic analysis (``poses = "analysis"``).

    The unknowns are the free design variables b only. For every b the poses q(b) solve the
    geometric equations plus one driver row per precision point (Newton, all precision points at
    once, from the previous poses: the poses follow the design continuously and stay on their
    branch). The residual is the functional rows F(q(b), b) — targets, guards, minimum change —
    and its Jacobian G = F_b − F_q A_q⁻¹ A_b (implicit function theorem, one sparse LU of the
    block-diagonal A_q). ``triple`` rows are redundant for exact poses and only reported.
    """

    def __init__(self, model: Model, travel: dict[str, float]) -> None:
        self.model = model
        self.problem = _drive_rows(model, travel).compile()
        p = self.problem
        self.nq = p.layout.n_q
        a_inst, f_inst = [], []
        for inst in p.instances:
            functional = KINDS[inst.kind.name].functional or inst.kind.name == "triple"
            (f_inst if functional else a_inst).append(inst)
        # two problems on the same layout: the pose equations (Newton) and the residual rows
        self.pa = Problem(p.layout, a_inst, [])
        self.pf = Problem(p.layout, f_inst, [])
        if self.pa.m != self.nq:
            raise SpecError("analysis.poses", f"poses = 'analysis' needs as many geometric equations "
                            f"as pose unknowns (one driver row added per precision point): "
                            f"{self.pa.m} equations, {self.nq} unknowns")
        self.lower = p.lower[self.nq:]
        self.upper = p.upper[self.nq:]
        self.scale = max(float(np.abs(p.z(p.x0)).max()), 1.0)

    def assemble(self, q: np.ndarray, b: np.ndarray, lu: Any = None, tol: float = 1e-12,
                 max_iter: int = 12) -> tuple[np.ndarray, bool]:
        """Poses for design ``b`` from ``q``: chord iterations with the factorised pose Jacobian
        ``lu`` of a nearby point if given (cheap: the step from there is small), Newton else."""
        x = np.concatenate([q, b])
        r = self.pa.residual(x)
        tol_abs = tol * self.scale**2
        if lu is not None:
            for _ in range(3 * max_iter):
                if np.abs(r).max() <= tol_abs:
                    return x[:self.nq], True
                x[:self.nq] -= lu.solve(r)
                r_new = self.pa.residual(x)
                if not np.all(np.isfinite(r_new)) or np.abs(r_new).max() > 0.5 * np.abs(r).max():
                    r = r_new
                    break                       # chord too slow or diverging: Newton
                r = r_new
        for _ in range(max_iter):
            if not np.all(np.isfinite(r)):
                break
            if np.abs(r).max() <= tol_abs:
                return x[:self.nq], True
            dq = spla.spsolve(self.pa.jacobian(x)[:, :self.nq].tocsc(), -r)
            if not np.all(np.isfinite(dq)):
                break
            x[:self.nq] += dq
            r = self.pa.residual(x)
        return x[:self.nq], False

    def residual(self, q: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self.pf.residual(np.concatenate([q, b]))

    def linearise(self, q: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, Any]:
        """F, G = dF/db, dq/db and the factorised pose Jacobian (SuperLU) at exact poses ``q``."""
        x = np.concatenate([q, b])
        F = self.pf.residual(x)
        A = self.pa.jacobian(x).tocsc()
        Fj = self.pf.jacobian(x).tocsc()
        lu = spla.splu(A[:, :self.nq])
        dq_db = -lu.solve(A[:, self.nq:].toarray())
        G = Fj[:, self.nq:].toarray() + Fj[:, :self.nq] @ dq_db
        return F, G, dq_db, lu


def _gauss_newton_on_motion(mp: MotionProblem, q: np.ndarray, b: np.ndarray, trace: Any, *,
                            max_iter: int, cost_tol: float, ftol: float, xtol: float,
                            rtol: float, jump_ratio: float) -> tuple:
    """Gauss-Newton on the design of ``mp`` from exact poses ``q``; bounds kept by a bounded
    least-squares step, Armijo backtracking. A step is refused when the poses do not follow the
    first-order prediction (``jump_ratio`` × the predicted pose change): the assembly would have
    jumped to another branch. Returns q, b, status, message, iterations."""
    F, G, dq_db, lu = mp.linearise(q, b)
    f = float(F @ F)
    trace.add(np.concatenate([q, b]), f)
    status, message, it = 0, f"not converged in {max_iter} iterations", 0
    for it in range(1, max_iter + 1):
        if f <= cost_tol:
            return q, b, 1, f"ΦᵀΦ = {f:.3g} ≤ cost_tol", it - 1
        g = G.T @ F
        step, pred = _newton_step(G.T @ G, g, mp.lower - b, mp.upper - b)
        if step is None or pred <= ftol * f:
            return q, b, 2, "stationary: the Gauss-Newton step predicts no decrease", it - 1
        t, accepted = 1.0, False
        for _ in range(30):
            s_t = t * step
            q_pred = q + dq_db @ s_t
            q_new, ok = mp.assemble(q_pred, b + s_t, lu)
            if ok and np.abs(q_new - q_pred).max() <= jump_ratio * np.abs(q_pred - q).max() + 1e-9:
                F_new = mp.residual(q_new, b + s_t)
                f_new = float(F_new @ F_new)
                if f_new <= f - 1e-4 * t * pred:
                    accepted = True
                    break
            t *= 0.5
        if not accepted:
            return q, b, -1, (f"iteration {it}: no step along the Gauss-Newton direction keeps the "
                              f"poses on their branch and decreases ΦᵀΦ = {f:.6g}"), it
        rel = (f - f_new) / max(f, 1e-300)
        small = np.abs(s_t).max() <= xtol * (xtol + np.abs(b).max())
        q, b = q_new, b + s_t
        F, G, dq_db, lu = mp.linearise(q, b)
        f = float(F @ F)
        trace.add(np.concatenate([q, b]), f)
        if small:
            return q, b, 3, "step below xtol", it
        if rel <= rtol:
            return q, b, 2, f"stationary: ΦᵀΦ decreased by a relative {rel:.2g}", it
    return q, b, status, message, it


def solve_on_motion(model: Model, travel: dict[str, float], x0: np.ndarray | None = None, *,
                    max_iter: int = 100, cost_tol: float = 1e-20, ftol: float = 1e-10,
                    xtol: float = 1e-12, rtol: float = 1e-3, jump_ratio: float = 0.3,
                    polish: float = 0.1, polish_iter: int = 20,
                    **_ignored: Any) -> SynthesisResult:
    """Synthesis with the precision poses solved by kinematic analysis (:class:`MotionProblem`).

    Gauss-Newton on the design variables until ΦᵀΦ decreases by less than ``rtol`` (relative) in
    an iteration — minimum-change terms make the last stretch of a least-squares optimum on a
    curved target manifold converge only linearly, and nothing there is worth waiting for — then,
    if ``polish`` > 0, the ``anchor`` rows are scaled by ``polish`` and Gauss-Newton continues:
    the design moves (little) onto the targets. Other keyword options are ignored (they belong to
    the simultaneous solvers)."""
    from dataclasses import asdict

    from .solvers.common import Trace

    mp = MotionProblem(model, travel)
    orig = model.compile()
    x = orig.x0.copy() if x0 is None else np.asarray(x0, float).copy()
    nq = mp.nq
    q, b = x[:nq], np.clip(x[nq:], mp.lower, mp.upper)
    f_initial = orig.cost(np.concatenate([q, b]))
    q, ok = mp.assemble(q, b)
    trace = Trace()
    opts = dict(cost_tol=cost_tol, ftol=ftol, xtol=xtol, jump_ratio=jump_ratio)
    if not ok:
        status, message, it = -1, "the start poses do not assemble for the start design", 0
    else:
        q, b, status, message, it = _gauss_newton_on_motion(mp, q, b, trace, max_iter=max_iter,
                                                            rtol=rtol, **opts)
        if polish and status >= 0 and any(c.kind == "anchor" for c in model.constraints):
            pm = model.copy()
            for c in pm.constraints:
                if c.kind == "anchor":
                    c.weight *= polish
            q, b, st2, msg2, it2 = _gauss_newton_on_motion(MotionProblem(pm, travel), q, b, trace,
                                                           max_iter=polish_iter, rtol=rtol, **opts)
            # the polish only refines a converged design: its own status does not replace that one
            message = f"{message}; polish (anchors x {polish:g}): {msg2}"
            it += it2
    x = np.concatenate([q, b])
    report = orig.report(x)
    n_inst = len(orig.instances)
    return SynthesisResult(
        x=x, status=status, message=message, method="motion-gn", iterations=it,
        objective_initial=f_initial, objective_final=orig.cost(x),
        design_initial=orig.design_values(orig.x0), design=orig.design_values(x),
        coordinates=orig.coordinates(x), constraints=[asdict(c) for c in report[:n_inst]],
        checks=[asdict(c) for c in report[n_inst:]], rank=_design_rank(mp, q, b),
        history=trace.x, cost_history=trace.cost,
        # least squares on the targets by construction: judged per target (synth.outcome)
        goal="least_squares", assessment=assess(orig, x, STOP_OF_STATUS.get(status, "failed"),
                                                "least_squares"))


def _design_rank(mp: MotionProblem, q: np.ndarray, b: np.ndarray) -> RankReport:
    """Rank of the reduced Jacobian G = dF/db (the pose equations hold exactly, so the question
    is only which design directions the residual rows fix)."""
    _, G, _, _ = mp.linearise(q, b)
    m, n = G.shape
    if n == 0 or m == 0:
        return RankReport(m, n, 0, m, n, note="empty problem")
    _, s, vt = np.linalg.svd(G, full_matrices=True)
    rank = int((s > max(s.max(), 1e-300) * 1e-9).sum())
    names = mp.problem.x_names[mp.nq:]
    und = [names[i] for i in range(n) if rank < n and np.abs(vt[rank:, i]).max() > 1e-3]
    return RankReport(m, n, rank, m - rank, n - rank, und,
                      note="reduced problem (poses by kinematic analysis): rows are the functional "
                           "rows, unknowns the free design variables; singular values below 1e-9 × "
                           "largest count as zero")


def restrict(model: Model, keep: list[str]) -> Model:
    """The model with only the precision points ``keep`` (their order kept); per-point fields
    (``{pp: ...}`` tables, ``at`` lists) are cut to match, rows left without a point dropped."""
    keep = [p for p in model.precision_points if p in set(keep)]
    m = Model(model.dim, keep, name=model.name)
    m.design = copy.deepcopy(model.design)
    m.meta = model.meta
    for e in model.entities.values():
        m.entities[e.name] = Entity(e.name, e.vector, e.kind, value=e.value,
                                    initial={p: e.initial[p] for p in keep} if e.initial else {})
    allp = set(model.precision_points)
    for c in model.constraints:
        at = c.at
        if at is not None:
            at = [p for p in at if p in keep]
            if not at:
                continue
        if _has_at(c.fields) and not _at_pps(c.fields) <= set(keep):
            continue
        fields = {k: ({p: x for p, x in v.items() if p in keep}
                      if isinstance(v, dict) and v and set(map(str, v)) <= allp else v)
                  for k, v in c.fields.items()}
        m.add(c.kind, weight=c.weight, label=c.label, at=at, **fields)
    return m


def continuation_stages(model: Model, travel: dict[str, float], reference: str,
                        setting: Any) -> list[list[str]]:
    """Precision-point sets to solve in turn (§3.4): the reference first, then the others in
    order of travel from it. ``setting``: false (one stage), true (up to 4 stages), a number of
    stages, or explicit lists of precision points (each stage must contain the previous one)."""
    pps = model.precision_points
    if not setting:
        return [list(pps)]
    if isinstance(setting, list):
        stages = [[str(p) for p in s] for s in setting]
        for s in stages:
            for p in s:
                if p not in pps:
                    raise SpecError("solver.continuation", f"unknown precision point {p!r}")
        if set(stages[-1]) != set(pps):
            stages.append(list(pps))
        return stages
    n = 4 if setting is True else int(setting)
    dist = {p: abs(travel[p] - travel[reference]) for p in pps}
    levels = sorted({round(d, 12) for p, d in dist.items() if p != reference})
    if not levels:
        return [list(pps)]
    n = max(1, min(n, len(levels)))
    cuts = [levels[int(math.ceil((i + 1) * len(levels) / n)) - 1] for i in range(n)]
    stages = [[reference]] + [[p for p in pps if p == reference or round(dist[p], 12) <= c]
                              for c in cuts]
    return stages


@dataclass
class SuspensionResult:
    """Outcome of :func:`synthesize_suspension`: the final synthesis, the stages that led to it,
    the motion check (None when switched off) and wall times (s)."""

    result: SynthesisResult
    model: Model
    stages: list[dict[str, Any]]
    motion: MotionReport | None
    time_synthesis: float
    time_check: float

    @property
    def converged(self) -> bool:
        return self.result.accepted

    @property
    def ok(self) -> bool:
        """Converged, and (if checked) valid on the motion."""
        return self.converged and (self.motion is None or self.motion.ok)


def _newton_step(H: np.ndarray, g: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray) -> tuple[np.ndarray | None, float]:
    """Minimise 2gᵀΔ + ΔᵀHΔ within lo ≤ Δ ≤ hi (H = GᵀG): a bounded linear least-squares problem
    through the Cholesky factor of H, in variables scaled by √diag H (the design mixes lengths,
    coefficients and m⁹ guard values) with a tiny Tikhonov floor in those units. Returns the step
    and the decrease of ΦᵀΦ the model predicts."""
    from scipy.linalg import cho_factor, solve_triangular
    from scipy.optimize import lsq_linear

    step = np.zeros(g.size)
    act = np.diag(H) > 0.0          # a variable no residual row depends on does not move
    H_a, g_a = H[np.ix_(act, act)], g[act]
    d = np.sqrt(np.diag(H_a))
    Hs = H_a / np.outer(d, d)
    floor = 1e-12
    for _ in range(12):
        try:
            c, _ = cho_factor(Hs + floor * np.eye(Hs.shape[0]), lower=True)
            break
        except np.linalg.LinAlgError:
            floor *= 100.0
    else:
        return None, 0.0
    L = np.tril(c)
    # in u = dΔ: uᵀLLᵀu + 2(g/d)ᵀu = ‖Lᵀu + L⁻¹(g/d)‖² − const
    u = lsq_linear(L.T, -solve_triangular(L, g_a / d, lower=True),
                   bounds=(lo[act] * d, hi[act] * d), method="bvls").x
    step[act] = u / d
    return step, float(-(2.0 * g @ step + step @ H @ step))


def synthesize_suspension(model: Model, *, start: str | None = None,
                          continuation: Any = None, check: bool | None = None,
                          poses: str | None = None,
                          **solver: Any) -> SuspensionResult:
    """Synthesise a suspension model with the strategy its spec switches on.

    ``[analysis] start = "kinematic"``: the precision poses start from a sweep of the start design
    from the reference (equilibrium) pose. ``[solver] continuation``: precision points are added
    in order of travel (see :func:`continuation_stages`); each stage starts from the previous
    design, its new poses from a sweep of that design. ``[analysis] motion_check``: the result is
    swept and checked (:func:`motion_check`). Keyword arguments override the spec.
    """
    t0 = time.perf_counter()
    cfg = _config(model)
    opts = solver_options(model)
    opts.update(solver)
    start = cfg.get("start", "spec") if start is None else start
    cont = model.meta.get("solver", {}).get("continuation", False) if continuation is None \
        else continuation
    check = bool(cfg.get("motion_check", False)) if check is None else check
    step = float(cfg.get("sweep_step", 0.005))
    pose_mode = cfg.get("poses", "unknowns") if poses is None else poses
    baseline = model
    work = model.copy()
    problem = work.compile()
    travel = travel_of(work, problem)
    reference = _reference(work, travel)
    design = problem.design_values(problem.x0)
    ref_pose = problem.coordinates(problem.x0)[reference]
    tv = np.array(list(travel.values()))
    # start poses need no fine sweep: ten stations over the travel (branch jumps still refused)
    start_step = max(step, float(np.ptp(tv)) / 10.0)
    if start == "kinematic":
        start_poses, tr = kinematic_poses(work, design, ref_pose, travel, start_step,
                                          travel[reference])
        if not tr.ok.all():
            raise SpecError("analysis.start", f"the start design does not sweep the travel: "
                            f"{tr.message}")
        _set_poses(work, start_poses, list(work.precision_points))
    stages = continuation_stages(work, travel, reference, cont)
    log: list[dict[str, Any]] = []
    solved: list[str] = []
    res = None
    for k, pps in enumerate(stages):
        new = [p for p in pps if p not in solved]
        if solved and new and start == "kinematic":
            # new precision points start on the motion of the current design
            d = res.design
            seeds, _ = kinematic_poses(restrict(work, solved + new), d, res.coordinates[reference],
                                       {p: travel[p] for p in solved + new}, start_step,
                                       travel[reference])
            _set_poses(work, seeds, new)
        sub = work if k == len(stages) - 1 and set(pps) == set(work.precision_points) \
            else restrict(work, pps)
        ts = time.perf_counter()
        if pose_mode == "analysis":
            res = solve_on_motion(sub, {p: travel[p] for p in pps}, **opts)
        else:
            res = solve(sub.compile(), **opts)
        log.append({"precision_points": list(pps), "iterations": res.iterations,
                    "objective_initial": res.objective_initial,
                    "objective_final": res.objective_final, "status": res.status_name,
                    "time": time.perf_counter() - ts})
        # carry the design and the solved poses into the working model
        for name, v in res.design.items():
            if name in work.design:
                work.design[name].value = v
        _set_poses(work, res.coordinates, list(pps))
        solved = list(pps)
    assert res is not None
    t_synth = time.perf_counter() - t0
    final = work
    report = None
    t1 = time.perf_counter()
    if check:
        report = motion_check(final, res, baseline=baseline, step=step)
    return SuspensionResult(res, final, log, report, t_synth, time.perf_counter() - t1)


def _set_poses(model: Model, poses: dict[str, Coords], pps: list[str]) -> None:
    """Set the initial values of moving entities at ``pps`` from ``poses``."""
    for e in model.entities.values():
        if e.kind == "moving":
            for p in pps:
                e.initial[p] = np.asarray(poses[p][e.name], float)


__all__ = ["MotionProblem", "MotionReport", "SuspensionLayout", "SuspensionResult", "Travel",
           "analysis", "assemble", "continuation_stages", "design_from_pose", "kinematic_poses",
           "motion_check", "restrict", "segment_distance", "solve_on_motion", "sweep_travel",
           "synthesize_suspension", "travel_of", "wheel_angles"]
