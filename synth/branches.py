"""Circuit, branch and order defects of precision-point designs (Chase & Mirth, 1993).

A design can pass through every precision point and still be useless: the points may lie on
different *circuits* (the linkage would have to be taken apart), or on different *branches* with
respect to the driven input (the input must pass a limit position and reverse between them).

We trace the whole circuit through the first precision point by pseudo-arclength continuation of
Φ(q, θ) = 0 in the joint space (q, θ): unlike a sweep in θ it passes limit positions, where
dθ/ds changes sign. A *branch* is an arc of the circuit between two limit positions (θ monotonic
on it). Every precision point is then looked up on the traced circuit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .kinematics import Analysis, Drive
from .model import Model


@dataclass
class Circuit:
    """Samples of one circuit: ``y[k] = (q, θ)``, arclength ``s``, limit positions."""

    q: np.ndarray          # (K, nq)
    drive: np.ndarray      # (K,)
    s: np.ndarray          # (K,)
    closed: bool
    limits: list[int] = field(default_factory=list)  # sample indices where dθ/ds changes sign
    message: str = ""
    perimeter: float = 0.0  # arclength of the whole closed circuit (0 when open)
    limit_s: list[float] = field(default_factory=list)  # arclength of each limit position

    def _limit_s(self) -> list[float]:
        # refined arclengths when known, else the sample where the sign change was seen
        return self.limit_s if len(self.limit_s) == len(self.limits) else [float(self.s[k]) for k in self.limits]

    def branch_at(self, s: float) -> int:
        """Branch of the circuit point at arclength ``s`` (0 = the branch through the trace start).

        The n limit positions cut a closed circuit into n arcs: the arc after the last limit is
        the one the trace started on, so it is branch 0 again (an open trace has n + 1 arcs).
        """
        ls = self._limit_s()
        if self.closed:
            s = s % self.perimeter if self.perimeter > 0 else s
        b = int(sum(1 for v in ls if v < s))
        return b % len(ls) if self.closed and ls else b

    def branch_of(self, k: int) -> int:
        """Branch of sample ``k`` (see :meth:`branch_at`)."""
        return self.branch_at(float(self.s[k]))

    def unwrapped(self, s: float) -> float:
        """Arclength made monotonic along branch 0 of a closed circuit with limits: the part of
        branch 0 after the last limit is counted back from the start (negative)."""
        ls = self._limit_s()
        if self.closed and self.perimeter > 0:
            s = s % self.perimeter
            if ls and s > ls[-1]:
                return s - self.perimeter
        return s


class _Augmented:
    """Φ(q, θ) = 0 in y = (q, L·θ): residual, Jacobian, tangent and pseudo-arclength corrector."""

    def __init__(self, an: Analysis, L: float) -> None:
        self.an, self.L = an, L

    def F(self, y: np.ndarray) -> np.ndarray:
        self.an.set_drive(y[-1] / self.L)
        return self.an.problem.residual(y[:-1])

    def J(self, y: np.ndarray) -> np.ndarray:
        an, L = self.an, self.L
        an.set_drive(y[-1] / L)
        Jq = an.problem.jacobian_dense(y[:-1])   # no scipy.sparse matrix (nor its import)
        ht = 1e-7 * max(1.0, abs(y[-1]))
        an.set_drive((y[-1] + ht) / L)
        rp = an.problem.residual(y[:-1])
        an.set_drive((y[-1] - ht) / L)
        rm = an.problem.residual(y[:-1])
        an.set_drive(y[-1] / L)
        return np.hstack([Jq, ((rp - rm) / (2 * ht))[:, None]])

    def tangent(self, y: np.ndarray, prev: np.ndarray | None = None) -> np.ndarray:
        t = np.linalg.svd(self.J(y))[2][-1]
        return -t if prev is not None and t @ prev < 0 else t

    def correct(self, yp: np.ndarray, t: np.ndarray, tol: float) -> tuple[np.ndarray, bool]:
        """Newton on [Φ(y); t·(y − yp)] = 0: regular even at a limit position."""
        yc = yp.copy()
        for _ in range(12):
            r = self.F(yc)
            if np.abs(r).max() <= tol:
                return yc, True
            g = np.concatenate([r, [t @ (yc - yp)]])
            Jb = np.vstack([self.J(yc), t[None, :]])
            yc = yc + np.linalg.lstsq(Jb, -g, rcond=1e-12)[0]
        return yc, bool(np.abs(self.F(yc)).max() <= tol)


def _tol(an: Analysis, y: np.ndarray) -> float:
    """The corrector's max |Φ|: the analysis' own (``an.tol`` x its scale², what its sweeps and
    _locate_all accept), never tighter than ``an.tol`` x |y|² as before. With only |y| (the
    coordinates and L·θ, smaller than the design values that set ``an.scale``) a design whose
    redundant rows agree to 4e-13 x scale² — accepted by the analysis — stopped the trace at its
    first step ("singular circuit point") and failed fourbar_path_free_pivots under a 1e-9 jitter."""
    return an.tol * max(1.0, an.scale, float(np.abs(y).max())) ** 2


def trace_circuit(an: Analysis, q0: np.ndarray, theta0: float, length_scale: float,
                  h: float | None = None, max_steps: int = 20000,
                  max_turns: float = 2.0) -> Circuit:
    """Pseudo-arclength continuation of Φ(q, θ) = 0 from a solution (q0, θ0).

    The drive is scaled by ``length_scale`` (m per rad for a crank) so that arclength weighs it
    like the coordinates. Stops when the trace closes on itself (a full circuit), or after
    ``max_turns`` × 2π of drive travel / ``max_steps`` samples.
    """
    L = length_scale
    h = h or 0.01 * L
    aug = _Augmented(an, L)
    y = np.concatenate([q0, [theta0 * L]])
    t = aug.tangent(y)
    if t[-1] < 0:  # start in the direction of increasing input
        t = -t
    ys, ss, ts = [y.copy()], [0.0], [t.copy()]
    limits: list[int] = []
    s = 0.0
    closed = False
    message = f"stopped after {max_steps} steps"
    tol = _tol(an, y)
    travel = 0.0
    for _ in range(max_steps):
        accepted = False
        while h > 1e-9 * L:
            yp = y + h * t
            yc, ok = aug.correct(yp, t, tol)
            if ok and np.linalg.norm(yc - yp) < 0.2 * h:
                accepted = True
                break
            h /= 2
        if not accepted:
            message = f"continuation failed at drive {y[-1] / L:.9g} (singular circuit point)"
            break
        t_new = aug.tangent(yc, t)
        if np.sign(t_new[-1]) != np.sign(t[-1]) and abs(t[-1]) > 0:
            limits.append(len(ys))  # the limit lies between the previous sample and this one
        travel += abs(yc[-1] - y[-1]) / L
        s += np.linalg.norm(yc - y)
        y, t = yc, t_new
        ys.append(y.copy())
        ss.append(s)
        ts.append(t.copy())
        h = min(h * 1.5, 0.02 * L)
        # closed: back at the start (drive modulo 2π for a crank), after leaving it
        d0 = ys[0]
        dq = np.linalg.norm(y[:-1] - d0[:-1])
        dth = (y[-1] - d0[-1]) / L
        dth = (dth + math.pi) % (2 * math.pi) - math.pi if an.drive.rotary else dth
        if s > 4 * h and dq + abs(dth) * L < 1.5 * h and len(ys) > 10:
            closed = True
            message = "circuit closed"
            break
        if travel > max_turns * 2 * math.pi and an.drive.rotary:
            message = "drive travel limit reached without closing"
            break
    Y = np.array(ys)
    perimeter = 0.0
    if closed:  # the last sample is within 1.5 h of the start: close the gap (drive modulo 2π)
        gap = Y[0] - Y[-1]
        if an.drive.rotary:
            gap[-1] = math.remainder(gap[-1] / L, 2 * math.pi) * L
        perimeter = float(s) + float(np.linalg.norm(gap))
    circ = Circuit(Y[:, :-1], Y[:, -1] / L, np.array(ss), closed, limits, message, perimeter)
    circ._tangents = np.array(ts)  # for limit refinement
    circ._scale = L
    return circ


def _limit_value(an: Analysis, circ: Circuit, k: int) -> tuple[float, float]:
    """Drive value and arclength of the limit position between samples k−1 and k (drive to ~1e-12).

    θ is extremal there along the circuit; the pseudo-arclength corrector stays regular through
    a limit, so a golden-section search on the arclength offset from sample k−1 finds it.
    """
    L = circ._scale
    aug = _Augmented(an, L)
    y0 = np.concatenate([circ.q[k - 1], [circ.drive[k - 1] * L]])
    t0 = circ._tangents[k - 1]
    span = float(np.linalg.norm(np.concatenate([circ.q[k], [circ.drive[k] * L]]) - y0)) * 1.2
    sign = math.copysign(1.0, t0[-1])  # maximise θ if it was increasing
    tol = _tol(an, y0)

    def theta(sig: float) -> float:
        y, _ = aug.correct(y0 + sig * t0, t0, tol)
        return float(y[-1] / L)

    g = (math.sqrt(5) - 1) / 2
    a, c = 0.0, span
    x1, x2 = c - g * (c - a), a + g * (c - a)
    f1, f2 = -sign * theta(x1), -sign * theta(x2)
    while c - a > 1e-9 * max(span, 1e-12):
        if f1 < f2:
            c, x2, f2 = x2, x1, f1
            x1 = c - g * (c - a)
            f1 = -sign * theta(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + g * (c - a)
            f2 = -sign * theta(x2)
    sig = 0.5 * (a + c)
    return theta(sig), float(circ.s[k - 1]) + sig


def branch_report(model: Model, design: dict[str, float],
                  coordinates: dict[str, dict[str, list[float]]], drive: Drive,
                  tol: float = 1e-6, reference: str | None = None) -> dict[str, Any]:
    """Which precision points a continuous motion reaches, in which order, on which branch.

    ``coordinates`` are the synthesised configurations per precision point (result JSON form).
    ``tol`` is relative to the linkage size; the circuit is traced from precision point
    ``reference`` (default the first). Returns a JSON-able report. Branch labels are
    canonical (the branch of the first reached precision point is 0, then in precision-point
    order), so two traces of one circuit started from different configurations report the same.
    """
    pps = model.precision_points
    ref = pps[0] if reference is None else reference
    an = Analysis(model, design, coordinates[ref], drive)
    size = max(float(np.ptp(np.array([c for c in coordinates[ref].values()]), axis=0).max()), 1e-12)
    L = size if drive.rotary else 1.0
    q0 = an.q0.copy()
    th0 = drive.value(coordinates[ref])
    q0, ok = an.solve(th0, q0)
    circ = trace_circuit(an, q0, th0, L)
    limits = []
    s_lim = []
    for k in circ.limits:
        v, sl = _limit_value(an, circ, k)
        s_lim.append(sl)
        limits.append({"sample": k, "s": sl, "drive": v,
                       "drive_deg": math.degrees(v) if drive.rotary else None})
    circ.limit_s = s_lim
    points = _locate_all(an, circ, pps, coordinates, size, L, tol)
    reached = [p for p in points if p["reached"]]
    canon: dict[int, int] = {}
    for p in reached:
        p["branch"] = canon.setdefault(p["arc"], len(canon))
    seq, in_order, between = _sequence(circ, reached, pps, limits, drive)
    branches = {p["branch"] for p in reached}
    all_reached = len(reached) == len(pps)
    defect = []
    if not all_reached:
        defect.append("circuit")
    if len(branches) > 1:
        defect.append("branch")
    if not in_order:
        defect.append("order")
    return {
        "drive": {"kind": drive.kind, "point": drive.point, "pivot": drive.pivot}, "reference": ref,
        "circuit_closed": circ.closed, "trace": circ.message, "samples": len(circ.drive),
        "drive_range_deg": ([math.degrees(circ.drive.min()), math.degrees(circ.drive.max())]
                            if drive.rotary else None),
        "full_rotation": bool(drive.rotary and not circ.limits and circ.closed),
        "limit_positions": limits,
        "precision_points": points,
        "sequence": seq,
        "between": between,
        "in_order": bool(in_order),
        "single_branch": len(branches) <= 1,
        "defects": defect,
        "ok": not defect,
        "_circuit": circ,
    }


def _residuals_at(an: Analysis, X: np.ndarray, drive: np.ndarray) -> np.ndarray:
    """Φ at configurations ``X`` (T, nx), each at its own drive value: one vectorised call per
    constraint kind (the Problem's batch residual with the drive slot set row by row)."""
    p = an.problem
    out = np.empty((X.shape[0], p.m))
    for c0 in range(0, X.shape[0], 512):
        Xc = X[c0:c0 + 512]
        T = Xc.shape[0]
        Z = p.z_rows(Xc)
        Z[:, p.nx + an._slot] = drive[c0:c0 + 512]
        out[c0:c0 + T] = p.residuals_z(Z)
    return out


def _locate_all(an: Analysis, circ: Circuit, pps: list[str], coordinates: dict[str, dict[str, list[float]]],
                size: float, L: float, tol: float) -> list[dict[str, Any]]:
    """Every precision point on the traced circuit: reached?, arclength, branch (trace arc).

    Each configuration is projected on the polyline of the trace (all at once), then Newton at
    the point's own drive value from the projection, with the Jacobian of the segment's sample
    (a chord method, vectorised over the points: thousands of precision points cost a few
    batched residual evaluations, not a dense Newton each). A point is reached when that
    converges onto its synthesised configuration. Points where it does not converge get the
    full Newton from the nearest sample.
    """
    lay, nx = an.problem.layout, an.problem.nx
    Qt = np.empty((len(pps), nx))
    for i, pp in enumerate(pps):
        for n, table in lay.entity_index.items():
            ix = table[0]  # the analysis model has one configuration
            m = ix < nx
            Qt[i, ix[m]] = np.asarray(coordinates[pp][n])[m]
    th = np.array([an.drive.value(coordinates[pp]) for pp in pps])
    Qs, Ds, S = circ.q, circ.drive, circ.s
    if circ.closed:  # the closing segment, last sample → start, is part of the circuit too
        turn = 2 * math.pi * round((Ds[-1] - Ds[0]) / (2 * math.pi)) if an.drive.rotary else 0.0
        Qs, Ds, S = np.vstack([Qs, Qs[:1]]), np.append(Ds, Ds[0] + turn), np.append(S, circ.perimeter)
    if len(Qs) < 2:  # a trace that did not move: segments of zero length at its one sample
        Qs, Ds, S = np.vstack([Qs, Qs]), np.append(Ds, Ds), np.append(S, S)
    A, AB = Qs[:-1], Qs[1:] - Qs[:-1]
    ab2 = np.maximum((AB * AB).sum(1), 1e-300)
    ks, fs = np.empty(len(pps), int), np.empty(len(pps))
    for c0 in range(0, len(pps), 256):
        T = Qt[c0:c0 + 256]
        f = np.clip(np.einsum("nkd,kd->nk", T[:, None, :] - A[None], AB) / ab2, 0.0, 1.0)
        d = np.linalg.norm(A[None] + f[..., None] * AB[None] - T[:, None, :], axis=2)
        k = np.argmin(d, axis=1)
        ks[c0:c0 + 256], fs[c0:c0 + 256] = k, f[np.arange(len(k)), k]
    kk = np.minimum(ks, len(circ.q) - 1)  # a sample of the segment (tangent, fallback seed)
    if an.drive.rotary:  # the trace's drive is continuous (may pass 2π): same turn as the segment
        th = Ds[ks] + np.remainder(th - Ds[ks] + math.pi, 2 * math.pi) - math.pi
    Q = A[ks] + fs[:, None] * AB[ks]
    P = {}
    for k in np.unique(ks):
        an.set_drive(float(Ds[k]))
        P[k] = np.linalg.pinv(an.problem.jacobian_dense(Qs[k]), rcond=1e-12)
    Pk = np.stack([P[k] for k in ks])
    tol_abs = an.tol * an.scale**2
    conv = np.zeros(len(pps), bool)
    for _ in range(40):
        r = _residuals_at(an, Q, th)
        conv = np.abs(r).max(axis=1) <= tol_abs if r.size else np.ones(len(pps), bool)
        if conv.all():
            break
        live = ~conv
        Q[live] -= np.einsum("nij,nj->ni", Pk[live], r[live])
        Q[~np.isfinite(Q).all(axis=1)] = Qs[0]
    for i in np.flatnonzero(~conv):  # the sure way for the few the chord method did not settle
        Q[i], conv[i] = an.solve(float(th[i]), circ.q[kk[i]])
    err = np.where(conv, np.linalg.norm(Q - Qt, axis=1) / size, math.inf)
    s_all = S[ks] + fs * (S[ks + 1] - S[ks])
    ls = circ._limit_s()
    near_limit = set()
    for lk in circ.limits:  # the sample where θ was seen to turn, and its neighbours
        near_limit.update(range(lk - 2, lk + 2))
    aug = _Augmented(an, L)
    rows = []
    for i, pp in enumerate(pps):
        reached = bool(conv[i] and err[i] <= tol)
        row: dict[str, Any] = {"precision_point": pp, "reached": reached, "sample": int(kk[i]),
                               "s": float(s_all[i]), "arc": None, "branch": None, "drive": float(th[i]),
                               "drive_deg": math.degrees(th[i]) if an.drive.rotary else None,
                               "config_error_rel": float(err[i])}
        rows.append(row)
        if not reached:
            continue
        s = float(s_all[i])
        # next to a limit the projection can land across it: the direction of the input along
        # the circuit at the point itself (θ rises on arcs 0, 2, … of the trace) says which side
        if ls and int(ks[i]) in near_limit:
            y = np.concatenate([Qt[i], [th[i] * L]])
            t = aug.tangent(y, circ._tangents[kk[i]])
            if abs(t[-1]) > 1e-6:
                j = sum(1 for v in ls if v < (s % circ.perimeter if circ.closed and circ.perimeter > 0 else s))
                if (t[-1] > 0) != (j % 2 == 0):
                    li = int(np.argmin([abs(v - s) for v in ls]))
                    s = ls[li] + 1e-9 * L if s < ls[li] else ls[li] - 1e-9 * L
        if circ.closed and circ.perimeter > 0:
            s %= circ.perimeter
        row["s"], row["arc"] = s, circ.branch_at(s)
    return rows


def _sequence(circ: Circuit, reached: list[dict], pps: list[str], limits: list[dict],
              drive: Drive) -> tuple[list[str], bool, list[dict]]:
    """Order of the reached precision points along the circuit, whether it is the prescribed one,
    and the limit positions between consecutive ones.

    On one branch of a circuit with limits the order is linear along the branch (the part of
    branch 0 past the last limit counts from the start backwards); on a closed circuit without
    limits (a full turn) or across branches of a closed circuit it is cyclic: 359.9° is not
    "before" 0.3°. Either direction of travel counts; the sequence is shown from the first
    precision point (cyclic) or from its lower end (linear).
    """
    if not reached:
        return [], True, []
    one_branch = len({p["branch"] for p in reached}) == 1
    cyclic = circ.closed and not (one_branch and circ.limits)
    key = (lambda p: p["s"]) if cyclic or not circ.closed else (lambda p: circ.unwrapped(p["s"]))
    order = sorted(reached, key=key)
    rank = {p: i for i, p in enumerate(pps)}
    idx = [rank[p["precision_point"]] for p in order]
    forward = True
    if cyclic:
        r = idx.index(min(idx))
        order, idx = order[r:] + order[:r], idx[r:] + idx[:r]
        if len(idx) > 2 and idx[1] > idx[-1]:
            order, idx, forward = [order[0]] + order[:0:-1], [idx[0]] + idx[:0:-1], False
        in_order = idx == sorted(idx)
    else:
        if idx[0] > idx[-1]:
            order, idx, forward = order[::-1], idx[::-1], False
        in_order = idx == sorted(idx)
    S = circ.perimeter if circ.closed and circ.perimeter > 0 else None
    between = []
    for a, b in zip(order, order[1:]):
        lims = [lm for lm in limits if _passes(a["s"], b["s"], lm["s"], forward, S)]
        between.append({"from": a["precision_point"], "to": b["precision_point"],
                        "limit_positions_deg" if drive.rotary else "limit_positions":
                        [lm["drive_deg"] if drive.rotary else lm["drive"] for lm in lims]})
    return [p["precision_point"] for p in order], in_order, between


def _passes(sa: float, sb: float, sl: float, forward: bool, S: float | None) -> bool:
    """Does travel from arclength ``sa`` to ``sb`` (forward: increasing s) pass ``sl``?"""
    if not forward:
        sa, sb = sb, sa
    if S is None:
        return sa < sl < sb
    return 0 < (sl - sa) % S < (sb - sa) % S
