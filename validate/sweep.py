"""Quasi-static drive sweeps in MuJoCo: every number comes from MuJoCo's own state.

For each drive value the joint equality that holds the drive gets the new target and ``mj_step``
runs until the mechanism has settled (the last step moved the state by less than ``tol`` and every
equality row of MuJoCo's constraint, ``efc_pos``, is below ``tol``). Each point is seeded by the
previous settled state (continuation), optionally with a secant predictor. Positions are read from
``site_xpos`` after ``mj_fwdPosition`` of the final state, never from the pre-step arrays.

Failures are loud: an unsettled point, a drive that did not reach its target or a branch jump
sets ``ok = False``, adds a line to ``messages`` and emits a ``SweepWarning`` (or raises
``SweepFailure`` with ``strict=True``).

Here: the prepared model (``Sweeper``) and the measurement it makes of a walk. The station loop is
``validate.stations``, the problem lines and measured quantities ``validate.judgement``, the
result object and its tables ``validate.measurement``.
"""

from __future__ import annotations

import math
import os
import warnings

import mujoco
import numpy as np

from .continuation import MIN_STEP_REL, Walker
from .judgement import angles, distinct, finite_rows, jump_lines, station_lines, wheel_measure
from .measurement import (
    SweepFailure,
    SweepMeasurement,
    SweepWarning,
    WheelMeasurement,
    WheelSpec,
    unrepresented_line,
)
from .model import (
    DriveJoint,
    ModelError,
    all_site_names,
    load,
    mujoco_warnings,
    site_ids,
)
from .settle import SettleOptions, _Settler
from .stations import Item, Stations, walk, walk_plan
from .wording import DriveText

#: Most points one sweep takes (each is a MuJoCo settle of up to ``max_steps`` steps): a range such
#: as [0, 1e11] rad at the default 2° per point would otherwise allocate and step for hours.
MAX_SWEEP_POINTS = 100_000


def _default_values(m: mujoco.MjModel, drv: DriveJoint, md, wheel: WheelSpec | None, points: int | None):
    if md.drive_range is not None:
        lo, hi = md.drive_range
    elif wheel is not None and drv.kind == "slide":
        # a suspension without a declared range: ±100 mm of wheel travel (model in m)
        lo, hi = drv.qpos0 - 0.1, drv.qpos0 + 0.1
    elif drv.kind == "hinge" and m.jnt_limited[drv.joint_id]:
        lo, hi = (float(x) for x in m.jnt_range[drv.joint_id])
    else:
        raise ModelError("no drive values given and none in the model (natsynth:drive_range): "
                         "give the range with --range LOW HIGH")
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ModelError(f"natsynth:drive_range [{lo:g}, {hi:g}] is not finite: give the range with --range LOW HIGH")
    if points is None:
        # about 2° per point for a crank (continuation), 41 points for a slide
        span = abs(hi - lo) / math.radians(2.0)
        points = max(2, math.ceil(span) + 1) if drv.kind == "hinge" and span < MAX_SWEEP_POINTS else 41
        if drv.kind == "hinge" and span >= MAX_SWEEP_POINTS:
            raise ModelError(f"drive range [{lo:g}, {hi:g}] rad is {span * 2:.3g}° wide; at 2° per point that is "
                             f"more than {MAX_SWEEP_POINTS} points: give --range LOW HIGH and --points")
    return np.linspace(lo, hi, _check_points(points))


def _check_points(points: int) -> int:
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or not 1 <= points <= MAX_SWEEP_POINTS:
        raise ModelError(f"points {points!r}: expected a whole number from 1 to {MAX_SWEEP_POINTS} (--points)")
    return int(points)


class Sweeper:
    """A model prepared for repeated sweeps: parsed, drive resolved, reference pose settled once.

    ``sweep(...)`` is ``Sweeper(...).run(values)``; keep a ``Sweeper`` to sweep the same model many
    times without re-parsing the XML or reallocating ``MjData`` (benchmarks, optimisation loops).

    Parameters
    ----------
    model, drive, sites, wheel, angles, reference, settle, allow_unrepresented
        As for ``sweep``.
    """

    def __init__(self, model: str | os.PathLike | mujoco.MjModel | mujoco.MjSpec, drive: str | None = None,
                 sites: list[str] | None = None, wheel: WheelSpec | None = None,
                 angles: dict[str, tuple[str, str]] | list | None = None, *, reference: float | None = None,
                 settle: SettleOptions | None = None, allow_unrepresented: bool = False):
        self.opt = opt = settle or SettleOptions()
        got, self.drive = load(model, drive, opt.quasi_static)
        self.model, self.source, self.metadata = got.model, got.label, got.metadata
        self.load_warnings = list(got.warnings)
        m, drv, md = self.model, self.drive, self.metadata
        self.text = DriveText(drv.kind, md.length_unit)
        self.allow_unrepresented = bool(allow_unrepresented)
        if wheel is None and md.wheel is not None:
            side = md.wheel[2] if md.wheel[2] in ("left", "right") else "auto"
            wheel = WheelSpec(md.wheel[0], md.wheel[1], side)
        if wheel is not None and wheel.side not in ("left", "right", "auto"):
            raise ModelError(f"wheel side {wheel.side!r}: expected left, right or auto "
                             "(--wheel CENTRE AXIS_POINT SIDE)")
        self.wheel = wheel
        if angles is None:
            segs = {nm: (s[0], s[1]) for nm, (kind, s) in md.outputs.items()
                    if kind == "angle" and len(s) == 2}
        elif isinstance(angles, dict):
            segs = {k: (v[0], v[1]) for k, v in angles.items()}
        else:
            segs = {f"{a}-{b}": (a, b) for a, b in angles}
        self.segments = segs
        self.frames = {k: v for k, v in md.output_frames.items() if k in segs} if angles is None else {}
        names = list(sites) if sites is not None else (list(md.points) or all_site_names(m))
        extras = ([wheel.centre, wheel.axis_point] if wheel else []) + [s for ab in segs.values() for s in ab]
        for extra in extras:
            if extra not in names:
                names.append(extra)
        self.sites = names
        self.sid = site_ids(m, names)
        self.reference = drv.qpos0 if reference is None else float(reference)
        if not math.isfinite(self.reference):
            raise ModelError(f"reference drive value {self.reference!r} is not finite (the drive joint's qpos0?)")
        self.st = st = _Settler(m, drv, opt)
        d = st.d
        # reference (design) pose: settle from qpos0 at the reference value, once
        with mujoco_warnings() as said:
            self.reference_steps, ok = st.settle(self.reference)
            mujoco.mj_fwdPosition(m, d)
        self.load_warnings = distinct(self.load_warnings + said)
        self.reference_positions = np.array(d.site_xpos[self.sid])
        self.reference_violation = st.loop_violation()
        self.reference_qpos = d.qpos.copy()
        self.reference_problem = ""
        if not ok or self.reference_violation > opt.tol * 1e3:
            self.reference_problem = (f"reference pose (drive {self.reference:.6g}) not settled: "
                                      f"{self.reference_steps} steps, equality violation "
                                      f"{self.reference_violation:.2e}")
        bad = [nm for nm, x in zip(self.sites, self.reference_positions) if not np.all(np.isfinite(x))]
        self.state_finite = not bad and bool(np.all(np.isfinite(self.reference_qpos)))
        if not self.state_finite:
            what = f"site(s) {', '.join(bad[:5])}" if bad else "qpos"
            self.reference_problem = (f"reference pose (drive {self.reference:.6g}): non-finite MuJoCo state "
                                      f"({what} nan/inf; a non-finite number in the model?)")

    @property
    def checked(self) -> bool:
        """Every step of the walk is checked against the branch; False when the reference pose did
        not settle to a finite state (there is no good state to fall back to)."""
        return self.state_finite and not self.reference_problem

    def default_values(self, points: int | None = None) -> np.ndarray:
        """Drive values used when none are given (see ``sweep``)."""
        return _default_values(self.model, self.drive, self.metadata, self.wheel, points)

    def _walker(self, plan: list[Item]) -> Walker:
        """The continuation for ``plan``: steps of at most ``SettleOptions.max_step`` (default 2° for
        a crank, 1/40 of the travelled range for a slide), checked unless the reference pose is bad."""
        travel = [self.reference, *(p[0] for p in plan)]
        step = self.opt.max_step
        if step is not None and not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise ModelError(f"SettleOptions.max_step {step!r}: expected a positive drive step (rad or length)")
        if step is None:
            span = float(np.ptp(travel))
            step = math.radians(2.0) if self.drive.kind == "hinge" else (span / 40.0 if span > 0 else 0.005)
        size = float(np.ptp(self.reference_positions, axis=0).max()) if self.sid.size else 1.0
        return Walker(self.st, self.sid, step, step * MIN_STEP_REL, self.opt.predictor,
                      size if math.isfinite(size) and size > 0 else 1.0, checked=self.checked)

    def run(self, values: np.ndarray | list[float] | None = None, *, points: int | None = None,
            strict: bool = False, warn: bool = True) -> SweepMeasurement:
        """Sweep from the reference pose through ``values``; see ``sweep``."""
        m, drv, st, sid = self.model, self.drive, self.st, self.sid
        vals = (self.default_values(points) if values is None
                else np.atleast_1d(np.asarray(values, dtype=float)))
        if vals.ndim != 1 or vals.size == 0 or not np.all(np.isfinite(vals)):
            raise ModelError("drive values must be a non-empty list of finite numbers (--range LOW HIGH)")
        if vals.size > MAX_SWEEP_POINTS:
            raise ModelError(f"{vals.size} drive values, more than the {MAX_SWEEP_POINTS} a sweep takes (--points)")
        msgs: list[str] = [self.reference_problem] if self.reference_problem else []
        plan = walk_plan(self.reference, vals, drv.kind == "hinge")
        at = walk(self._walker(plan), plan, vals, self.reference, self.reference_qpos, self.state_finite)
        # after the specific lines (non-finite state, unsettled points), which say more
        msgs += [f"MuJoCo warned: {w}" for w in distinct(self.load_warnings + at.warnings)[:5]]
        if at.approach_failed is not None:
            msgs.append("approach from the reference to the sweep not settled at drive "
                        f"{self.text.value(at.approach_failed)}")
        allsites = sid.size == m.nsite and np.array_equal(sid, np.arange(m.nsite))
        paths = at.xpos if allsites else at.xpos[:, sid]
        viol = np.abs(at.efc[:, st.loop_rows]).max(axis=1) if st.loop_rows.size else np.zeros(vals.size)
        msgs += [self.text.limit(lim, beyond, vals) for lim, beyond in at.limits]
        res = self._measure(vals, paths, at, viol, msgs)
        if msgs:
            if strict:
                res.raise_if_failed()
            if warn:
                more = f"\n  ... {len(msgs) - 5} more" if len(msgs) > 5 else ""
                head = "\n  ".join(msgs[:5])
                warnings.warn(f"MuJoCo sweep of {self.source}: {len(msgs)} problem(s):\n  {head}{more}",
                              SweepWarning, stacklevel=2)
        return res

    def _measure(self, vals: np.ndarray, paths: np.ndarray, at: Stations, viol: np.ndarray,
                 msgs: list[str]) -> SweepMeasurement:
        """The measurement of a walk: problem lines added to ``msgs``, quantities measured."""
        opt, names, drv, ref_pos = self.opt, self.sites, self.drive, self.reference_positions
        actual = at.qpos[:, drv.qpos_adr].copy()
        derr = actual - vals
        finite = finite_rows(at.qpos, paths, viol, actual)
        msgs += station_lines(vals, names, paths, viol, derr, at.settled, at.reached, finite, opt, self.text)
        # A checked walk (validate.continuation) refuses every step that leaves the branch, so the
        # rate heuristic is left to unchecked walks: next to a limit position the sites' speed per
        # unit drive grows without bound, and two stations 0.0046° apart there read as a "jump"
        # of 5x the neighbours' rate on a sweep that followed its branch to 1e-12 (a false FAIL).
        good = np.flatnonzero(at.settled & finite) if not self.checked else np.zeros(0, int)
        jumps, lines = jump_lines(vals, paths, good, opt, self.text)
        msgs += lines
        unrep = list(self.metadata.unrepresented)
        notices: list[str] = []
        if unrep:
            line = unrepresented_line(unrep)
            if self.allow_unrepresented:
                notices.append(f"WARNING: {line}; accepted (--allow-unrepresented), this is not a proof")
            else:
                msgs.insert(0, line)
        m = self.model
        return SweepMeasurement(
            source=self.source, drive=drv, values=vals, drive_actual=actual, reference=self.reference,
            sites=list(names), paths=paths, reference_positions=ref_pos.copy(),
            angles=angles(self.segments, self.frames, names, paths), angle_segments=dict(self.segments),
            wheel=wheel_measure(self.wheel, names, paths, ref_pos), settled=at.settled, steps=at.steps,
            eq_violation=viol, drive_error=derr, branch_jumps=jumps, reached=at.reached, messages=msgs,
            qpos=at.qpos, elapsed_s=at.elapsed, reference_steps=self.reference_steps,
            approach_steps=at.approach_steps, unrepresented=unrep, allow_unrepresented=self.allow_unrepresented,
            notices=notices, length_unit=self.metadata.length_unit,
            options={"max_steps": opt.max_steps, "tol": opt.tol, "predictor": opt.predictor,
                     "quasi_static": None if opt.quasi_static is None else vars(opt.quasi_static).copy(),
                     "timestep": float(m.opt.timestep), "integrator": int(m.opt.integrator)})


def sweep(model: str | os.PathLike | mujoco.MjModel | mujoco.MjSpec, drive: str | None = None,
          values: np.ndarray | list[float] | None = None, sites: list[str] | None = None,
          wheel: WheelSpec | None = None, angles: dict[str, tuple[str, str]] | list | None = None,
          *, points: int | None = None, reference: float | None = None,
          settle: SettleOptions | None = None, strict: bool = False, warn: bool = True,
          allow_unrepresented: bool = False) -> SweepMeasurement:
    """Sweep the drive of an MJCF mechanism and measure it from MuJoCo's state.

    Parameters
    ----------
    model : path, MjModel or MjSpec
        The mechanism. An ``MjModel`` is copied, never modified.
    drive : str, optional
        Joint equality holding the input, or the input joint (hinge/slide; an equality is added if
        none holds it). Default: the natsynth name ``drive``.
    values : array, optional
        Absolute drive values, rad (hinge) or length (slide), i.e. target ``qpos`` of the drive
        joint. Default: ``natsynth:drive_range`` (2° steps for a crank, 41 points for a slide),
        else ±0.1 length units (±100 mm) around the design pose when a wheel is measured.
    sites : list[str], optional
        Sites whose paths are recorded. Default: ``natsynth:points`` if present, else every named
        site. Wheel and angle sites are added when missing.
    wheel : WheelSpec, optional
        Wheel to measure. Default: ``natsynth:wheel`` if present.
    angles : dict name -> (from, to), or list of (from, to), optional
        Planar segment angles to measure (deg from +x, unwrapped). Default: the ``angle`` outputs
        of the natsynth metadata.
    points : int, optional
        Number of points of the default range.
    reference : float, optional
        Drive value of the reference pose for wheel displacements (default ``qpos0``, the written
        design pose). The sweep starts there and walks to ``values[0]`` by continuation, in steps
        no larger than the sweep's own (at most about 40), so the first point is reached
        continuously too.
    settle : SettleOptions, optional
        Settling, predictor, solver overrides and jump detection.
    strict : bool
        Raise ``SweepFailure`` instead of returning a failed measurement.
    warn : bool
        Emit a ``SweepWarning`` for a failed measurement (when not strict).
    allow_unrepresented : bool
        A model whose ``natsynth:unrepresented`` lists constraints MuJoCo does not enforce is never
        ``ok`` (the sweep measures another mechanism); True downgrades that to a ``WARNING`` line
        in ``notices``.

    Raises
    ------
    ModelError (a ValueError)
        One line: the file is not a regular readable MJCF of at most 64 MiB, the drive or a site is
        unknown, the drive values are not finite or too many.

    Returns
    -------
    SweepMeasurement
    """
    _check_arguments(model, drive, values, sites)
    sw = Sweeper(model, drive, sites, wheel, angles, reference=reference, settle=settle,
                 allow_unrepresented=allow_unrepresented)
    return sw.run(values, points=points, strict=strict, warn=warn)


def _check_arguments(model: object, drive: object, values: object, sites: object) -> None:
    """The argument types of :func:`sweep`, each one ModelError naming the argument (an int for
    the model or the drive was a TypeError from inside MuJoCo's bindings)."""
    if not isinstance(model, (str, os.PathLike, mujoco.MjModel, mujoco.MjSpec)):
        raise ModelError(f"model: expected an MJCF path, MjModel or MjSpec, got {type(model).__name__}")
    if drive is not None and not isinstance(drive, str):
        raise ModelError(f"drive: expected a joint or equality name, got {type(drive).__name__}")
    if sites is not None and (isinstance(sites, str) or not all(isinstance(s, str) for s in sites)):
        raise ModelError(f"sites: expected a list of site names, got {sites!r}"[:200])
    if values is not None:
        try:
            np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise ModelError(f"values: expected drive values (a list or array of numbers), "
                             f"got {values!r}"[:200]) from None




__all__ = ["SettleOptions", "SweepFailure", "SweepMeasurement", "SweepWarning", "Sweeper", "WheelMeasurement",
           "WheelSpec", "sweep"]
