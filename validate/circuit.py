"""MuJoCo's own circuit trace: follow a mechanism through the limit positions of its input.

A driven input cannot pass a limit position (there the input reverses while the mechanism goes
on). MuJoCo finds the limit itself: the drive equality stops being satisfiable. We then release
the drive, push the mechanism through with a generalized force on the joint that was moving
fastest relative to the input, re-engage the drive at its new value and sweep back. A *branch*
is one such monotonic arc; the trace ends when the mechanism returns to its start (a closed
circuit) or after ``max_limits`` limit positions.

Only MuJoCo state is read (``qpos`` of the drive joint, ``site_xpos``); nothing here knows how
the mechanism was designed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from .model import site_ids


@dataclass
class CircuitTrace:
    """Samples of a MuJoCo circuit trace."""

    drive: np.ndarray                 # (K,) drive joint qpos (absolute: rad for a crank)
    branch: np.ndarray                # (K,) branch index (0 = the start branch)
    sites: dict[str, np.ndarray]      # name -> (K, 3)
    qpos: np.ndarray                  # (K, nq) MuJoCo states, to restart from any sample
    limits: list[dict[str, float]] = field(default_factory=list)
    closed: bool = False
    message: str = ""
    max_violation: float = 0.0
    model: mujoco.MjModel | None = None  # the compiled copy (with hold equalities) it was traced on


HOLD = "validate:hold:"  # prefix of the joint equalities we add to hold other joints


def with_hold_equalities(path: str) -> mujoco.MjModel:
    """Compile ``path`` with an inactive joint equality for every other hinge/slide joint.

    Past a limit position of the input the mechanism is moved by holding another joint instead;
    these equalities exist only in our private compiled copy, never in the user's file.
    """
    spec = mujoco.MjSpec.from_file(str(path))
    drive = next((e for e in spec.equalities if e.name == "drive"), None)
    if drive is None:
        raise KeyError(f"{path}: no equality named 'drive'")
    for j in spec.joints:
        if j.name and j.name != drive.name1 and j.type in (mujoco.mjtJoint.mjJNT_HINGE,
                                                            mujoco.mjtJoint.mjJNT_SLIDE):
            e = spec.add_equality()
            e.name, e.type, e.name1 = HOLD + j.name, mujoco.mjtEq.mjEQ_JOINT, j.name
            e.active = False
            e.solref, e.solimp = drive.solref, drive.solimp
    return spec.compile()


class Quasistatic:
    """Hold one joint (the drive, or another) at a value and let MuJoCo settle."""

    def __init__(self, model: mujoco.MjModel, drive_joint: str = "drive",
                 settle_tol: float = 1e-10, max_steps: int = 60) -> None:
        self.m = model
        self.d = mujoco.MjData(model)
        self.jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, drive_joint)
        self.eid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, "drive")
        if self.jid < 0 or self.eid < 0:
            raise KeyError(f"model has no joint/equality named {drive_joint!r}/'drive'")
        self.holds = {}  # joint id -> equality id
        for e in range(model.neq):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_EQUALITY, e) or ""
            if name.startswith(HOLD):
                self.holds[int(model.eq_obj1id[e])] = e
        self.holds[self.jid] = self.eid
        self.active = self.jid
        self.qadr = model.jnt_qposadr[self.jid]
        self.tol = settle_tol
        self.max_steps = max_steps
        mujoco.mj_forward(model, self.d)

    @property
    def value(self) -> float:
        return float(self.d.qpos[self.qadr])

    def joint_value(self, j: int) -> float:
        return float(self.d.qpos[self.m.jnt_qposadr[j]])

    def equality_violation(self) -> float:
        """Largest |efc_pos| over equality rows except the holding one (length unit / rad)."""
        d = self.d
        n = d.nefc
        if n == 0:
            return 0.0
        sel = (d.efc_type[:n] == mujoco.mjtConstraint.mjCNSTR_EQUALITY) \
            & (d.efc_id[:n] != self.holds[self.active])
        return float(np.abs(d.efc_pos[:n][sel]).max()) if sel.any() else 0.0

    def settle(self) -> bool:
        d, m = self.d, self.m
        for _ in range(self.max_steps):
            mujoco.mj_step(m, d)
            if np.abs(d.qvel).max() < self.tol:
                break
        mujoco.mj_forward(m, d)
        return bool(np.abs(d.qvel).max() < 1e3 * self.tol)

    def hold(self, j: int, value: float) -> tuple[bool, float]:
        """Hold joint ``j`` at ``value`` (absolute qpos); returns (held within 1e-9, loop violation)."""
        for jj, e in self.holds.items():
            self.d.eq_active[e] = 1 if jj == j else 0
        self.active = j
        adr = self.m.jnt_qposadr[j]
        self.m.eq_data[self.holds[j], 0] = value - self.m.qpos0[adr]
        self.settle()
        return abs(self.d.qpos[adr] - value) < 1e-9 * max(1.0, abs(value)), self.equality_violation()

    def go(self, value: float) -> tuple[bool, float]:
        """Drive the input to ``value``."""
        return self.hold(self.jid, value)

    def restore(self, qpos: np.ndarray) -> None:
        self.d.qpos[:] = qpos
        self.d.qvel[:] = 0
        mujoco.mj_forward(self.m, self.d)


def _golden(f, a: float, c: float, tol: float) -> float:
    """Minimiser of a unimodal ``f`` on [a, c]."""
    g = (math.sqrt(5) - 1) / 2
    x1, x2 = c - g * (c - a), a + g * (c - a)
    f1, f2 = f(x1), f(x2)
    while abs(c - a) > tol:
        if f1 < f2:
            c, x2, f2 = x2, x1, f1
            x1 = c - g * (c - a)
            f1 = f(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + g * (c - a)
            f2 = f(x2)
    return 0.5 * (a + c)


def trace_circuit(path: str, sites: list[str], step: float = math.radians(1.0),
                  max_limits: int = 4, max_travel: float = 4 * math.pi, loop_tol: float = 1e-8,
                  crank: bool = True) -> CircuitTrace:
    """Trace the circuit through the written pose (qpos0) of the MJCF at ``path`` with MuJoCo.

    step
        Drive increment between samples (rad for a crank).
    loop_tol
        Loop-closure violation above which a configuration does not count (length unit).

    At a limit position the joint that was moving fastest relative to the input is held instead
    and stepped on; the limit is where the input is extremal along that joint (golden-section
    search), and the input is re-engaged on the other side.
    """
    model = with_hold_equalities(path)
    qs = Quasistatic(model)
    sid = site_ids(model, sites)
    d = qs.d
    start_sites = d.site_xpos[sid].copy()
    size = max(float(np.ptp(d.site_xpos, axis=0).max()), 1e-12)
    samples_v, samples_b, samples_x, samples_q = [], [], [], []
    limits: list[dict[str, float]] = []
    worst = 0.0

    def record(branch: int) -> None:
        samples_v.append(qs.value)
        samples_b.append(branch)
        samples_x.append(d.site_xpos[sid].copy())
        samples_q.append(d.qpos.copy())

    ok, viol = qs.go(qs.value)
    record(0)
    direction, branch, travel = 1.0, 0, 0.0
    closed, message = False, "max travel reached"
    others = [j for j in qs.holds if j != qs.jid]
    while travel < max_travel:
        v_prev, q_prev = qs.value, d.qpos.copy()
        ok, viol = qs.go(v_prev + direction * step)
        if ok and viol <= loop_tol:
            worst = max(worst, viol)
            travel += step
            record(branch)
            if travel > 4 * step and np.abs(d.site_xpos[sid] - start_sites).max() < 0.5 * step * size \
                    and (not crank or abs(math.remainder(qs.value - samples_v[0], 2 * math.pi)) < step / 2):
                closed, message = True, "circuit closed"
                break
            continue
        # the input cannot advance: hold the joint that moved fastest relative to it instead
        qs.restore(q_prev)
        if len(samples_q) < 2 or not others:
            message = "limit position with no other joint to hold"
            break
        dq = samples_q[-1] - samples_q[-2]
        j = max(others, key=lambda jj: abs(dq[model.jnt_qposadr[jj]]))
        uj = qs.joint_value(j)
        du = dq[model.jnt_qposadr[j]]
        if du == 0:
            message = "limit position: no joint moves relative to the input"
            break

        def neg_input(u: float, q_prev=q_prev, j=j, direction=direction) -> float:
            qs.restore(q_prev)
            qs.hold(j, u)
            return -direction * qs.value

        # the input is extremal along u within a few of the last steps' worth of u
        u_lim = _golden(neg_input, uj, uj + 4 * du, 1e-11 * max(1.0, abs(uj)))
        qs.restore(q_prev)
        qs.hold(j, u_lim)
        v_lim = qs.value
        record(branch)  # the limit configuration closes this branch
        limits.append({"drive": v_lim, "sample": len(samples_v) - 1, "branch_before": branch,
                       "held_joint": mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)})
        if len(limits) > max_limits:
            message = f"stopped after {max_limits} limit positions"
            break
        # step the held joint on until the input has come back by half a step, then re-engage
        u = u_lim
        for _ in range(200):
            u += du / 4
            qs.hold(j, u)
            if (qs.value - v_lim) * direction < -0.5 * step:
                break
        else:
            message = f"could not pass the limit at drive {v_lim:.9g}"
            break
        direction = -direction
        branch += 1
        ok, viol = qs.go(qs.value)
        record(branch)
    return CircuitTrace(np.array(samples_v), np.array(samples_b), {
        n: np.array([x[i] for x in samples_x]) for i, n in enumerate(sites)},
        np.array(samples_q), limits, closed, message, worst, model)


def locate(trace: CircuitTrace, site: str, target: np.ndarray,
           tol: float = 1e-6) -> dict[str, Any]:
    """Where on the traced circuit MuJoCo's ``site`` passes ``target`` (same length unit).

    For each branch whose samples come near the target, MuJoCo is restarted from the nearest
    sample and driven (golden-section search on the drive value, bracketed by the neighbours on
    that branch) to the drive value that minimises the distance. Returns the best hit.
    """
    qs = Quasistatic(trace.model)
    sid = site_ids(trace.model, [site])[0]
    track = trace.sites[site]
    size = max(float(np.ptp(np.vstack([track, target[None, :]]), axis=0).max()), 1e-12)
    dist = np.linalg.norm(track - target[None, :], axis=1)
    best: dict[str, Any] = {"reached": False, "distance_rel": math.inf}
    limit_samples = {int(lm["sample"]) for lm in trace.limits}
    for b in np.unique(trace.branch):
        ks = np.flatnonzero(trace.branch == b)
        # never seed from a limit configuration: from there MuJoCo may settle on either branch
        seeds = [k for k in ks if k not in limit_samples] or list(ks)
        k = seeds[int(np.argmin(dist[seeds]))]
        # the bracket may reach the limit configuration that opens this branch (one sample before)
        first = max(ks[0] - 1, 0)
        lo_k, hi_k = max(k - 1, first), min(k + 1, ks[-1])
        a, c = sorted((trace.drive[lo_k], trace.drive[hi_k]))
        q_seed = trace.qpos[k]

        def f(v: float, q_seed=q_seed) -> float:
            qs.restore(q_seed)
            qs.go(v)
            return float(np.linalg.norm(qs.d.site_xpos[sid] - target))

        v = _golden(f, a, c, 1e-12 * max(1.0, abs(c)))
        dv = f(v)
        viol = qs.equality_violation()
        if dv / size < best["distance_rel"]:
            best = {"reached": bool(dv / size <= tol), "branch": int(b), "drive": float(v),
                    "distance_rel": dv / size, "distance": dv, "loop_violation": viol,
                    "sample": int(k)}
    return best


def drive_on_branch(trace: CircuitTrace, branch: int, value: float,
                    sites: list[str]) -> dict[str, Any]:
    """Drive MuJoCo to ``value`` on ``branch`` of a trace and read ``sites``.

    Seeded from the nearest sample of that branch (never a limit configuration), so MuJoCo
    continues along the branch. Returns positions (length unit), the drive actually held and the
    loop violation.
    """
    qs = Quasistatic(trace.model)
    sid = site_ids(trace.model, sites)
    limit_samples = {int(lm["sample"]) for lm in trace.limits}
    ks = [k for k in np.flatnonzero(trace.branch == branch) if k not in limit_samples]
    if not ks:
        raise ValueError(f"branch {branch} has no samples")
    k = ks[int(np.argmin(np.abs(trace.drive[ks] - value)))]
    qs.restore(trace.qpos[k])
    ok, viol = qs.go(value)
    return {"held": ok, "drive": qs.value, "loop_violation": viol,
            "sites": {n: qs.d.site_xpos[i].copy() for n, i in zip(sites, sid)}}
