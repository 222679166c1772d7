"""MuJoCo's own circuit trace: follow a mechanism through the limit positions of its input.

A driven input cannot pass a limit position (there the input reverses while the mechanism goes
on). MuJoCo finds the limit itself: the drive equality stops being satisfiable. We then release
the drive, push the mechanism through with a generalized force on the joint that was moving
fastest relative to the input, re-engage the drive at its new value and sweep back. A *branch*
is one such monotonic arc; the trace ends when the mechanism returns to its start (a closed
circuit: the arc through the start is then one branch) or after ``max_limits`` limit positions.

Only MuJoCo state is read (``qpos`` of the drive joint, ``site_xpos``); nothing here knows how
the mechanism was designed.
"""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np

from .circuit_locate import drive_on_branch, locate, locate_many, sequence
from .model import site_ids
from .quasistatic import HOLD, CircuitTrace, JointHold, _golden, with_hold_equalities

__all__ = ["HOLD", "CircuitTrace", "JointHold", "drive_on_branch", "locate", "locate_many", "sequence",
           "trace_circuit", "with_hold_equalities"]

#: the drive step is cut down to this fraction of ``step`` before a failed step counts as a limit
MIN_STEP_FRACTION = 1e-4
#: extra settles a shortened step may take to close its loop (ill-conditioned next to a fold)
SETTLE_MORE = 20


def trace_circuit(path: str | os.PathLike, sites: list[str], step: float = math.radians(1.0),
                  max_limits: int = 16, max_travel: float = 8 * math.pi, loop_tol: float = 1e-7,
                  crank: bool = True) -> CircuitTrace:
    """Trace the circuit through the written pose (qpos0) of the MJCF at ``path`` with MuJoCo.

    step
        Drive increment between samples (rad for a crank).
    loop_tol
        In the search for a limit position: the loop-closure violation (length unit) above which a
        state held at another joint's value is an opened loop, not a configuration. Looser than a
        settle's own tolerance (``quasistatic.SETTLE_TOL``): the search holds values right at the
        fold, where the loop closes too slowly to settle in a settle's steps.
    max_limits, max_travel
        Safety stops for a trace that never closes (a real circuit of a planar linkage has few
        limit positions; these do not depend on how many precision points the design has).

    Every sample is a settled state (``validate.settle``: the last step moved nothing and every
    equality holds). At a limit position the joint that was moving fastest relative to the input
    is held instead and stepped on; the limit is where the input is extremal along that joint
    (golden-section search), and the input is re-engaged on the other side. The trace is closed
    when, moving the way it started (after an even number of limits), it passes the start drive
    value with the sites back where they started: within the last step's own motion, so a start
    next to a limit position (where the sites move fast) closes as well as one far from it. A
    start less than a step below a limit position starts with the input decreasing instead.
    On a closed circuit the arc after the last limit is the start arc again: it is labelled 0.
    """
    tr = _Tracer(with_hold_equalities(path), sites, step, loop_tol, crank)
    closed, message = tr.run(max_limits, max_travel)
    return tr.result(closed, message)


class _Tracer:
    """One trace under way: its samples, the limits met, the way the input moves now."""

    def __init__(self, model: mujoco.MjModel, sites: list[str], step: float, loop_tol: float,
                 crank: bool) -> None:
        self.model, self.sites, self.step, self.loop_tol, self.crank = model, sites, step, loop_tol, crank
        self.qs = qs = JointHold(model)
        self.sid = site_ids(model, sites)
        d = qs.d
        self.start_sites = d.site_xpos[self.sid].copy()
        self.size = max(float(np.ptp(d.site_xpos, axis=0).max()), 1e-12)
        self.v: list[float] = []
        self.b: list[int] = []
        self.x: list[np.ndarray] = []
        self.q: list[np.ndarray] = []
        self.limits: list[dict[str, float]] = []
        self.worst, self.branch, self.travel = 0.0, 0, 0.0
        self.crossing = 0.0  # fractional sample index where a closed trace is back at its start
        qs.go(qs.value)
        self.record()
        self.v0 = self.v[0]
        # a start within one step of a limit position cannot go up: start down instead (the limit
        # is then met at the end of the circuit, with samples before it to find it from)
        ok, _ = qs.go(self.v0 + step)
        self.direction = self.start_direction = 1.0 if ok else -1.0
        qs.restore(self.q[0])
        self.others = [j for j in qs.holds if j != qs.jid]

    def record(self) -> None:
        d = self.qs.d
        self.v.append(self.qs.value)
        self.b.append(self.branch)
        self.x.append(d.site_xpos[self.sid].copy())
        self.q.append(d.qpos.copy())

    def closes(self) -> bool:
        """Did the last recorded segment (on one arc) pass the start configuration?"""
        if self.direction != self.start_direction or len(self.limits) % 2 or self.travel <= 2 * self.step:
            return False
        va, vb, v0 = self.v[-2], self.v[-1], self.v0
        a = self.direction * (math.remainder(va - v0, 2 * math.pi) if self.crank else va - v0)
        b = self.direction * (math.remainder(vb - v0, 2 * math.pi) if self.crank else vb - v0)
        if not (a < 0 <= b) or b - a > math.pi:
            return False
        xa, xb = self.x[-2], self.x[-1]
        f = -a / (b - a) if b > a else 0.0
        x = xa + (xb - xa) * f
        if float(np.abs(x - self.start_sites).max()) > 0.5 * float(np.abs(xb - xa).max()) + 1e-9 * self.size:
            return False
        self.crossing = len(self.v) - 2 + f
        return True

    def run(self, max_limits: int, max_travel: float) -> tuple[bool, str]:
        """Step the input on, through every limit position met: (closed, message)."""
        qs, h = self.qs, self.step
        while self.travel < max_travel:
            q_prev = qs.d.qpos.copy()
            ok, viol, h = _advance(qs, self.direction, h, self.step)
            if ok:
                self.worst = max(self.worst, viol)
                self.travel += h
                self.record()
                h = min(2 * h, self.step)
                if self.closes():
                    return True, "circuit closed"
                continue
            h = self.step
            # the input cannot advance: hold the joint that moved fastest relative to it instead
            qs.restore(q_prev)
            stop = self.through_limit(max_limits)
            if stop is not None:
                return stop
        return False, "max travel reached"

    def through_limit(self, max_limits: int) -> tuple[bool, str] | None:
        """Find the limit ahead, pass it and re-engage the input the other way; (closed, message)
        when the trace ends here, else None."""
        qs = self.qs
        if len(self.q) < 2 or not self.others:
            return False, "limit position with no other joint to hold"
        found = _find_limit(qs, self.others, self.v, self.b, self.q, self.branch, self.direction, self.step,
                            self.loop_tol)
        if found is None:
            return False, "limit position: no joint moves relative to the input"
        j, u_lim, v_lim, du, du_full = found
        self.record()  # the limit configuration closes this branch
        if self.closes():  # the start lay between the last step and the limit
            return True, "circuit closed"
        self.limits.append({"drive": v_lim, "sample": len(self.v) - 1, "branch_before": self.branch,
                            "held_joint": mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_JOINT, j)})
        if len(self.limits) > max_limits:
            return False, f"stopped after {max_limits} limit positions without closing"
        if not _pass_limit(qs, j, u_lim, v_lim, du, du_full, self.direction, self.step):
            return False, f"could not pass the limit at drive {v_lim:.9g}"
        self.direction = -self.direction
        self.branch += 1
        qs.go(qs.value)
        self.record()
        if self.closes():  # the start lay between the limit and the re-engaged input
            return True, "circuit closed"
        return None

    def result(self, closed: bool, message: str) -> CircuitTrace:
        arcs = np.array(self.b)
        labels = arcs.copy()
        if closed and self.limits:
            labels[arcs == len(self.limits)] = 0  # the last arc is the start arc
        trace = CircuitTrace(np.array(self.v), labels, {
            n: np.array([x[i] for x in self.x]) for i, n in enumerate(self.sites)},
            np.array(self.q), self.limits, closed, message, self.worst, self.model)
        trace.arc = arcs
        trace.period = self.crossing if closed else 0.0
        return trace


def _advance(qs: JointHold, direction: float, h: float, step: float) -> tuple[bool, float, float]:
    """One drive step of ``h`` (cut by 4 while it fails, down to MIN_STEP_FRACTION of ``step``):
    (made, loop violation, the step made). Only when the shortest step fails is it a limit:
    next to a near-singular configuration MuJoCo's settle may fail a step the linkage can make."""
    v_prev, q_prev = qs.value, qs.d.qpos.copy()
    while True:
        ok, viol = qs.go(v_prev + direction * h)
        # closing in on a limit (the step already cut down): the soft loop closes slowly next to
        # a fold, so give the settle more time before a step counts as failed
        for _ in range(SETTLE_MORE if h < step / 16 else 0):
            if ok:
                break
            ok = qs.settle()
            viol = qs.equality_violation()
        if ok:
            return True, viol, h
        qs.restore(q_prev)
        if h <= step * MIN_STEP_FRACTION:
            return False, viol, h
        h /= 4


def _find_limit(qs: JointHold, others: list[int], samples_v, samples_b, samples_q, branch: int,
                direction: float, step: float, loop_tol: float) -> tuple | None:
    """The limit ahead of the current state (the input cannot advance): the extremum of the input
    along the joint that moved fastest relative to it. Returns (joint, its value and the input's
    at the limit, the last step's and the last full step's motion of that joint) or None."""
    model = qs.m
    q_prev = qs.d.qpos.copy()
    # the joint motion of the last full step (the shortened ones near the limit are tiny):
    # the passage moves in units of it
    full = [i for i in range(len(samples_v) - 1, 0, -1)
            if abs(samples_v[i] - samples_v[i - 1]) >= 0.5 * step and samples_b[i] == branch]
    i1 = full[0] if full else len(samples_q) - 1
    dq = samples_q[i1] - samples_q[i1 - 1]
    j = max(others, key=lambda jj: abs(dq[model.jnt_qposadr[jj]]))
    uj = qs.joint_value(j)
    du_full = dq[model.jnt_qposadr[j]]
    # the search spans a few of the *last* step's worth of u (the limit is within the failed
    # shortened step), widened (up to a few full steps' worth) while the extremum sits at its far
    # end; a full step's worth next to a fold is so much u that MuJoCo, settling there from
    # q_prev, may snap across to another configuration
    du = (samples_q[-1] - samples_q[-2])[model.jnt_qposadr[j]] or du_full
    if du == 0:
        return None

    def neg_input(u: float) -> float:
        qs.restore(q_prev)
        _, v_ = qs.hold(j, u)
        # an opened loop is no configuration: its drive reading is not a limit candidate
        return -direction * qs.value if v_ <= loop_tol else math.inf

    span = 4 * du
    while True:
        u_lim = _golden(neg_input, uj, uj + span, 1e-11 * max(1.0, abs(uj)))
        if abs(uj + span - u_lim) > 0.02 * abs(span) or abs(span) >= 4 * abs(du_full):
            break
        span = math.copysign(min(4 * abs(span), 4 * abs(du_full)), du)
    qs.restore(q_prev)
    qs.hold(j, u_lim)
    return j, u_lim, qs.value, du, du_full


def _pass_limit(qs: JointHold, j: int, u_lim: float, v_lim: float, du: float, du_full: float,
                direction: float, step: float) -> bool:
    """Step the held joint on until the input has come back by half a step (then the caller
    re-engages the drive): at the shortened pace first, back to a full step's pace."""
    u, inc = u_lim, du / 4
    for _ in range(200):
        u += inc
        inc = math.copysign(min(abs(inc) * 1.5, abs(du_full) / 4), du)
        qs.hold(j, u)
        if (qs.value - v_lim) * direction < -0.5 * step:
            return True
    return False
