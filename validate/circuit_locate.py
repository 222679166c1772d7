"""Where MuJoCo's traced circuit meets given site positions (the precision points), in which
order, and MuJoCo driven to a value on a chosen branch of a trace.

Only MuJoCo state is read; nothing here knows how the mechanism was designed.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from .model import site_ids
from .quasistatic import CircuitTrace, JointHold, _golden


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
    qs = JointHold(trace.model)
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


def _refine(qs: JointHold, sid: np.ndarray, trace: CircuitTrace, X: np.ndarray, k: int, f: float,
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


def _refine_held(qs: JointHold, sid: np.ndarray, trace: CircuitTrace, k: int, target: np.ndarray,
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


def _bracketed(qs: JointHold, sid: np.ndarray, q_seed: np.ndarray, target: np.ndarray, lo: float,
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
    qs = JointHold(trace.model)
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
