"""An independent branch / circuit / order classifier of a planar four-bar, in closed form.

Test code only: it imports nothing of natsynth, so it can judge ``synth.analysis.branches`` and
``validate.circuit``. The input crank O_in-P (length a), coupler P-Q (b), output Q-O_out (c),
ground O_in-O_out (g). With φ the input angle from the ground line, the distance d = |P - O_out|
obeys d² = a² + g² - 2ag·cos φ, and the dyad P-Q-O_out closes iff |b - c| <= d <= b + c. Its two
closures are mirror images across the line P-O_out: the assembly mode σ = sign((O_out - P) × (Q - P)).
A limit position of the input is where a closure bound is met (Q on the line P-O_out); there the
two modes join. So, with φ_lo / φ_hi the inner / outer bound of |φ| (0 / π when not met):

* no bound met: the input turns fully, each σ is its own circuit (2 circuits, no limits);
* one bound met: one interval of φ, the two σ join at both ends (1 circuit, 2 branches);
* both met: two mirror intervals ±[φ_lo, φ_hi], each with both σ (2 circuits, 2 branches each).

The count is checked against the Grashof type (2 circuits iff s + l < p + q). Branch = (circuit,
σ) where the input has limits (θ is monotonic between them), the circuit where it turns fully.
Order is read along the circuit with a parameter u that runs once round it: σ = +1 from φ_lo to
φ_hi, then σ = -1 back (cyclic), or θ itself for a fully turning input (cyclic), or φ along one
branch (linear: the input must reverse at a limit to come back).
"""

from __future__ import annotations

import math

import numpy as np


def _cross(u, v) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def configuration(design: dict, A, B, P3) -> dict[str, np.ndarray]:
    """Points 1 and 2 of the spec's four-bar A-1-2-B with coupler point 3 at ``P3``.

    1 is on the circles (A, L1A) and (P3, L13); 2 follows from the coupler triangle
    (|12| = L12 by the law of cosines, W = (2 - 1) × (3 - 1) fixes the side). Of the two
    candidates for 1, the exact design closes |2 - B| = L2B with one only.
    """
    A, B, P3 = (np.asarray(v, float) for v in (A, B, P3))
    r1, r13 = design["L1A"], design["L13"]
    dv = P3 - A
    dist = float(np.linalg.norm(dv))
    e = dv / dist
    n = np.array([-e[1], e[0]])
    x = (dist**2 + r1**2 - r13**2) / (2 * dist)
    h = math.sqrt(max(r1**2 - x**2, 0.0))
    best = None
    for s in (1.0, -1.0):
        p1 = A + x * e + s * h * n
        d13 = float(np.linalg.norm(P3 - p1))
        e3 = (P3 - p1) / d13
        n3 = np.array([-e3[1], e3[0]])
        # (x e3 + y n3) × (d13 e3) = -y d13 = W
        p2 = p1 + (design["L12"] ** 2 - design["L23"] ** 2 + d13**2) / (2 * d13) * e3 - design["W"] / d13 * n3
        res = abs(float(np.linalg.norm(p2 - B)) - design["L2B"])
        if best is None or res < best[0]:
            best = (res, p1, p2)
    res, p1, p2 = best
    if res > 1e-8 * max(1.0, design["L2B"]):
        raise ValueError(f"design does not close at {P3.tolist()}: rocker off by {res:g}")
    return {"A": A, "B": B, "1": p1, "2": p2, "3": P3}


def grashof_circuits(a: float, b: float, c: float, g: float) -> int:
    """Circuits of a four-bar from its Grashof type: s + l < p + q → 2, else 1."""
    s = sorted((a, b, c, g))
    return 2 if s[0] + s[3] < s[1] + s[2] else 1


def classify(configs: list[dict[str, np.ndarray]], pivot: str, tip: str, other_tip: str,
             other_pivot: str) -> dict:
    """Flags of the precision-point configurations ``configs`` (in prescribed order) with the
    crank ``pivot``-``tip`` as the input, traced from the first configuration's circuit."""
    c0 = configs[0]
    a = float(np.linalg.norm(c0[tip] - c0[pivot]))
    b = float(np.linalg.norm(c0[other_tip] - c0[tip]))
    c = float(np.linalg.norm(c0[other_tip] - c0[other_pivot]))
    gv = c0[other_pivot] - c0[pivot]
    g = float(np.linalg.norm(gv))
    th_g = math.atan2(gv[1], gv[0])

    def bound(dd: float) -> float:  # |φ| at which d = dd
        return math.acos(max(-1.0, min(1.0, (a * a + g * g - dd * dd) / (2 * a * g))))

    inner = abs(g - a) < abs(b - c)   # d can fall below |b - c|
    outer = g + a > b + c             # d can exceed b + c
    lo = bound(abs(b - c)) if inner else 0.0
    hi = bound(b + c) if outer else math.pi
    n_circ = 2 if inner == outer else 1
    if n_circ != grashof_circuits(a, b, c, g):
        raise AssertionError("circuit count from the input's range disagrees with the Grashof type")
    pts = []
    for cf in configs:
        P, Q = cf[tip], cf[other_tip]
        th = math.atan2(*(P - cf[pivot])[::-1])
        phi = math.remainder(th - th_g, 2 * math.pi)
        sigma = 1 if _cross(cf[other_pivot] - P, Q - P) > 0 else -1
        if not inner and not outer:      # full turn: circuit = mode, u = θ
            circ, branch, u = sigma, sigma, phi % (2 * math.pi)
        else:
            if inner and outer:          # two mirror intervals: the side of the ground line
                circ, psi = (1 if phi > 0 else -1), abs(phi)
            elif outer:                  # one interval through φ = 0
                circ, psi = 0, phi + hi
                lo_, hi_ = 0.0, 2 * hi
            else:                        # one interval through φ = π
                circ, psi = 0, phi % (2 * math.pi)
                lo_, hi_ = lo, 2 * math.pi - lo
            if inner and outer:
                lo_, hi_ = lo, hi
            branch = (circ, sigma)
            u = psi - lo_ if sigma > 0 else (hi_ - lo_) + (hi_ - psi)
        pts.append({"phi": phi, "sigma": sigma, "circuit": circ, "branch": branch, "u": u})
    ref = pts[0]["circuit"]
    reached = [i for i, p in enumerate(pts) if p["circuit"] == ref]
    branches = {pts[i]["branch"] for i in reached}
    limits = inner or outer
    if limits and len(branches) == 1:   # along one branch: linear in u (monotonic with θ there)
        in_order = _linear_in_order([pts[i]["u"] for i in reached])
    else:
        in_order = _cyclic_in_order([pts[i]["u"] for i in reached])
    defects = []
    if len(reached) < len(pts):
        defects.append("circuit")
    if len(branches) > 1:
        defects.append("branch")
    if not in_order:
        defects.append("order")
    return {"links": {"input": a, "coupler": b, "output": c, "ground": g}, "circuits": n_circ,
            "ref_limits_deg": _limits_deg(th_g, lo, hi, inner, outer, ref),
            "full_turn": not limits, "points": pts, "reached": reached, "defects": defects}


def _limits_deg(th_g: float, lo: float, hi: float, inner: bool, outer: bool, circ: int) -> list[float]:
    """Input angles (deg, in [0, 360)) of the limit positions on circuit ``circ``: at φ = ±φ_lo and
    ±φ_hi where those bounds are met, only the circuit's own side of the ground line when the
    input has two intervals."""
    sides = (circ,) if inner and outer else (1, -1)
    out = [th_g + s * v for v, on in ((lo, inner), (hi, outer)) if on for s in sides]
    return sorted(math.degrees(v) % 360.0 for v in out)


def _linear_in_order(u: list[float]) -> bool:
    rank = list(np.argsort(u))
    return rank == sorted(rank) or rank == sorted(rank, reverse=True)


def _cyclic_in_order(u: list[float]) -> bool:
    """The prescribed sequence met in one direction round a closed curve, from any start."""
    rank = [int(i) for i in np.argsort(u)]
    n = len(rank)
    for seq in (rank, rank[::-1]):
        r = seq.index(0)
        if seq[r:] + seq[:r] == list(range(n)):
            return True
    return False
