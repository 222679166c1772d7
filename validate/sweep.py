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
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .geometry import camber_toe_deg, detect_branch_jumps, planar_angle_deg, step_rates
from .model import Drive, QuasiStatic, all_site_names, load, read_metadata, site_ids


class SweepWarning(UserWarning):
    """A sweep did not fully succeed (see ``SweepMeasurement.messages``)."""


class SweepFailure(RuntimeError):
    """Raised by ``sweep(..., strict=True)`` or ``SweepMeasurement.raise_if_failed()``."""


@dataclass(frozen=True)
class WheelSpec:
    """A wheel to measure: two sites on its spin axis.

    Attributes
    ----------
    centre : str
        Site at the wheel centre.
    axis_point : str
        Site on the spin axis, inboard of the centre; spin axis ``a = centre - axis_point``.
    side : {"left", "right", "auto"}
        Vehicle side (ISO 8855: left is y > 0). ``"auto"``: from the sign of the centre's y in
        the reference pose.
    """

    centre: str
    axis_point: str
    side: str = "auto"


@dataclass(frozen=True)
class SettleOptions:
    """How a sweep point is settled and judged.

    Attributes
    ----------
    max_steps : int
        ``mj_step`` cap per point; reaching it without settling is a failure.
    tol : float
        Settled when one step moves ``qpos`` by less than ``tol`` (``timestep * |qvel|``, rad or
        length) and every equality residual ``|efc_pos|`` is below ``tol``.
    predictor : bool
        Seed each point by secant extrapolation of the two previous settled states (through
        ``mj_differentiatePos`` / ``mj_integratePos``, so ball-joint quaternions stay unit). Saves
        1-2 steps a point; set False for a pure previous-state seed.
    quasi_static : QuasiStatic or None
        Solver options applied to a private copy of the model; ``None`` keeps the file's options.
    jump_ratio, jump_window, jump_floor : float, int, float
        Branch-jump detector parameters (see ``geometry.detect_branch_jumps``).
    """

    max_steps: int = 200
    tol: float = 1e-10
    predictor: bool = True
    quasi_static: QuasiStatic | None = field(default_factory=QuasiStatic)
    jump_ratio: float = 5.0
    jump_window: int = 3
    jump_floor: float = 1e-9


@dataclass
class WheelMeasurement:
    """Wheel quantities along a sweep (ISO 8855: x forward, y left, z up).

    Attributes
    ----------
    side : str
        ``"left"`` or ``"right"``.
    camber_deg, toe_deg : (N,) arrays
        Absolute camber (+ = top outboard) and toe (+ = toe-in), deg.
    longitudinal, lateral, vertical : (N,) arrays
        Wheel-centre displacement from the reference pose along x, y, z (length unit). ``lateral`` is
        the plain y change (+ = towards the vehicle's left), for either side.
    reference_centre : (3,) array
        Wheel centre in the reference pose.
    reference_camber_deg, reference_toe_deg : float
        Camber and toe in the reference pose.
    """

    side: str
    camber_deg: np.ndarray
    toe_deg: np.ndarray
    longitudinal: np.ndarray
    lateral: np.ndarray
    vertical: np.ndarray
    reference_centre: np.ndarray
    reference_camber_deg: float
    reference_toe_deg: float


@dataclass
class SweepMeasurement:
    """The result of ``sweep``. Array axes: N sweep points, S sites.

    Attributes
    ----------
    source : str
        File path (or ``"<MjModel>"``) the model came from.
    drive : Drive
        The resolved drive (joint, equality, kind, qpos0).
    values : (N,) array
        Commanded absolute drive values (rad for a hinge, length for a slide).
    drive_actual : (N,) array
        ``qpos`` of the drive joint after settling (absolute, same unit).
    reference : float
        Drive value of the reference pose (default the written pose, ``qpos0``).
    sites : list[str]
        Measured sites; ``paths[:, j]`` belongs to ``sites[j]``.
    paths : (N, S, 3) array
        Site positions ``site_xpos`` (length unit).
    reference_positions : (S, 3) array
        Site positions in the reference pose.
    angles : dict[str, np.ndarray]
        Planar angle of each requested segment (deg, from +x, unwrapped).
    angle_segments : dict[str, tuple[str, str]]
        The (from, to) sites of each angle.
    wheel : WheelMeasurement or None
    settled : (N,) bool array
    steps : (N,) int array
        ``mj_step`` calls used per point.
    eq_violation : (N,) array
        Largest ``|efc_pos|`` over the equality rows other than the drive's (loop closures, rods),
        at the final state (length or rad).
    drive_error : (N,) array
        ``drive_actual - values``.
    branch_jumps : list[int]
        Point indices reached by a discontinuous step.
    messages : list[str]
        One line per problem; empty when ``ok``.
    qpos : (N, nq) array
        Full settled configuration per point.
    elapsed_s : float
        Wall time of the sweep loop (excluding load and reference), s.
    """

    source: str
    drive: Drive
    values: np.ndarray
    drive_actual: np.ndarray
    reference: float
    sites: list[str]
    paths: np.ndarray
    reference_positions: np.ndarray
    angles: dict[str, np.ndarray]
    angle_segments: dict[str, tuple[str, str]]
    wheel: WheelMeasurement | None
    settled: np.ndarray
    steps: np.ndarray
    eq_violation: np.ndarray
    drive_error: np.ndarray
    branch_jumps: list[int]
    messages: list[str]
    qpos: np.ndarray
    elapsed_s: float
    reference_steps: int = 0
    approach_steps: int = 0
    options: dict = field(default_factory=dict)
    mujoco_version: str = mujoco.__version__

    # ---- status ------------------------------------------------------------------------------
    @property
    def ok(self) -> bool:
        """True when every point settled, the drive followed and no branch jump was seen."""
        return not self.messages

    @property
    def points_per_s(self) -> float:
        """Sweep throughput, points per second of ``elapsed_s``."""
        return len(self.values) / self.elapsed_s if self.elapsed_s > 0 else math.inf

    def raise_if_failed(self) -> None:
        """Raise ``SweepFailure`` listing every problem, if there is any."""
        if self.messages:
            raise SweepFailure(f"MuJoCo sweep of {self.source} failed:\n  " + "\n  ".join(self.messages))

    def path(self, site: str) -> np.ndarray:
        """(N, 3) positions of ``site`` (length unit)."""
        return self.paths[:, self.sites.index(site)]

    # ---- tables --------------------------------------------------------------------------------
    def curves(self, length_scale: float = 1000.0, length_unit: str = "mm") -> dict[str, np.ndarray]:
        """Named curves, abscissa first, with the unit in each name (``camber_deg``).

        Parameters
        ----------
        length_scale, length_unit : float, str
            Lengths are multiplied by ``length_scale`` and suffixed ``_<length_unit>`` (default: a
            model in m reported in mm). Use ``1.0, "u"`` for unitless planar examples.

        Returns
        -------
        dict[str, (N,) array]
            With a wheel: ``travel_<u>`` (commanded drive minus reference), ``camber_deg``,
            ``toe_deg``, ``lateral_<u>``, ``longitudinal_<u>``, ``vertical_<u>``; otherwise
            ``drive_deg`` / ``drive_<u>`` (absolute command). Then angles ``<name>_deg``, the
            measured drive ``drive_actual_*`` and every site's ``<site>_x_<u>``, ``_y_``, ``_z_``.
        """
        s, u = length_scale, length_unit
        hinge = self.drive.kind == "hinge"
        out: dict[str, np.ndarray] = {}
        if self.wheel is not None and not hinge:
            out[f"travel_{u}"] = (self.values - self.reference) * s
        elif hinge:
            out["drive_deg"] = np.degrees(self.values)
        else:
            out[f"drive_{u}"] = self.values * s
        if self.wheel is not None:
            w = self.wheel
            if hinge:
                out[f"vertical_{u}"] = w.vertical * s
            out["camber_deg"] = w.camber_deg
            out["toe_deg"] = w.toe_deg
            out[f"lateral_{u}"] = w.lateral * s
            out[f"longitudinal_{u}"] = w.longitudinal * s
            if not hinge:
                out[f"vertical_{u}"] = w.vertical * s
        for name, a in self.angles.items():
            out[f"{name}_deg"] = a
        out["drive_actual_deg" if hinge else f"drive_actual_{u}"] = (
            np.degrees(self.drive_actual) if hinge else self.drive_actual * s)
        for j, nm in enumerate(self.sites):
            for k, ax in enumerate("xyz"):
                out[f"{nm}_{ax}_{u}"] = self.paths[:, j, k] * s
        return out

    def to_csv(self, path: str | os.PathLike, length_scale: float = 1000.0, length_unit: str = "mm",
               columns: list[str] | None = None) -> None:
        """Write ``curves()`` (or the chosen ``columns``) as a golden-style CSV with provenance."""
        from .curves import write_curves
        c = self.curves(length_scale, length_unit)
        if columns is not None:
            c = {k: c[k] for k in columns}
        write_curves(path, c, provenance=self.provenance())

    def provenance(self) -> str:
        """One line: source, drive, MuJoCo version, status."""
        return (f"source={self.source}; drive={self.drive.equality}/{self.drive.joint} ({self.drive.kind}); "
                f"points={len(self.values)}; mujoco={self.mujoco_version}; ok={self.ok}; "
                f"max_eq_violation={float(np.max(self.eq_violation, initial=0.0)):.3g}")

    def to_dict(self) -> dict:
        """JSON-able summary and arrays (model units: rad, length)."""
        d = {
            "source": self.source,
            "mujoco_version": self.mujoco_version,
            "ok": self.ok,
            "messages": list(self.messages),
            "drive": {"joint": self.drive.joint, "equality": self.drive.equality, "kind": self.drive.kind,
                      "qpos0": self.drive.qpos0, "equality_added": self.drive.added},
            "reference": self.reference,
            "values": self.values.tolist(),
            "drive_actual": self.drive_actual.tolist(),
            "drive_error": self.drive_error.tolist(),
            "settled": self.settled.tolist(),
            "steps": self.steps.tolist(),
            "eq_violation": self.eq_violation.tolist(),
            "max_eq_violation": float(np.max(self.eq_violation, initial=0.0)),
            "branch_jumps": list(self.branch_jumps),
            "sites": list(self.sites),
            "paths": {nm: self.paths[:, j].tolist() for j, nm in enumerate(self.sites)},
            "angles_deg": {k: v.tolist() for k, v in self.angles.items()},
            "angle_segments": {k: list(v) for k, v in self.angle_segments.items()},
            "elapsed_s": self.elapsed_s,
            "points_per_s": self.points_per_s,
            "reference_steps": self.reference_steps,
            "approach_steps": self.approach_steps,
            "options": self.options,
        }
        if self.wheel is not None:
            w = self.wheel
            d["wheel"] = {"side": w.side, "camber_deg": w.camber_deg.tolist(), "toe_deg": w.toe_deg.tolist(),
                          "longitudinal": w.longitudinal.tolist(), "lateral": w.lateral.tolist(),
                          "vertical": w.vertical.tolist(), "reference_centre": w.reference_centre.tolist(),
                          "reference_camber_deg": w.reference_camber_deg,
                          "reference_toe_deg": w.reference_toe_deg}
        return _jsonable(d)

    def summary(self) -> str:
        """A few readable lines: status, steps, residuals, throughput."""
        n = len(self.values)
        lines = [f"{'OK' if self.ok else 'FAILED'}: {n} points of {self.drive.joint} ({self.drive.kind}) "
                 f"in {self.elapsed_s * 1e3:.2f} ms ({self.points_per_s:,.0f} points/s)",
                 f"  steps/point min {self.steps.min() if n else 0} median "
                 f"{float(np.median(self.steps)) if n else 0:g} max {self.steps.max() if n else 0}; "
                 f"max equality violation {float(np.max(self.eq_violation, initial=0)):.2e}; "
                 f"max |drive error| {float(np.max(np.abs(self.drive_error), initial=0)):.2e}"]
        lines += [f"  {m}" for m in self.messages[:20]]
        if len(self.messages) > 20:
            lines.append(f"  ... {len(self.messages) - 20} more")
        return "\n".join(lines)


# ---- the sweep ---------------------------------------------------------------------------------

class _Settler:
    """Holds the model, data and cached views; ``settle`` is the per-point hot path."""

    def __init__(self, m: mujoco.MjModel, drv: Drive, opt: SettleOptions):
        self.m, self.drv, self.opt = m, drv, opt
        self.d = mujoco.MjData(m)
        self.d.eq_active[drv.eq_id] = 1
        mujoco.mj_fwdPosition(m, self.d)
        self.ne = int(self.d.ne)
        # MuJoCo puts the equality rows first in efc_*; every residual read relies on it
        if not np.all(self.d.efc_type[:self.ne] == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)):
            raise RuntimeError("unexpected efc row order: equality rows are not first")
        ids = np.asarray(self.d.efc_id[:self.ne])
        self.loop_rows = np.flatnonzero(ids != drv.eq_id)
        self.vtol2 = (opt.tol / m.opt.timestep) ** 2
        # plain vector arithmetic is exact for the predictor unless a ball/free joint has a quaternion
        self.linear_q = m.nq == m.nv
        self.dq1 = np.zeros(m.nv)
        self.dq2 = np.zeros(m.nv)
        # fixed-size MjData buffers: the views stay valid for the life of d (efc_* do not: per step)
        self.qpos, self.qvel = self.d.qpos, self.d.qvel
        self.eq_data = m.eq_data
        self.last_n = 1

    def settle(self, value: float) -> tuple[int, bool]:
        m, d = self.m, self.d
        self.eq_data[self.drv.eq_id, 0] = value - self.drv.qpos0
        qvel, vtol2, tol, ne = self.qvel, self.vtol2, self.opt.tol, self.ne
        step = mujoco.mj_step
        # the previous point needed last_n steps: take all but the last one in one C call (no
        # per-step Python check), then check after every step
        n = max(1, min(self.last_n - 1, self.opt.max_steps))
        step(m, d, n)
        while True:
            if qvel @ qvel < vtol2:
                # efc_pos is from this step's forward pass (the pre-step state): a step that moved
                # nothing means it holds for the final state too (rechecked after fwdPosition)
                if ne == 0 or np.abs(d.efc_pos[:ne]).max() < tol:
                    self.last_n = n
                    return n, True
            if n >= self.opt.max_steps:
                self.last_n = 1
                return n, False
            step(m, d)
            n += 1

    def predict(self, q0: np.ndarray | None, q1: np.ndarray, q2: np.ndarray, u: tuple) -> None:
        """Seed the state by extrapolating the settled states ``q0, q1, q2`` (at drive values
        ``u[0..2]``) to ``u[3]``: quadratic with three states, secant with two (``q0 = None``).
        In the tangent space at ``q2`` (``mj_differentiatePos``) so quaternions stay unit."""
        m = self.m
        u0, u1, u2, u3 = u
        if self.linear_q:
            x1 = q1 - q2
            x0 = None if q0 is None else q0 - q2
        else:
            mujoco.mj_differentiatePos(m, self.dq1, 1.0, q2, q1)
            x1 = self.dq1
            x0 = None
            if q0 is not None:
                mujoco.mj_differentiatePos(m, self.dq2, 1.0, q2, q0)
                x0 = self.dq2
        if x0 is None:
            dx = x1 * ((u3 - u2) / (u1 - u2))
        else:
            # Lagrange through (u0, x0), (u1, x1), (u2, 0) evaluated at u3
            l0 = (u3 - u1) * (u3 - u2) / ((u0 - u1) * (u0 - u2))
            l1 = (u3 - u0) * (u3 - u2) / ((u1 - u0) * (u1 - u2))
            dx = l0 * x0 + l1 * x1
        if self.linear_q:
            self.qpos[:] = q2 + dx
        else:
            self.qpos[:] = q2
            mujoco.mj_integratePos(m, self.qpos, dx, 1.0)
        self.qvel[:] = 0.0

    def loop_violation(self) -> float:
        """Largest loop-closure ``|efc_pos|`` of the current state (after ``mj_fwdPosition``)."""
        e = self.d.efc_pos[:self.ne]
        return float(np.abs(e[self.loop_rows]).max()) if self.loop_rows.size else 0.0


def _default_values(m: mujoco.MjModel, drv: Drive, md, wheel: WheelSpec | None, points: int | None):
    if md.drive_range is not None:
        lo, hi = md.drive_range
    elif wheel is not None and drv.kind == "slide":
        # a suspension without a declared range: ±100 mm of wheel travel (model in m)
        lo, hi = drv.qpos0 - 0.1, drv.qpos0 + 0.1
    elif drv.kind == "hinge" and m.jnt_limited[drv.joint_id]:
        lo, hi = (float(x) for x in m.jnt_range[drv.joint_id])
    else:
        raise ValueError("no drive values given and none in the model (natsynth:drive_range); pass values=")
    if points is None:
        # about 2° per point for a crank (continuation), 41 points for a slide
        points = max(2, math.ceil(abs(hi - lo) / math.radians(2.0)) + 1) if drv.kind == "hinge" else 41
    return np.linspace(lo, hi, points)


class Sweeper:
    """A model prepared for repeated sweeps: parsed, drive resolved, reference pose settled once.

    ``sweep(...)`` is ``Sweeper(...).run(values)``; keep a ``Sweeper`` to sweep the same model many
    times without re-parsing the XML or reallocating ``MjData`` (benchmarks, optimisation loops).

    Parameters
    ----------
    model, drive, sites, wheel, angles, reference, settle
        As for ``sweep``.
    """

    def __init__(self, model: str | os.PathLike | mujoco.MjModel | mujoco.MjSpec, drive: str | None = None,
                 sites: list[str] | None = None, wheel: WheelSpec | None = None,
                 angles: dict[str, tuple[str, str]] | list | None = None, *, reference: float | None = None,
                 settle: SettleOptions | None = None):
        self.opt = opt = settle or SettleOptions()
        self.model, self.drive, self.source = load(model, drive, opt.quasi_static)
        m, drv = self.model, self.drive
        self.metadata = md = read_metadata(m)
        if wheel is None and md.wheel is not None:
            side = md.wheel[2] if md.wheel[2] in ("left", "right") else "auto"
            wheel = WheelSpec(md.wheel[0], md.wheel[1], side)
        self.wheel = wheel
        if angles is None:
            segs = {nm: (s[0], s[1]) for nm, (kind, s) in md.outputs.items()
                    if kind == "angle" and len(s) == 2}
        elif isinstance(angles, dict):
            segs = {k: (v[0], v[1]) for k, v in angles.items()}
        else:
            segs = {f"{a}-{b}": (a, b) for a, b in angles}
        self.segments = segs
        names = list(sites) if sites is not None else (list(md.points) or all_site_names(m))
        extras = ([wheel.centre, wheel.axis_point] if wheel else []) + [s for ab in segs.values() for s in ab]
        for extra in extras:
            if extra not in names:
                names.append(extra)
        self.sites = names
        self.sid = site_ids(m, names)
        self.reference = drv.qpos0 if reference is None else float(reference)
        self.st = st = _Settler(m, drv, opt)
        d = st.d
        # reference (design) pose: settle from qpos0 at the reference value, once
        self.reference_steps, ok = st.settle(self.reference)
        mujoco.mj_fwdPosition(m, d)
        self.reference_positions = np.array(d.site_xpos[self.sid])
        self.reference_violation = st.loop_violation()
        self.reference_qpos = d.qpos.copy()
        self.reference_problem = ""
        if not ok or self.reference_violation > opt.tol * 1e3:
            self.reference_problem = (f"reference pose (drive {self.reference:.6g}) not settled: "
                                      f"{self.reference_steps} steps, equality violation "
                                      f"{self.reference_violation:.2e}")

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

    def run(self, values: np.ndarray | list[float] | None = None, *, points: int | None = None,
            strict: bool = False, warn: bool = True) -> SweepMeasurement:
        """Sweep from the reference pose through ``values``; see ``sweep``."""
        m, drv, opt, st, sid = self.model, self.drive, self.opt, self.st, self.sid
        d = st.d
        vals = (self.default_values(points) if values is None
                else np.atleast_1d(np.asarray(values, dtype=float)))
        if vals.ndim != 1 or vals.size == 0 or not np.all(np.isfinite(vals)):
            raise ValueError("values must be a non-empty 1-D array of finite drive values")
        msgs: list[str] = [self.reference_problem] if self.reference_problem else []
        n = vals.size
        plan, n_app = self._plan(vals)
        allsites = sid.size == m.nsite and np.array_equal(sid, np.arange(m.nsite))
        xpos = np.empty((n, m.nsite, 3))
        efc = np.zeros((n, st.ne))
        qpos = np.empty((n, m.nq))
        steps = np.zeros(n, int)
        settled = np.zeros(n, bool)
        app_q = np.empty((max(n_app, 1), m.nq))
        fwd, settle, predict = mujoco.mj_fwdPosition, st.settle, st.predict
        site_xpos, dqpos, dqvel, ne = d.site_xpos, st.qpos, st.qvel, st.ne
        use_pred = opt.predictor
        app_steps = 0
        app_fail = None
        hist: list[tuple[float, np.ndarray]] = []      # last settled states of this chain (u, qpos)
        t0 = time.perf_counter()
        for v, i, restart in plan:
            if restart is not None:
                # a new chain of continuation: from the reference pose or from a settled sweep point
                if restart < 0:
                    dqpos[:] = self.reference_qpos
                    hist = [(self.reference, self.reference_qpos)]
                else:
                    dqpos[:] = qpos[restart]
                    hist = [(float(vals[j]), qpos[j]) for j in (restart - 1, restart)
                            if 0 <= j < n and settled[j]]
                dqvel[:] = 0.0
                st.last_n = 1
            if use_pred and len(hist) >= 2:
                # seed from the settled neighbours (continuation with a predictor)
                if len(hist) == 3:
                    predict(hist[0][1], hist[1][1], hist[2][1], (hist[0][0], hist[1][0], hist[2][0], v))
                else:
                    predict(None, hist[0][1], hist[1][1], (0.0, hist[0][0], hist[1][0], v))
            k, ok = settle(v)
            fwd(m, d)
            if i >= 0:
                steps[i], settled[i] = k, ok
                xpos[i] = site_xpos            # contiguous copy; the site subset is taken after the loop
                qpos[i] = dqpos
                efc[i] = d.efc_pos[:ne]
                q = qpos[i]
            else:
                app_steps += k
                q = app_q[-i - 1]
                q[:] = dqpos
                if not ok and app_fail is None:
                    app_fail = v
            if ok:
                # keep the history strictly monotonic in u, so every predictor divisor is nonzero
                if hist and hist[-1][0] == v:
                    hist[-1] = (v, q)
                else:
                    if len(hist) >= 2 and (v - hist[-1][0]) * (hist[-1][0] - hist[-2][0]) <= 0:
                        hist = hist[-1:]        # the sweep turned back
                    hist.append((v, q))
                    if len(hist) > 3:
                        del hist[0]
            else:
                hist = []
        elapsed = time.perf_counter() - t0
        if app_fail is not None:
            msgs.append(f"approach from the reference to the sweep not settled at drive {app_fail:.6g}")
        paths = xpos if allsites else xpos[:, sid]
        viol = np.abs(efc[:, st.loop_rows]).max(axis=1) if st.loop_rows.size else np.zeros(n)
        actual = qpos[:, drv.qpos_adr].copy()
        return self._measure(vals, paths, qpos, actual, viol, steps, settled, elapsed, msgs, app_steps,
                             strict, warn)

    def _measure(self, vals, paths, qpos, actual, viol, steps, settled, elapsed, msgs, app_steps,
                 strict, warn) -> SweepMeasurement:
        opt, names, drv, ref_pos = self.opt, self.sites, self.drive, self.reference_positions
        derr = actual - vals
        # settling tolerance is per step; the final state may sit a little above it, so judge at 1e3 tol
        bad_tol = opt.tol * 1e3
        for a, b in _runs(np.flatnonzero(~settled)):
            msgs.append(f"{_pts(a, b, vals)}: not settled after {opt.max_steps} mj_step each (worst equality "
                        f"violation {viol[a:b + 1].max():.2e}, "
                        f"worst drive error {np.abs(derr[a:b + 1]).max():.2e})")
        big = np.flatnonzero(settled & ((viol > bad_tol) | (np.abs(derr) > bad_tol)))
        for a, b in _runs(big):
            msgs.append(f"{_pts(a, b, vals)}: residual too large after settling (equality violation "
                        f"{viol[a:b + 1].max():.2e}, drive error {np.abs(derr[a:b + 1]).max():.2e})")
        # judge the settled points in order, skipping unsettled ones, so that a jump hidden behind an
        # unsettled point (typically at a limit position) is still reported
        good = np.flatnonzero(settled)
        sub = detect_branch_jumps(vals[good], paths[good], opt.jump_ratio, opt.jump_window, opt.jump_floor)
        jumps = [int(good[k]) for k in sub]
        if sub:
            disp, rate = step_rates(vals[good], paths[good])
            for k in sub:
                a, b = int(good[k - 1]), int(good[k])
                msgs.append(f"branch jump between point {a} (drive {vals[a]:.6g}) and {b} "
                            f"(drive {vals[b]:.6g}): sites moved {disp[k]:.3g} in one step, "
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
        ang = {nm: planar_angle_deg(paths[:, names.index(a)], paths[:, names.index(b)])
               for nm, (a, b) in self.segments.items()}
        m = self.model
        res = SweepMeasurement(
            source=self.source, drive=drv, values=vals, drive_actual=actual, reference=self.reference,
            sites=list(names), paths=paths, reference_positions=ref_pos.copy(), angles=ang,
            angle_segments=dict(self.segments), wheel=wm, settled=settled, steps=steps, eq_violation=viol,
            drive_error=derr, branch_jumps=jumps, messages=msgs, qpos=qpos, elapsed_s=elapsed,
            reference_steps=self.reference_steps, approach_steps=app_steps,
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
          settle: SettleOptions | None = None, strict: bool = False, warn: bool = True) -> SweepMeasurement:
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

    Returns
    -------
    SweepMeasurement
    """
    sw = Sweeper(model, drive, sites, wheel, angles, reference=reference, settle=settle)
    return sw.run(values, points=points, strict=strict, warn=warn)


def _jsonable(x):
    """Plain JSON types; NaN/inf (not JSON) become None."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def _runs(idx: np.ndarray) -> list[tuple[int, int]]:
    """Consecutive index runs as (first, last) pairs, so 300 failed points make one message."""
    out: list[tuple[int, int]] = []
    for i in idx.tolist():
        if out and i == out[-1][1] + 1:
            out[-1] = (out[-1][0], i)
        else:
            out.append((i, i))
    return out


def _pts(a: int, b: int, vals: np.ndarray) -> str:
    if a == b:
        return f"point {a} (drive {vals[a]:.6g})"
    return f"points {a}-{b} (drive {vals[a]:.6g} to {vals[b]:.6g})"


def _neighbour_rate(rate: np.ndarray, k: int, w: int) -> float:
    nb = [rate[j] for j in range(max(1, k - w), min(len(rate), k + w + 1)) if j != k and np.isfinite(rate[j])]
    return float(np.median(nb)) if nb else float("nan")


__all__ = ["SettleOptions", "SweepFailure", "SweepMeasurement", "SweepWarning", "Sweeper", "WheelMeasurement",
           "WheelSpec", "sweep"]
