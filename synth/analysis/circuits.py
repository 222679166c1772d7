"""Tracing one circuit of a one-degree-of-freedom mechanism, with its limit positions located.

Pseudo-arclength continuation of Φ(q, θ) = 0 in y = (q, L·θ): unlike a sweep in θ it passes
limit positions, where dθ/ds changes sign. A limit is *located*, never stepped over:

* it is bracketed by the sign of dθ/ds (the θ-part of the tangent, oriented by continuity,
  i.e. the sign of det Φ_q along the curve) at consecutive samples — including the closing
  segment from the last sample back to the start, however close the start lies to a limit;
* a step is refused when the tangent turns by more than ~25° or when the chord's Δθ disagrees
  with equal tangent signs at both ends (two limits inside one step), so one bracket holds one
  limit;
* the bracketed limit is refined as the extremum of θ along the segment (golden section on the
  arclength offset, the corrector being regular at a limit).

Designs whose constraint set is redundant (a coupler triangle given by three lengths and its
signed area) hold Φ = 0 only to rounding when perturbed: the corrector's tolerance is floored at
the residual the start configuration itself leaves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..solvers.newton import newton
from .kinematics import Analysis

#: the tangent may turn at most this much per step (cosine): a bracket then holds one limit
MAX_TURN_COS = math.cos(math.radians(25.0))
#: a step may be at most this fraction of σ_min(Φ_y) / M, the distance to where Φ_y would lose
#: rank (two branches meet there; see :func:`_neck_ok`)
NECK = 0.5


@dataclass
class Circuit:
    """Samples of one circuit: ``y[k] = (q, θ)``, arclength ``s``, limit positions.

    A closed circuit's last sample *is* its start (the drive shifted by the turns made), so the
    polyline of samples is the whole closed curve and its last ``s`` the perimeter."""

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
        return self.frame(y, prev)[0]

    def frame(self, y: np.ndarray, prev: np.ndarray | None = None) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """(tangent oriented like ``prev``, σ: the smallest singular value of Φ_y off the tangent,
        its left singular vector u, Φ_y): σ falls to zero where two circuits touch (a change
        point), not at a limit position (the curve is regular there)."""
        J = self.J(y)
        u, s, vt = np.linalg.svd(J)
        t = vt[-1]
        n = y.size - 1
        k = min(n, s.size) - 1
        sigma = float(s[k]) if k >= 0 else 0.0
        return (-t if prev is not None and t @ prev < 0 else t), sigma, u[:, k], J

    def correct(self, yp: np.ndarray, t: np.ndarray, tol: float, min_iter: int = 0) -> tuple[np.ndarray, bool]:
        """Newton on [Φ(y); t·(y − yp)] = 0: regular even at a limit position. ``min_iter``
        iterations are made even when the prediction already meets ``tol`` (where θ itself is
        wanted to rounding: at a limit θ is flat, the prediction's error is all in θ)."""
        def step(y: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, None]:
            g = np.concatenate([r, [t @ (y - yp)]])
            Jb = np.vstack([self.J(y), t[None, :]])
            return np.linalg.lstsq(Jb, -g, rcond=1e-12)[0], None
        res = newton(self.F, yp.copy(), step, tol=tol, max_iter=12 + min_iter, min_iter=min_iter)
        return res.x, res.solved


def corrector_tol(an: Analysis, q0: np.ndarray, theta0: float, L: float) -> float:
    """Residual tolerance of the trace: the analysis's relative tolerance times the size² of the
    traced unknowns (q, L·θ) — not the analysis's scale, which counts design values such as an
    area W (3525 on a 300-long four-bar: a tolerance 100x too loose for its limit positions) —
    floored at 10x what the start leaves (a redundant, rounded design cannot do better)."""
    an.set_drive(theta0)
    floor = float(np.abs(an.problem.residual(q0)).max())
    size = max(1.0, float(np.abs(q0).max()), abs(theta0 * L))
    return max(an.tol * size**2, 10.0 * floor)


def _step_ok(t: np.ndarray, t_new: np.ndarray, dy: np.ndarray) -> bool:
    """One step brackets at most one limit: the tangent turned little, and with equal dθ/ds
    signs at both ends the chord moved θ that way too (else θ turned twice inside the step)."""
    if t @ t_new < MAX_TURN_COS:
        return False
    if np.sign(t[-1]) == np.sign(t_new[-1]) and t[-1] * dy[-1] < 0 and abs(dy[-1]) > 1e-12 * np.linalg.norm(dy):
        return False
    return True


def _neck_ok(h: float, sig: float, u: np.ndarray, J0: np.ndarray, J1: np.ndarray) -> bool:
    """The step stays within its own branch. Near a change point two circuits pass within a gap
    of 2√δ (a pinched figure eight) and a pseudo-arclength step longer than that lands on the
    other one with a tangent that looks continuous (a full turn on a non-Grashof four-bar, both
    circuits of a Grashof one traced as one). Φ_y loses rank at the pinch: σ, its smallest
    singular value off the tangent, is the gradient of the row combination uᵀΦ, which vanishes
    there and grows like M · distance with M = ‖uᵀ ΔΦ_y‖ / ‖Δy‖ (exact along the step: the rows
    are quadratic in natural coordinates). σ / M is the distance to where that combination's
    gradient would vanish, so h ≤ NECK · σ / M keeps every step short of the pinch while it
    approaches (the steps shrink geometrically) and under the gap at it. Measured on the same
    row combination as σ, the bound does not depend on how the rows are scaled; far from a
    pinch it does not bind."""
    M = float(np.linalg.norm(u @ (J1 - J0))) / max(h, 1e-300)
    return h * M <= NECK * sig


def _closes(y: np.ndarray, yc: np.ndarray, start: np.ndarray, t0: np.ndarray, h: float) -> bool:
    """Does the step y → yc pass the start (drive already shifted to this turn), moving the way
    the trace left it? Then the step ends at the start and the circuit is closed."""
    d = yc - y
    dd = float(d @ d)
    if dd <= 0 or d @ t0 <= 0:
        return False
    f = float((start - y) @ d) / dd
    if not -0.05 <= f <= 1.05:
        return False
    return float(np.linalg.norm(y + f * d - start)) <= 0.1 * max(h, math.sqrt(dd))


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
    h_max = 0.02 * L
    aug = _Augmented(an, L)
    y = np.concatenate([q0, [theta0 * L]])
    tol = corrector_tol(an, q0, theta0, L)
    t, sig, u, Jy = aug.frame(y)
    if t[-1] < 0:  # start in the direction of increasing input
        t = -t
    y_start, t0 = y.copy(), t.copy()
    ys, ss, ts = [y.copy()], [0.0], [t.copy()]
    limits: list[int] = []
    s = 0.0
    closed = False
    message = f"stopped after {max_steps} steps"
    travel = 0.0
    turn = 2 * math.pi * L if an.drive.rotary else 0.0
    for _ in range(max_steps):
        accepted = False
        while h > 1e-9 * L:
            yp = y + h * t
            yc, ok = aug.correct(yp, t, tol)
            if ok and np.linalg.norm(yc - yp) < 0.2 * h:
                t_new, sig_new, u_new, J_new = aug.frame(yc, t)
                if _step_ok(t, t_new, yc - y) and _neck_ok(float(np.linalg.norm(yc - y)), sig, u, Jy, J_new):
                    accepted = True
                    break
            h /= 2
        if not accepted:
            message = f"continuation failed at drive {y[-1] / L:.9g} (singular circuit point)"
            break
        # closed: the step passes the start (drive modulo 2π for a crank), after leaving it
        if len(ys) > 3:
            k_turn = round((yc[-1] - y_start[-1]) / turn) if turn else 0
            start = y_start.copy()
            start[-1] += k_turn * turn
            if _closes(y, yc, start, t0, h):
                yc, t_new, closed = start, t0.copy(), True
        if np.sign(t_new[-1]) != np.sign(t[-1]) and abs(t[-1]) > 0:
            limits.append(len(ys))  # the limit lies between the previous sample and this one
        travel += abs(yc[-1] - y[-1]) / L
        s += float(np.linalg.norm(yc - y))
        y, t = yc, t_new
        if not closed:
            sig, u, Jy = sig_new, u_new, J_new
        ys.append(y.copy())
        ss.append(s)
        ts.append(t.copy())
        if closed:
            message = "circuit closed"
            break
        h = min(h * 1.5, h_max)
        if travel > max_turns * 2 * math.pi and an.drive.rotary:
            message = "drive travel limit reached without closing"
            break
    Y = np.array(ys)
    circ = Circuit(Y[:, :-1], Y[:, -1] / L, np.array(ss), closed, limits, message, float(s) if closed else 0.0)
    circ._tangents = np.array(ts)  # for limit refinement and membership
    circ._scale = L
    circ._tol = tol
    return circ


def limit_value(an: Analysis, circ: Circuit, k: int) -> tuple[float, float]:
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
    tol = circ._tol

    def theta(sig: float) -> float:
        y, _ = aug.correct(y0 + sig * t0, t0, tol, min_iter=2)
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
