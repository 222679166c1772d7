"""Quasi-static drive sweeps in MuJoCo: every number comes from MuJoCo's own state.

For each drive value the joint equality that holds the drive gets the new target and ``mj_step``
runs until the mechanism has settled (the last step moved the state by less than ``tol`` and every
equality row of MuJoCo's constraint, ``efc_pos``, is below ``tol``). Each point is seeded by the
previous settled state (continuation), optionally with a secant predictor. Positions are read from
``site_xpos`` after ``mj_fwdPosition`` of the final state, never from the pre-step arrays.

Failures are loud: an unsettled point, a drive that did not reach its target or a branch jump
sets ``ok = False``, adds a line to ``messages`` and emits a ``SweepWarning`` (or raises
``SweepFailure`` with ``strict=True``).
"""

from __future__ import annotations

import math
import os
import time
import warnings

import mujoco
import numpy as np

from .continuation import MIN_STEP_REL, Walker
from .geometry import axis_angle_deg, camber_toe_deg, detect_branch_jumps, planar_angle_deg, step_rates
from .measurement import (
    SweepFailure,
    SweepMeasurement,
    SweepWarning,
    WheelMeasurement,
    WheelSpec,
    unrepresented_line,
)
from .model import (
    Drive,
    ModelError,
    all_site_names,
    load,
    mujoco_warnings,
    site_ids,
)
from .settle import SettleOptions, _Settler
from .wording import DriveText

#: Most points one sweep takes (each is a MuJoCo settle of up to ``max_steps`` steps): a range such
#: as [0, 1e11] rad at the default 2° per point would otherwise allocate and step for hours.
MAX_SWEEP_POINTS = 100_000


def _default_values(m: mujoco.MjModel, drv: Drive, md, wheel: WheelSpec | None, points: int | None):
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
        self.load_warnings = _distinct(self.load_warnings + said)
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

    def _plan(self, vals: np.ndarray) -> tuple[list[tuple[float, int, int | None]], int]:
        """Order of the continuation: ``(value, index, restart)`` items.

        ``index`` >= 0 is a sweep point, < 0 an approach point (not reported). ``restart`` is None
        (continue from the current state), -1 (start from the reference pose) or a sweep index whose
        settled state seeds a new chain. A monotonic sweep that brackets the reference is run
        outward from the point nearest the reference, both ways, so no approach is needed; any other
        sweep walks from the reference to ``values[0]`` first, in steps no larger than the sweep's
        own (but at most ~40 of them: a fine sweep need not approach finely).
        """
        ref, n = self.reference, vals.size
        span = float(np.ptp(vals)) if n > 1 else 0.0
        dv = np.diff(vals)
        dmax = max(float(np.max(np.abs(dv))) if n > 1 else 0.0, span / 40.0)
        if dmax <= 0:
            dmax = math.radians(2.0) if self.drive.kind == "hinge" else 0.005
        monotonic = n > 1 and (bool(np.all(dv > 0)) or bool(np.all(dv < 0)))
        outward = monotonic and float(vals.min()) <= ref <= float(vals.max())
        j0 = int(np.argmin(np.abs(vals - ref))) if outward else 0
        k = int(math.ceil(abs(vals[j0] - ref) / dmax - 1e-9))
        app = np.linspace(ref, vals[j0], k + 1)[1:-1] if k > 1 else np.empty(0)
        plan: list[tuple[float, int, int | None]] = [(float(v), -1 - a, None) for a, v in enumerate(app)]
        if outward:
            plan += [(float(vals[j]), j, None) for j in range(j0, -1, -1)]
            plan += [(float(vals[j]), j, j0 if j == j0 + 1 else None) for j in range(j0 + 1, n)]
        else:
            plan += [(float(vals[j]), j, None) for j in range(n)]
        v0, i0, _ = plan[0]
        plan[0] = (v0, i0, -1)
        return plan, app.size

    def _walker(self, plan: list[tuple[float, int, int | None]]) -> Walker:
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
        d = st.d
        vals = (self.default_values(points) if values is None
                else np.atleast_1d(np.asarray(values, dtype=float)))
        if vals.ndim != 1 or vals.size == 0 or not np.all(np.isfinite(vals)):
            raise ModelError("drive values must be a non-empty list of finite numbers (--range LOW HIGH)")
        if vals.size > MAX_SWEEP_POINTS:
            raise ModelError(f"{vals.size} drive values, more than the {MAX_SWEEP_POINTS} a sweep takes (--points)")
        msgs: list[str] = [self.reference_problem] if self.reference_problem else []
        n = vals.size
        plan, n_app = self._plan(vals)
        allsites = sid.size == m.nsite and np.array_equal(sid, np.arange(m.nsite))
        xpos = np.full((n, m.nsite, 3), np.nan)
        efc = np.zeros((n, st.ne))
        qpos = np.full((n, m.nq), np.nan)
        steps = np.zeros(n, int)
        settled = np.zeros(n, bool)
        reached = np.ones(n, bool)
        fwd, site_xpos, dqpos = mujoco.mj_fwdPosition, d.site_xpos, st.qpos
        walker = self._walker(plan)
        app_steps = 0
        app_fail = None
        limits: list[tuple[float, list[int]]] = []     # (limit position, stations of its chain beyond it)
        beyond: list[int] | None = None                 # set once this chain stopped at a limit position
        t0 = time.perf_counter()
        # MuJoCo's own warnings (e.g. unstable simulation) become messages, not stderr noise
        with mujoco_warnings() as said:
            for v, i, restart in plan:
                if restart is not None:
                    # a new chain of continuation: from the reference pose or from a settled sweep point
                    beyond = None
                    if restart < 0 or not settled[restart]:
                        walker.reset(self.reference, self.reference_qpos, [])
                    else:
                        walker.reset(float(vals[restart]), qpos[restart],
                                     [(float(vals[j]), qpos[j]) for j in (restart - 1, restart)
                                      if 0 <= j < n and settled[j]])
                if beyond is not None:
                    if i >= 0:
                        reached[i] = False
                        beyond.append(i)
                    continue
                if self.state_finite:
                    k, ok, lim = walker.advance(v)      # leaves the state forward-computed
                else:
                    k, ok, lim = 0, False, None   # a non-finite reference pose: stepping nan teaches nothing
                    dqpos[:] = np.nan
                    fwd(m, d)
                if i < 0:
                    app_steps += k
                if lim is not None:
                    # past a limit position the drive cannot carry this branch on: the chain stops here
                    beyond = [i] if i >= 0 else []
                    limits.append((lim, beyond))
                    if i >= 0:
                        reached[i] = False
                        steps[i] = k
                    continue
                if i >= 0:
                    steps[i], settled[i] = k, ok
                    xpos[i] = site_xpos            # contiguous copy; the site subset is taken after the loop
                    qpos[i] = dqpos
                    efc[i] = d.efc_pos[:st.ne]
                elif not ok and app_fail is None:
                    app_fail = v
                if not ok and self.state_finite and not np.all(np.isfinite(dqpos)):
                    # the state blew up (an unchecked walk): the next point starts again from the reference
                    walker.reset(self.reference, self.reference_qpos, [])
        elapsed = time.perf_counter() - t0
        # after the specific lines (non-finite state, unsettled points), which say more
        msgs += [f"MuJoCo warned: {w}" for w in _distinct(self.load_warnings + said)[:5]]
        if app_fail is not None:
            msgs.append(f"approach from the reference to the sweep not settled at drive {self.text.value(app_fail)}")
        paths = xpos if allsites else xpos[:, sid]
        viol = np.abs(efc[:, st.loop_rows]).max(axis=1) if st.loop_rows.size else np.zeros(n)
        actual = qpos[:, drv.qpos_adr].copy()
        msgs += [self.text.limit(lim, beyond, vals) for lim, beyond in limits]
        return self._measure(vals, paths, qpos, actual, viol, steps, settled, reached, elapsed, msgs, app_steps,
                             strict, warn)

    def _measure(self, vals, paths, qpos, actual, viol, steps, settled, reached, elapsed, msgs, app_steps,
                 strict, warn) -> SweepMeasurement:
        opt, names, drv, ref_pos = self.opt, self.sites, self.drive, self.reference_positions
        derr = actual - vals
        # settling tolerance is per step; the final state may sit a little above it, so judge at 1e3 tol
        bad_tol = opt.tol * 1e3
        # a nan in a site position or in qpos (a NaN in the model, an exploded state) is never a
        # measurement, settled or not: without this check the CSV would be nan and the verdict OK
        finite = (np.isfinite(qpos).all(axis=1) & np.isfinite(paths).reshape(len(vals), -1).all(axis=1)
                  & np.isfinite(viol) & np.isfinite(actual))
        pts = self.text.points
        for a, b in _runs(np.flatnonzero(~settled & finite & reached)):
            msgs.append(f"{pts(a, b, vals)}: not settled after {opt.max_steps} mj_step each (worst equality "
                        f"violation {viol[a:b + 1].max():.2e}, "
                        f"worst drive error {np.abs(derr[a:b + 1]).max():.2e})")
        big = np.flatnonzero(settled & ((viol > bad_tol) | (np.abs(derr) > bad_tol)))
        for a, b in _runs(big):
            msgs.append(f"{pts(a, b, vals)}: residual too large after settling (equality violation "
                        f"{viol[a:b + 1].max():.2e}, drive error {np.abs(derr[a:b + 1]).max():.2e})")
        for a, b in _runs(np.flatnonzero(~finite & reached)):
            bad = [nm for j, nm in enumerate(names) if not np.all(np.isfinite(paths[a:b + 1, j]))]
            what = f"site(s) {', '.join(bad[:5])}" if bad else "qpos"
            msgs.append(f"{pts(a, b, vals)}: non-finite MuJoCo state ({what} nan/inf)")
        # A checked walk (validate.continuation) refuses every step that leaves the branch, so the
        # rate heuristic is left to unchecked walks: next to a limit position the sites' speed per
        # unit drive grows without bound, and two stations 0.0046° apart there read as a "jump"
        # of 5x the neighbours' rate on a sweep that followed its branch to 1e-12 (a false FAIL).
        # Settled points are judged in order, skipping unsettled ones, so that a jump hidden behind
        # an unsettled point is still reported.
        good = np.flatnonzero(settled & finite) if not self.checked else np.zeros(0, int)
        sub = detect_branch_jumps(vals[good], paths[good], opt.jump_ratio, opt.jump_window, opt.jump_floor)
        jumps = [int(good[k]) for k in sub]
        if sub:
            disp, rate = step_rates(vals[good], paths[good])
            for k in sub:
                a, b = int(good[k - 1]), int(good[k])
                msgs.append(f"branch jump between point {a} ({self.text.value(vals[a])}) and {b} "
                            f"({self.text.value(vals[b])}): sites moved {disp[k]:.3g} in one step, "
                            f"{rate[k]:.3g} per unit drive vs "
                            f"~{_neighbour_rate(rate, k, opt.jump_window):.3g} nearby")
        wm = None
        wheel = self.wheel
        if wheel is not None:
            ic, ia = names.index(wheel.centre), names.index(wheel.axis_point)
            side = wheel.side
            if side == "auto":
                side = "left" if ref_pos[ic, 1] >= 0 else "right"
            cam, toe = camber_toe_deg(paths[:, ic], paths[:, ia], side)
            cam0, toe0 = camber_toe_deg(ref_pos[ic], ref_pos[ia], side)
            dc = paths[:, ic] - ref_pos[ic]
            wm = WheelMeasurement(side=side, camber_deg=cam, toe_deg=toe, longitudinal=dc[:, 0],
                                  lateral=dc[:, 1], vertical=dc[:, 2], reference_centre=ref_pos[ic].copy(),
                                  reference_camber_deg=float(cam0), reference_toe_deg=float(toe0))
        ang = {nm: (axis_angle_deg(paths[:, names.index(a)], paths[:, names.index(b)], *self.frames[nm])
                    if nm in self.frames else planar_angle_deg(paths[:, names.index(a)], paths[:, names.index(b)]))
               for nm, (a, b) in self.segments.items()}
        m = self.model
        unrep = list(self.metadata.unrepresented)
        notices: list[str] = []
        if unrep:
            line = unrepresented_line(unrep)
            if self.allow_unrepresented:
                notices.append(f"WARNING: {line}; accepted (--allow-unrepresented), this is not a proof")
            else:
                msgs.insert(0, line)
        res = SweepMeasurement(
            source=self.source, drive=drv, values=vals, drive_actual=actual, reference=self.reference,
            sites=list(names), paths=paths, reference_positions=ref_pos.copy(), angles=ang,
            angle_segments=dict(self.segments), wheel=wm, settled=settled, steps=steps, eq_violation=viol,
            drive_error=derr, branch_jumps=jumps, reached=reached, messages=msgs, qpos=qpos, elapsed_s=elapsed,
            reference_steps=self.reference_steps, approach_steps=app_steps,
            unrepresented=unrep, allow_unrepresented=self.allow_unrepresented, notices=notices,
            length_unit=self.metadata.length_unit,
            options={"max_steps": opt.max_steps, "tol": opt.tol, "predictor": opt.predictor,
                     "quasi_static": None if opt.quasi_static is None else vars(opt.quasi_static).copy(),
                     "timestep": float(m.opt.timestep), "integrator": int(m.opt.integrator)})
        if msgs:
            if strict:
                res.raise_if_failed()
            if warn:
                more = f"\n  ... {len(msgs) - 5} more" if len(msgs) > 5 else ""
                head = "\n  ".join(msgs[:5])
                warnings.warn(f"MuJoCo sweep of {self.source}: {len(msgs)} problem(s):\n  {head}{more}",
                              SweepWarning, stacklevel=3)
        return res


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



def _distinct(texts: list[str]) -> list[str]:
    """MuJoCo warnings without repeats (they differ only by their trailing ``Time = ...``)."""
    return list(dict.fromkeys(t.split(" Time = ")[0].strip() for t in texts))


def _runs(idx: np.ndarray) -> list[tuple[int, int]]:
    """Consecutive index runs as (first, last) pairs, so 300 failed points make one message."""
    out: list[tuple[int, int]] = []
    for i in idx.tolist():
        if out and i == out[-1][1] + 1:
            out[-1] = (out[-1][0], i)
        else:
            out.append((i, i))
    return out


def _neighbour_rate(rate: np.ndarray, k: int, w: int) -> float:
    nb = [rate[j] for j in range(max(1, k - w), min(len(rate), k + w + 1)) if j != k and np.isfinite(rate[j])]
    return float(np.median(nb)) if nb else float("nan")


__all__ = ["SettleOptions", "SweepFailure", "SweepMeasurement", "SweepWarning", "Sweeper", "WheelMeasurement",
           "WheelSpec", "sweep"]
