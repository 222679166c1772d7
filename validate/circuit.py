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
    arc: np.ndarray | None = None     # (K,) arc index in trace order (the start arc counted again)
    period: float = 0.0               # closed: fractional sample index at which the start recurs


HOLD = "validate:hold:"
#: the drive step is cut down to this fraction of ``step`` before a failed step counts as a limit
MIN_STEP_FRACTION = 1e-4
#: extra settles a shortened step may take to close its loop (ill-conditioned next to a fold)
SETTLE_MORE = 20  # prefix of the joint equalities we add to hold other joints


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

    def hold(self, j: int, value: float, violation: bool = True) -> tuple[bool, float]:
        """Hold joint ``j`` at ``value`` (absolute qpos); returns (held within 1e-9, loop violation;
        0.0 unless ``violation``: skipping it saves time when only positions are wanted)."""
        for jj, e in self.holds.items():
            self.d.eq_active[e] = 1 if jj == j else 0
        self.active = j
        adr = self.m.jnt_qposadr[j]
        self.m.eq_data[self.holds[j], 0] = value - self.m.qpos0[adr]
        self.settle()
        return (abs(self.d.qpos[adr] - value) < 1e-9 * max(1.0, abs(value)),
                self.equality_violation() if violation else 0.0)

    def go(self, value: float, violation: bool = True) -> tuple[bool, float]:
        """Drive the input to ``value``."""
        return self.hold(self.jid, value, violation)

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
                  max_limits: int = 16, max_travel: float = 8 * math.pi, loop_tol: float = 1e-8,
                  crank: bool = True) -> CircuitTrace:
    """Trace the circuit through the written pose (qpos0) of the MJCF at ``path`` with MuJoCo.

    step
        Drive increment between samples (rad for a crank).
    loop_tol
        Loop-closure violation above which a configuration does not count (length unit).
    max_limits, max_travel
        Safety stops for a trace that never closes (a real circuit of a planar linkage has few
        limit positions; these do not depend on how many precision points the design has).

    At a limit position the joint that was moving fastest relative to the input is held instead
    and stepped on; the limit is where the input is extremal along that joint (golden-section
    search), and the input is re-engaged on the other side. The trace is closed when, moving the
    way it started (after an even number of limits), it passes the start drive
    value with the sites back where they started: within the last step's own motion, so a start
    next to a limit position (where the sites move fast) closes as well as one far from it. A
    start less than a step below a limit position starts with the input decreasing instead.
    On a closed circuit the arc after the last limit is the start arc again: it is labelled 0.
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
    v0 = samples_v[0]
    direction, branch, travel = 1.0, 0, 0.0
    # a start within one step of a limit position cannot go up: start down instead (the limit
    # is then met at the end of the circuit, with samples before it to find it from)
    ok, viol = qs.go(v0 + step)
    if not (ok and viol <= loop_tol):
        direction = -1.0
    qs.restore(samples_q[0])
    start_direction = direction
    closed, message = False, "max travel reached"
    others = [j for j in qs.holds if j != qs.jid]
    crossing = [0.0]  # fractional sample index where a closed trace is back at its start

    def closes() -> bool:
        """Did the last recorded segment (on one arc) pass the start configuration?"""
        if direction != start_direction or len(limits) % 2 or travel <= 2 * step:
            return False
        va, vb = samples_v[-2], samples_v[-1]
        a = direction * (math.remainder(va - v0, 2 * math.pi) if crank else va - v0)
        b = direction * (math.remainder(vb - v0, 2 * math.pi) if crank else vb - v0)
        if not (a < 0 <= b) or b - a > math.pi:
            return False
        xa, xb = samples_x[-2], samples_x[-1]
        f = -a / (b - a) if b > a else 0.0
        x = xa + (xb - xa) * f
        if float(np.abs(x - start_sites).max()) > 0.5 * float(np.abs(xb - xa).max()) + 1e-9 * size:
            return False
        crossing[0] = len(samples_v) - 2 + f
        return True

    h = step
    while travel < max_travel:
        v_prev, q_prev = qs.value, d.qpos.copy()
        ok, viol = qs.go(v_prev + direction * h)
        # closing in on a limit (the step already cut down): the soft loop closes slowly next to
        # a fold, so give the settle more time before a step counts as failed
        for _ in range(SETTLE_MORE if ok and h < step / 16 else 0):
            if viol <= loop_tol:
                break
            qs.settle()
            viol = qs.equality_violation()
        if ok and viol <= loop_tol:
            worst = max(worst, viol)
            travel += h
            record(branch)
            h = min(2 * h, step)
            if closes():
                closed, message = True, "circuit closed"
                break
            continue
        # a step the input cannot make brackets a limit only when a much shorter one fails too:
        # next to a limit MuJoCo's settle may fail a full step the mechanism can make
        qs.restore(q_prev)
        if h > step * MIN_STEP_FRACTION:
            h /= 4
            continue
        h = step
        # the input cannot advance: hold the joint that moved fastest relative to it instead
        qs.restore(q_prev)
        if len(samples_q) < 2 or not others:
            message = "limit position with no other joint to hold"
            break
        # the joint motion of the last full step (the shortened ones near the limit are tiny):
        # the limit search and the passage below move in units of it
        full = [i for i in range(len(samples_v) - 1, 0, -1)
                if abs(samples_v[i] - samples_v[i - 1]) >= 0.5 * step and samples_b[i] == branch]
        i1 = full[0] if full else len(samples_q) - 1
        dq = samples_q[i1] - samples_q[i1 - 1]
        j = max(others, key=lambda jj: abs(dq[model.jnt_qposadr[jj]]))
        uj = qs.joint_value(j)
        du_full = dq[model.jnt_qposadr[j]]
        # the search for the limit spans a few of the *last* step's worth of u (the limit is
        # within the failed shortened step); a full step's worth next to a fold is so much u
        # that MuJoCo, settling there from q_prev, may snap across to another configuration
        du = (samples_q[-1] - samples_q[-2])[model.jnt_qposadr[j]] or du_full
        if du == 0:
            message = "limit position: no joint moves relative to the input"
            break

        def neg_input(u: float, q_prev=q_prev, j=j, direction=direction) -> float:
            qs.restore(q_prev)
            _, v_ = qs.hold(j, u)
            # an opened loop is no configuration: its drive reading is not a limit candidate
            return -direction * qs.value if v_ <= 10 * loop_tol else math.inf

        # the input is extremal along u within a few of the last steps' worth of u
        # ... widened (up to a few full steps' worth) while the extremum sits at the far end
        span = 4 * du
        while True:
            u_lim = _golden(neg_input, uj, uj + span, 1e-11 * max(1.0, abs(uj)))
            if abs(uj + span - u_lim) > 0.02 * abs(span) or abs(span) >= 4 * abs(du_full):
                break
            span = math.copysign(min(4 * abs(span), 4 * abs(du_full)), du)
        qs.restore(q_prev)
        qs.hold(j, u_lim)
        v_lim = qs.value
        record(branch)  # the limit configuration closes this branch
        if closes():  # the start lay between the last step and the limit
            closed, message = True, "circuit closed"
            break
        limits.append({"drive": v_lim, "sample": len(samples_v) - 1, "branch_before": branch,
                       "held_joint": mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)})
        if len(limits) > max_limits:
            message = f"stopped after {max_limits} limit positions without closing"
            break
        # step the held joint on until the input has come back by half a step, then re-engage
        u, inc = u_lim, du / 4
        for _ in range(200):
            u += inc
            inc = math.copysign(min(abs(inc) * 1.5, abs(du_full) / 4), du)  # back to full-step pace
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
        if closes():  # the start lay between the limit and the re-engaged input
            closed, message = True, "circuit closed"
            break
    arcs = np.array(samples_b)
    labels = arcs.copy()
    if closed and limits:
        labels[arcs == len(limits)] = 0  # the last arc is the start arc
    trace = CircuitTrace(np.array(samples_v), labels, {
        n: np.array([x[i] for x in samples_x]) for i, n in enumerate(sites)},
        np.array(samples_q), limits, closed, message, worst, model)
    trace.arc = arcs
    trace.period = crossing[0] if closed else 0.0
    return trace


def locate(trace: CircuitTrace, site: str | list[str], target: np.ndarray,
           tol: float = 1e-6) -> dict[str, Any]:
    """Where on the traced circuit MuJoCo's ``site`` passes ``target`` (same length unit)."""
    return locate_many(trace, site, np.asarray(target, float).ravel()[None, :], tol)[0]


def locate_many(trace: CircuitTrace, site: str | list[str], targets: np.ndarray,
                tol: float = 1e-6) -> list[dict[str, Any]]:
    """Where on the traced circuit MuJoCo's ``site`` passes each of ``targets`` (N, 3).

    ``site`` may be a list of S sites, with targets (N, 3·S) (their positions side by side):
    matching several sites at once is unambiguous where one site alone is not (a rocker tip
    passes each of its positions twice per crank turn; a whole configuration occurs once).

    Each target is projected on the polyline of the traced site path (all targets against all
    segments at once); on the nearest segment of each branch that comes near, MuJoCo is driven
    to the interpolated drive value and a secant Newton iteration on the drive (a few MuJoCo
    settles) brings the site onto the target. The cost is O(N·K) array work plus O(N) settles,
    so thousands of precision points take seconds. Returns one best hit per target: reached,
    branch, drive, distance (absolute and relative to the size), loop violation, the seed
    sample and ``position`` (fractional sample index along the trace, for ordering).
    """
    qs = Quasistatic(trace.model)
    names = [site] if isinstance(site, str) else list(site)
    sid = np.array(site_ids(trace.model, names))
    X = np.hstack([trace.sites[n] for n in names])
    targets = np.atleast_2d(np.asarray(targets, float))
    size = max(float(np.ptp(np.vstack([X, targets]).reshape(-1, 3), axis=0).max()), 1e-12)
    if len(X) < 2:
        return [{"reached": False, "distance_rel": math.inf} for _ in targets]
    arc = trace.arc if trace.arc is not None else trace.branch
    seg_label = trace.branch[1:]            # segment k → k+1 lies on the arc of sample k+1
    A, AB = X[:-1], X[1:] - X[:-1]
    ab2 = np.maximum((AB * AB).sum(1), 1e-300)
    labels = np.unique(seg_label)
    limit_samples = {int(lm["sample"]) for lm in trace.limits}
    # next to a limit the drive is a bad parameter (the sites move as its square root, and a
    # settle at a drive value may land on either branch): there the joint the trace held is used
    held_at = {int(lm["sample"]): mujoco.mj_name2id(trace.model, mujoco.mjtObj.mjOBJ_JOINT, lm["held_joint"])
               for lm in trace.limits if lm.get("held_joint")}
    warm: dict[int, tuple] = {}  # segment -> (last settled state, dx/dv) on it (neighbouring targets)
    out = []
    for c0 in range(0, len(targets), 256):  # blocks bound the (targets × segments) arrays
        T = targets[c0:c0 + 256]
        f = np.clip(np.einsum("nkd,kd->nk", T[:, None, :] - A[None], AB) / ab2, 0.0, 1.0)
        dist = np.linalg.norm(A[None] + f[..., None] * AB[None] - T[:, None, :], axis=2)
        for i, t in enumerate(T):
            # the nearest segment of each branch, and the three nearest overall: where the end of
            # a closed trace overlaps its start, a point just past the last sample lies on the first
            ks_near = set(np.argsort(dist[i])[:3].tolist())
            for b in labels:
                ks = np.flatnonzero(seg_label == b)
                ks_near.add(int(ks[np.argmin(dist[i, ks])]))
            cands = sorted((float(dist[i, k]), int(k), float(f[i, k])) for k in ks_near)
            best: dict[str, Any] = {"reached": False, "distance_rel": math.inf}
            for dc, k, fk in cands:
                if best["reached"] or dc > 4 * cands[0][0] + float(np.sqrt(ab2[k])):
                    break
                held = held_at.get(k + 1, held_at.get(k))
                hit = (_refine_held(qs, sid, trace, k, t, held, limit_samples) if held is not None
                       else _refine(qs, sid, trace, X, k, fk, t, limit_samples, warm, tol * size))
                hit["distance_rel"] = hit["distance"] / size
                hit["reached"] = bool(hit["distance_rel"] <= tol)
                hit["branch"], hit["arc"] = int(trace.branch[k + 1]), int(arc[k + 1])
                if hit["distance_rel"] < best["distance_rel"]:
                    best = hit
            out.append(best)
    return out


def _refine(qs: Quasistatic, sid: np.ndarray, trace: CircuitTrace, X: np.ndarray, k: int, f: float,
            target: np.ndarray, limit_samples: set[int], warm: dict[int, tuple],
            tol_abs: float) -> dict[str, Any]:
    """Drive MuJoCo so that site ``sid`` (traced as ``X``) meets ``target`` near segment k → k+1.

    Starts from the last state settled on this segment when there is one (consecutive precision
    points are close: MuJoCo then settles in a step or two), else from the segment's sample.
    Stops once the site is within 1e-3 of the tolerance ``tol_abs`` or the drive stops moving.
    """
    v_a, v_b = float(trace.drive[k]), float(trace.drive[k + 1])
    lo, hi = min(v_a, v_b), max(v_a, v_b)
    # never seed from a limit configuration: from there MuJoCo may settle on either branch
    seed = k + 1 if (k in limit_samples or (f >= 0.5 and k + 1 not in limit_samples)) else k
    q_warm, d_warm, v_warm, x_warm = warm.get(k, (trace.qpos[seed], None, None, None))
    qs.restore(q_warm)

    def at(v: float) -> np.ndarray:
        qs.go(v, violation=False)
        return qs.d.site_xpos[sid].ravel()

    v = v_a + f * (v_b - v_a)
    if d_warm is not None and float(d_warm @ d_warm) > 0:  # Newton from the previous target's point
        v = min(max(v_warm + float(d_warm @ (target - x_warm)) / float(d_warm @ d_warm), lo), hi)
    x = at(v)
    # the derivative met at the previous target on this segment beats the chord's
    dxdv = d_warm if d_warm is not None else ((X[k + 1] - X[k]) / (v_b - v_a) if v_b != v_a else None)
    for _ in range(12):
        r = target - x
        if float(np.linalg.norm(r)) <= 1e-3 * tol_abs:
            break
        if dxdv is None or not np.isfinite(dxdv).all() or float(dxdv @ dxdv) == 0.0:
            break
        v_new = min(max(v + float(dxdv @ r) / float(dxdv @ dxdv), lo), hi)
        if abs(v_new - v) <= 1e-14 * max(1.0, abs(v)):
            break
        x_new = at(v_new)
        if np.linalg.norm(target - x_new) > np.linalg.norm(r):  # not converging: bracket instead
            v, x = _bracketed(qs, sid, trace.qpos[seed], target, lo, hi)
            break
        dxdv = (x_new - x) / (v_new - v)
        v, x = v_new, x_new
    warm[k] = (qs.d.qpos.copy(), dxdv, v, x)
    return {"drive": float(v), "distance": float(np.linalg.norm(x - target)),
            "loop_violation": qs.equality_violation(), "sample": int(seed),
            "position": k + (v - v_a) / (v_b - v_a) if v_b != v_a else float(k)}


def _refine_held(qs: Quasistatic, sid: np.ndarray, trace: CircuitTrace, k: int, target: np.ndarray,
                 j: int, limit_samples: set[int]) -> dict[str, Any]:
    """Meet ``target`` on segment k → k+1 next to a limit by holding joint ``j`` (the one the trace
    held to pass it; smooth through the limit) instead of the drive: golden section on its value."""
    adr = trace.model.jnt_qposadr[j]
    u_a, u_b = float(trace.qpos[k][adr]), float(trace.qpos[k + 1][adr])
    seed = k if k + 1 in limit_samples else k + 1

    def dist(u: float) -> float:
        qs.restore(trace.qpos[seed])
        qs.hold(j, u, violation=False)
        return float(np.linalg.norm(qs.d.site_xpos[sid].ravel() - target))

    lo, hi = min(u_a, u_b), max(u_a, u_b)
    u = _golden(dist, lo, hi, 1e-13 * max(1.0, abs(hi)))
    d = dist(u)
    return {"drive": qs.value, "distance": d, "loop_violation": qs.equality_violation(), "sample": int(seed),
            "position": k + (u - u_a) / (u_b - u_a) if u_b != u_a else float(k)}


def _bracketed(qs: Quasistatic, sid: np.ndarray, q_seed: np.ndarray, target: np.ndarray, lo: float,
               hi: float) -> tuple[float, np.ndarray]:
    """Golden-section search of the drive on [lo, hi] (the slow, sure fallback)."""
    def f(v: float) -> float:
        qs.restore(q_seed)
        qs.go(v)
        return float(np.linalg.norm(qs.d.site_xpos[sid].ravel() - target))

    v = _golden(f, lo, hi, 1e-12 * max(1.0, abs(hi)))
    f(v)
    return v, qs.d.site_xpos[sid].ravel()


def sequence(trace: CircuitTrace, hits: list[dict[str, Any]]) -> tuple[list[int], bool]:
    """Order in which a continuous motion along the trace meets the reached ``hits`` (indices
    into ``hits``, which are in prescribed order), and whether that is the prescribed order.

    On one branch of a circuit with limits the order is linear along the branch (the part of the
    start branch after the last limit counts before the start); on a closed circuit without limits,
    or across branches, it is cyclic, so a point just before the start is not "first". Either
    direction of travel counts; the sequence is shown from the first hit (cyclic) or its low end.
    """
    idx = [i for i, h in enumerate(hits) if h.get("reached")]
    if not idx:
        return [], True
    P = trace.period if trace.closed and trace.period > 0 else None
    one_branch = len({hits[i]["branch"] for i in idx}) == 1
    last_limit = max((int(lm["sample"]) for lm in trace.limits), default=None)

    def pos(i: int) -> float:
        p = float(hits[i]["position"])
        if P is not None:
            p %= P
            if one_branch and last_limit is not None and p > last_limit:
                p -= P
        return p

    order = sorted(idx, key=pos)
    if P is not None and not (one_branch and trace.limits):
        r = order.index(min(order))
        order = order[r:] + order[:r]
        if len(order) > 2 and order[1] > order[-1]:
            order = [order[0]] + order[:0:-1]
    elif order[0] > order[-1]:
        order = order[::-1]
    return order, order == sorted(order)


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
