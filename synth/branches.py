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

    def branch_of(self, k: int) -> int:
        """Branch index of sample ``k`` (0 = the branch the trace started on)."""
        return int(sum(1 for L in self.limits if L < k))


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
        Jq = an.problem.jacobian(y[:-1]).toarray()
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
    tol = an.tol * max(1.0, float(np.abs(y).max())) ** 2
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
        dth = (dth + math.pi) % (2 * math.pi) - math.pi if an.drive.kind == "crank" else dth
        if s > 4 * h and dq + abs(dth) * L < 1.5 * h and len(ys) > 10:
            closed = True
            message = "circuit closed"
            break
        if travel > max_turns * 2 * math.pi and an.drive.kind == "crank":
            message = "drive travel limit reached without closing"
            break
    Y = np.array(ys)
    circ = Circuit(Y[:, :-1], Y[:, -1] / L, np.array(ss), closed, limits, message)
    circ._tangents = np.array(ts)  # for limit refinement
    circ._scale = L
    return circ


def _limit_value(an: Analysis, circ: Circuit, k: int) -> float:
    """Drive value of the limit position between samples k−1 and k, to ~1e-12.

    θ is extremal there along the circuit; the pseudo-arclength corrector stays regular through
    a limit, so a golden-section search on the arclength offset from sample k−1 finds it.
    """
    L = circ._scale
    aug = _Augmented(an, L)
    y0 = np.concatenate([circ.q[k - 1], [circ.drive[k - 1] * L]])
    t0 = circ._tangents[k - 1]
    span = float(np.linalg.norm(np.concatenate([circ.q[k], [circ.drive[k] * L]]) - y0)) * 1.2
    sign = math.copysign(1.0, t0[-1])  # maximise θ if it was increasing
    tol = an.tol * max(1.0, float(np.abs(y0).max())) ** 2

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
    return theta(0.5 * (a + c))


def branch_report(model: Model, design: dict[str, float],
                  coordinates: dict[str, dict[str, list[float]]], drive: Drive,
                  tol: float = 1e-6) -> dict[str, Any]:
    """Which precision points a continuous motion reaches, in which order, on which branch.

    ``coordinates`` are the synthesised configurations per precision point (result JSON form).
    ``tol`` is relative to the linkage size. Returns a JSON-able report.
    """
    pps = model.precision_points
    an = Analysis(model, design, coordinates[pps[0]], drive)
    size = max(float(np.ptp(np.array([c for c in coordinates[pps[0]].values()]), axis=0).max()), 1e-12)
    L = size if drive.kind == "crank" else 1.0
    q0 = an.q0.copy()
    th0 = drive.value(coordinates[pps[0]])
    q0, ok = an.solve(th0, q0)
    circ = trace_circuit(an, q0, th0, L)
    names = list(an.problem.layout.entity_index)
    lay = an.problem.layout

    def q_of(pp):
        q = np.empty(an.problem.nx)
        for n in names:
            ix = lay.entity_index[n][0]
            m = ix < an.problem.nx
            q[ix[m]] = np.asarray(coordinates[pp][n])[m]
        return q

    limits = []
    for k in circ.limits:
        v = _limit_value(an, circ, k)
        limits.append({"sample": k, "drive": v, "drive_deg": math.degrees(v) if drive.kind == "crank" else None})
    points = []
    for pp in pps:
        qt = q_of(pp)
        th = drive.value(coordinates[pp])
        d = np.linalg.norm(circ.q - qt[None, :], axis=1)
        k = int(np.argmin(d))
        # refine: solve at the precision point's drive value from the nearest sample
        qr, conv = an.solve(th, circ.q[k])
        err = float(np.linalg.norm(qr - qt)) / size if conv else math.inf
        reached = bool(conv and err <= tol)
        points.append({"precision_point": pp, "reached": reached, "sample": k,
                       "s": float(circ.s[k]), "branch": circ.branch_of(k) if reached else None,
                       "drive": th, "drive_deg": math.degrees(th) if drive.kind == "crank" else None,
                       "config_error_rel": err})
    reached = [p for p in points if p["reached"]]
    # order along the circuit from the first precision point (either direction)
    seq = [p["precision_point"] for p in sorted(reached, key=lambda p: p["s"])]
    idx = [pps.index(p) for p in seq]
    in_order = idx == sorted(idx) or (circ.closed and _cyclic_reverse_sorted(idx))
    branches = {p["branch"] for p in reached}
    between = []
    for a, b in zip(sorted(reached, key=lambda p: p["s"]), sorted(reached, key=lambda p: p["s"])[1:]):
        lims = [lm for lm in limits if a["sample"] < lm["sample"] <= b["sample"]]
        between.append({"from": a["precision_point"], "to": b["precision_point"],
                        "limit_positions_deg" if drive.kind == "crank" else "limit_positions":
                        [lm["drive_deg"] if drive.kind == "crank" else lm["drive"] for lm in lims]})
    all_reached = len(reached) == len(pps)
    defect = []
    if not all_reached:
        defect.append("circuit")
    if len(branches) > 1:
        defect.append("branch")
    if not in_order:
        defect.append("order")
    return {
        "drive": {"kind": drive.kind, "point": drive.point, "pivot": drive.pivot},
        "circuit_closed": circ.closed, "trace": circ.message, "samples": len(circ.drive),
        "drive_range_deg": ([math.degrees(circ.drive.min()), math.degrees(circ.drive.max())]
                            if drive.kind == "crank" else None),
        "full_rotation": bool(drive.kind == "crank" and not circ.limits and circ.closed),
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


def _cyclic_reverse_sorted(idx: list[int]) -> bool:
    """True when ``idx`` is a rotation of the sorted or reverse-sorted sequence."""
    n = len(idx)
    if n <= 2:
        return True
    for seq in (sorted(idx), sorted(idx, reverse=True)):
        for r in range(n):
            if idx == seq[r:] + seq[:r]:
                return True
    return False
