"""Wheel-suspension checks on the motion: camber, lateral wheel-centre displacement, rod lengths
and clearance along a continuous sweep of a synthesised design (the ``[analysis] motion_check``
of the motion strategy, :mod:`synth.strategies.motion`).

The paper's §4.3 synthesis (rigid-body guidance of the wheel axis through three precision poses)
reaches a tiny ΦᵀΦ with a mechanism that is useless: nothing in the formulation says that the three
poses belong to one continuous motion, so the optimum puts them on different assembly modes (one a
mirror image), lets rod lengths go negative and rods collide. The motion check sweeps the result
from the reference (equilibrium) pose and says so. Lengths in the model's unit (m for the suspension
examples), angles in degrees where a name ends in ``_deg``. The wheel measures are
:mod:`synth.suspension.wheel`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analysis.assembly import analysis_config, drive_values, kinematic_poses, position_targets, reference_point
from ..analysis.kinematics import Drive
from ..core.constraints import KINDS
from ..core.errors import SpecError
from ..core.model import Model
from ..core.problem import Problem
from ..solvers.result import SynthesisResult
from .wheel import segment_distance, wheel_angles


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
            rod = KINDS[c.kind].length_between(c.fields)
            if rod is not None and isinstance(rod[0], list):
                lengths[frozenset(rod[0])] = rod[1]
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
        t = position_targets(problem, lay.centre, 1)
        y = {p: t[p] for p in t}
    if reference not in y:
        return {}
    return {p: v - y[reference] for p, v in y.items()}


@dataclass
class _Limits:
    """The ``[analysis]`` tolerances of the motion check (lengths in the model's unit)."""

    branch: float
    camber_target_deg: float
    camber_deg: float
    lateral: float
    clearance: float
    ratio: tuple[float, float]

    @classmethod
    def of(cls, cfg: dict[str, Any]) -> _Limits:
        lo, hi = cfg.get("rod_length_ratio", [0.5, 2.0])
        return cls(float(cfg.get("branch_tolerance", 1e-3)), float(cfg.get("camber_target_deg", 0.0)),
                   float(cfg.get("camber_tolerance_deg", 0.05)), float(cfg.get("lateral_tolerance", 0.0005)),
                   float(cfg.get("min_rod_clearance", 0.005)), (lo, hi))


def _precision_rows(model: Model, lay: SuspensionLayout, poses: dict, synth: dict, tr, tv: np.ndarray,
                    lat_t: dict[str, float], reference: str, lim: _Limits,
                    problems: list[str]) -> tuple[list[dict[str, Any]], np.ndarray, np.ndarray]:
    """Each precision pose against the motion's pose at its travel (vectorised over precision
    points): its row, whether it lies on the motion, and the reference wheel centre."""
    pps = model.precision_points
    names = [n for n in model.entities if model.entities[n].kind != "fixed"]
    A = np.array([[poses[p][n] for n in names] for p in pps])      # (N, E, d)
    S = np.array([[synth[p][n] for n in names] for p in pps])
    dist = np.linalg.norm(A - S, axis=2).max(axis=1)               # (N,)
    inside = (tv >= tr.values[tr.ok].min() - 1e-12) & (tv <= tr.values[tr.ok].max() + 1e-12) \
        if tr.ok.any() else np.zeros(len(pps), bool)
    same = inside & (dist <= lim.branch)
    centre0 = np.asarray(poses[reference][lay.centre])
    cam, toe, lat, lon = _curves(lay, {n: A[:, i, :] for i, n in enumerate(names)}, centre0)
    rows = []
    for i, p in enumerate(pps):
        lt = lat_t.get(p)
        rows.append({"precision_point": p, "travel": float(tv[i]), "on_motion": bool(same[i]),
                     "reached": bool(inside[i]), "pose_distance": float(dist[i]),
                     "camber_deg": float(cam[i]), "toe_deg": float(toe[i]),
                     "lateral": float(lat[i]), "longitudinal": float(lon[i]),
                     "lateral_target": lt,
                     "camber_ok": bool(abs(cam[i] - lim.camber_target_deg) <= lim.camber_deg),
                     "lateral_ok": bool(lt is not None and abs(lat[i] - lt) <= lim.lateral)})
        if not same[i]:
            problems.append(f"precision point {p}: " + (
                f"the synthesised pose is {dist[i] * 1e3:.3g} mm from the motion's pose at travel "
                f"{tv[i]:.4g} (another branch or assembly mode, or not a configuration of the "
                f"design)" if inside[i]
                else f"the motion does not reach travel {tv[i]:.4g}"))
    return rows, same, centre0


def _rod_ratios(lay: SuspensionLayout, design: dict[str, float], baseline: Model, lim: _Limits,
                problems: list[str]) -> dict[str, float]:
    """Each rod's length over the baseline's (rods whose length is a design variable)."""
    ratio = {}
    for name, _c, _k, L in lay.rods:
        if isinstance(L, str) and L in baseline.design:
            ratio[name] = abs(design[L]) / abs(baseline.design[L].value)
    lo, hi = lim.ratio
    for name, r in ratio.items():
        if not (lo <= r <= hi):
            problems.append(f"rod {name}: length ratio {r:.3g} outside [{lo}, {hi}]")
    return ratio


def _rod_clearance(lay: SuspensionLayout, tr, lim: _Limits,
                   problems: list[str]) -> tuple[float, tuple[str, str] | None, float | None]:
    """The closest two rods come along the sweep: (distance, the pair, at which travel)."""
    g = tr.ok
    if not (len(lay.rods) > 1 and g.any()):
        return math.inf, None, None
    P0 = np.stack([tr.coords[c][g] for _, c, _, _ in lay.rods], axis=1)   # (K, R, 3)
    P1 = np.stack([tr.coords[k][g] for _, _, k, _ in lay.rods], axis=1)
    i, j = np.triu_indices(len(lay.rods), 1)
    D = segment_distance(P0[:, i], P1[:, i], P0[:, j], P1[:, j])          # (K, pairs)
    k, m = np.unravel_index(int(np.argmin(D)), D.shape)
    clear = float(D[k, m])
    pair = (lay.rods[i[m]][0], lay.rods[j[m]][0])
    at_travel = float(tr.values[g][k])
    if clear < lim.clearance:
        problems.append(f"rods {pair[0]} and {pair[1]} come {clear * 1e3:.3g} mm close at "
                        f"travel {at_travel:.4g} (minimum {lim.clearance * 1e3:.3g} mm)")
    return clear, pair, at_travel


def motion_check(model: Model, result: SynthesisResult, baseline: Model | None = None,
                 step: float | None = None) -> MotionReport:
    """Sweep the synthesised design from its reference pose through the travel of every precision
    point and report branch, targets, rod lengths, rod clearance and knuckle moves.

    ``model`` is the synthesis model (targets, tolerances in ``[analysis]``); ``baseline`` the
    model as loaded (original rod lengths and knuckle hardpoints; default ``model``).
    """
    cfg = analysis_config(model)
    lay = SuspensionLayout.of(model)
    from ..core.reuse import compile_model  # the motion strategy's problems share their set-up

    baseline = baseline or model
    problem = compile_model(model)
    travel = drive_values(model, problem)
    reference = reference_point(model, travel)
    step = float(cfg.get("sweep_step", 0.005)) if step is None else step
    lim = _Limits.of(cfg)
    design = result.design
    pps = model.precision_points
    tv = np.array([travel[p] for p in pps])
    poses, tr = kinematic_poses(model, design, result.coordinates[reference], travel, step, travel[reference])
    problems = []
    if not tr.ok.all():
        problems.append(f"sweep: {tr.message}")
    if tr.reference_moved > lim.branch:
        problems.append(f"the reference pose is {tr.reference_moved * 1e3:.3g} mm from an assembly "
                        f"of the design")
    lat_t = _lateral_targets(model, problem, lay, reference)
    rows, same, centre0 = _precision_rows(model, lay, poses, result.coordinates, tr, tv, lat_t, reference, lim,
                                          problems)
    branch_ok = bool(same.all())
    targets_ok = all(r["camber_ok"] and r["lateral_ok"] for r in rows)
    if not targets_ok:
        bad = [r["precision_point"] for r in rows if not (r["camber_ok"] and r["lateral_ok"])]
        problems.append(f"targets missed on the motion at precision point(s) {', '.join(bad)}")
    # curves along the sweep (stations between the extreme precision points)
    g = tr.ok
    cs, ts, ls, ns = _curves(lay, {n: c[g] for n, c in tr.coords.items()}, centre0)
    worst_cam = float(np.abs(cs - lim.camber_target_deg).max()) if cs.size else math.inf
    worst_lat = math.inf
    if lat_t and len(lat_t) == len(pps):
        order = np.argsort(tv)
        lt_curve = np.interp(tr.values[g], tv[order], np.array([lat_t[p] for p in pps])[order])
        worst_lat = float(np.abs(ls - lt_curve).max())
    ratio = _rod_ratios(lay, design, baseline, lim, problems)
    clear, pair, at_travel = _rod_clearance(lay, tr, lim, problems)
    # knuckle hardpoint moves at the reference pose, against the baseline's reference pose
    base = compile_model(baseline)
    base_pose = base.coordinates(base.x0)[reference] if reference in baseline.precision_points \
        else {}
    moves = {n: float(np.linalg.norm(np.subtract(poses[reference][n], base_pose[n])))
             for n in lay.knuckle if n in base_pose and not model.entities[n].vector}
    sweep_ok = bool(tr.ok.all()) and tr.reference_moved <= lim.branch
    ratio_ok = all(lim.ratio[0] <= r <= lim.ratio[1] for r in ratio.values())
    ok = branch_ok and targets_ok and sweep_ok and ratio_ok and clear >= lim.clearance
    return MotionReport(reference, rows, tr.values[g], cs, ts, ls, ns, worst_cam, worst_lat,
                        clear, pair, at_travel, ratio, moves, branch_ok, targets_ok, ok,
                        tr.message, problems)


# ---------------------------------------------------------------------------------------------
