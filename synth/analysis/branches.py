"""Circuit, branch and order defects of precision-point designs (Chase & Mirth, 1993).

A design can pass through every precision point and still be useless: the points may lie on
different *circuits* (the linkage would have to be taken apart), or on different *branches* with
respect to the driven input (the input must pass a limit position and reverse between them).

The circuit through the reference precision point is traced whole (:mod:`.circuits`: limit
positions bracketed and refined, never stepped over). A *branch* is an arc of it between two
limit positions (θ monotonic on it). Every precision point is placed on a traced circuit by
*membership*: its configuration must be the circuit point the pseudo-arclength corrector finds
from the nearest traced sample, on the hyperplane through the point — never a fresh Newton solve
at its drive value, which may converge onto another circuit. A point on no traced circuit starts
a trace of its own, so every circuit holding a precision point is traced; for a four-bar their
number is checked against the Grashof type (two circuits iff s + l < p + q).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.model import Model
from ..solvers.newton import newton_batch
from .circuits import Circuit, _Augmented, limit_value, trace_circuit
from .kinematics import Analysis, Drive
from .linkage import grashof

__all__ = ["Circuit", "branch_report", "trace_circuit"]

#: a precision point off the traced circuits starts its own trace; at most this many extra
MAX_EXTRA_TRACES = 4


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
    Qt, th = _targets(an, pps, coordinates)
    i_ref = pps.index(ref)
    q0, _ = an.solve(float(th[i_ref]), Qt[i_ref].copy())
    circ = trace_circuit(an, q0, float(th[i_ref]), L)
    limits = _limits(an, circ)
    points = _place(an, circ, pps, Qt, th, size, L, tol)
    for p in points:
        p["circuit"] = 0 if p["reached"] else None
    extra = _other_circuits(an, pps, Qt, th, size, L, tol, points)
    found = 1 + sum(1 for c in extra if c["precision_points"])
    expected = _grashof_circuits(model, coordinates[ref])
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
        "other_circuits": extra,
        # circuits holding precision points, and what the Grashof type allows (four-bars only)
        "circuits_found": found, "circuits_grashof": expected,
        "circuit_count_ok": expected is None or found <= expected,
        "sequence": seq,
        "between": between,
        "in_order": bool(in_order),
        "single_branch": len(branches) <= 1,
        "defects": defect,
        "ok": not defect,
        "_circuit": circ,
    }


def _limits(an: Analysis, circ: Circuit) -> list[dict[str, Any]]:
    """Every bracketed limit position refined (drive and arclength); the circuit keeps their s."""
    out = []
    for k in circ.limits:
        v, sl = limit_value(an, circ, k)
        out.append({"sample": k, "s": sl, "drive": v, "drive_deg": math.degrees(v) if an.drive.rotary else None})
    circ.limit_s = [lm["s"] for lm in out]
    return out


def _other_circuits(an, pps, Qt, th, size, L, tol, points) -> list[dict[str, Any]]:
    """Trace the circuit of each precision point not on a traced one yet (its own configuration
    is a start); place the rest on it. Rows of ``points`` get their circuit's index."""
    out: list[dict[str, Any]] = []
    while len(out) < MAX_EXTRA_TRACES:
        todo = [i for i, p in enumerate(points) if p["circuit"] is None and not p.get("unassembled")]
        if not todo:
            break
        i = todo[0]
        q, ok = an.solve(float(th[i]), Qt[i].copy())
        if not ok or np.linalg.norm(q - Qt[i]) > tol * size:
            points[i]["unassembled"] = True  # not an assembly of this design: on no circuit
            continue
        c = trace_circuit(an, q, float(th[i]), L)
        lims = _limits(an, c)
        sub = [pps[j] for j in todo]
        rows = _place(an, c, sub, Qt[todo], th[todo], size, L, tol)
        names = []
        for j, r in zip(todo, rows):
            if r["reached"] or j == i:  # the start is on its own circuit by construction
                points[j]["circuit"] = len(out) + 1
                names.append(pps[j])
        out.append({"closed": c.closed, "trace": c.message, "samples": len(c.drive),
                    "limit_positions_deg": [lm["drive_deg"] for lm in lims], "precision_points": names})
    return out


def _grashof_circuits(model: Model, pose: dict[str, list[float]]) -> int | None:
    """Circuits of a planar four-bar from its Grashof type (2 iff s + l < p + q); None when the
    bodies are not a four-bar, or it is a change-point one (the count is not decisive there)."""
    if model.dim != 2:
        return None
    ents = model.entities
    ground = []
    for b in model.meta.get("body", []):
        pts = [p for p in b.get("points", []) if p in ents and not ents[p].vector]
        fx = [p for p in pts if ents[p].kind == "fixed"]
        mv = [p for p in pts if ents[p].kind == "moving"]
        if len(fx) == 1 and len(mv) == 1:
            ground.append((fx[0], mv[0]))
    if len(ground) != 2:
        return None
    (a, p1), (b, p2) = ground
    if not any(p1 in bd.get("points", []) and p2 in bd.get("points", []) for bd in model.meta.get("body", [])):
        return None
    r = {n: np.asarray(pose[n], float) for n in (a, p1, p2, b)}
    kind = grashof({"ground": float(np.linalg.norm(r[b] - r[a])), "input": float(np.linalg.norm(r[p1] - r[a])),
                    "coupler": float(np.linalg.norm(r[p2] - r[p1])), "output": float(np.linalg.norm(r[p2] - r[b]))})
    if kind == "change-point":
        return None
    return 1 if kind.startswith("non-Grashof") else 2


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


def _targets(an: Analysis, pps: list[str], coordinates) -> tuple[np.ndarray, np.ndarray]:
    """The precision points' configurations in the analysis's unknowns, and their drive values."""
    lay, nx = an.problem.layout, an.problem.nx
    Qt = np.empty((len(pps), nx))
    for i, pp in enumerate(pps):
        for n, table in lay.entity_index.items():
            ix = table[0]  # the analysis model has one configuration
            m = ix < nx
            Qt[i, ix[m]] = np.asarray(coordinates[pp][n])[m]
    return Qt, np.array([an.drive.value(coordinates[pp]) for pp in pps])


def _nearest_segments(Qs: np.ndarray, Qt: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``n`` polyline segments nearest to each target configuration (in q) and the projection
    parameter on each: (T, n) segment indices and (T, n) fractions in [0, 1]."""
    A, AB = Qs[:-1], Qs[1:] - Qs[:-1]
    ab2 = np.maximum((AB * AB).sum(1), 1e-300)
    n = min(n, len(A))
    ks, fs = np.empty((len(Qt), n), int), np.empty((len(Qt), n))
    for c0 in range(0, len(Qt), 256):
        T = Qt[c0:c0 + 256]
        f = np.clip(np.einsum("nkd,kd->nk", T[:, None, :] - A[None], AB) / ab2, 0.0, 1.0)
        d = np.linalg.norm(A[None] + f[..., None] * AB[None] - T[:, None, :], axis=2)
        k = np.argsort(d, axis=1)[:, :n]
        ks[c0:c0 + 256], fs[c0:c0 + 256] = k, np.take_along_axis(f, k, axis=1)
    return ks, fs


def _member(an: Analysis, circ: Circuit, Y: np.ndarray, b: np.ndarray, y0: np.ndarray, yt: np.ndarray,
            L: float) -> tuple[np.ndarray, np.ndarray]:
    """The traced circuit's point on the hyperplane through each target ``yt`` normal to the
    tangent of its base sample ``b``: chord Newton on [Φ(y); t_b·(y − yt)] = 0 from ``y0`` (on the
    segment), with the bordered Jacobian of sample b — regular at a limit position, and it stays
    on the traced circuit (a fixed-drive Newton may jump to another one). Vectorised over targets
    (:func:`synth.solvers.newton.newton_batch`, the targets placed together): a target is placed
    when max |Φ| is within the trace's tolerance and it is within 1e-12 L of its hyperplane; a
    target whose step is longer than L runs away (it is not near this segment) and is dropped."""
    aug = _Augmented(an, L)
    T = circ._tangents[b]
    P = {k: np.linalg.pinv(np.vstack([aug.J(Y[k]), circ._tangents[k][None, :]]), rcond=1e-12)
         for k in np.unique(b)}
    Pk = np.stack([P[k] for k in b])
    y = y0.copy()

    def residuals(idx: np.ndarray) -> np.ndarray:
        r = _residuals_at(an, y[idx, :-1], y[idx, -1] / L)
        return np.hstack([r, np.einsum("nd,nd->n", T[idx], y[idx] - yt[idx])[:, None]])

    def measure(G: np.ndarray) -> np.ndarray:  # each part against its own tolerance: ≤ 1 when placed
        return np.maximum(np.abs(G[:, :-1]).max(axis=1, initial=0.0) / circ._tol, np.abs(G[:, -1]) / (1e-12 * L))

    def step(idx: np.ndarray, G: np.ndarray, rm: np.ndarray) -> np.ndarray:
        return -np.einsum("nij,nj->ni", Pk[idx], G)
    ok, _ = newton_batch(residuals, step, y, tol=1.0, max_iter=39, max_step=L, together=True, measure=measure)
    return y, ok


def _place(an: Analysis, circ: Circuit, pps: list[str], Qt: np.ndarray, th: np.ndarray,
           size: float, L: float, tol: float) -> list[dict[str, Any]]:
    """Every precision point placed on the traced circuit by membership: reached?, arclength,
    arc of the trace. The three nearest segments are candidates (a circuit may pass near itself)."""
    Y = np.hstack([circ.q, circ.drive[:, None] * L])
    if len(Y) < 2:  # a trace that did not move: segments of zero length at its one sample
        Y = np.vstack([Y, Y])
    S = np.append(circ.s, circ.s[-1]) if len(circ.s) < len(Y) else circ.s
    K = len(circ.q)
    ks, fs = _nearest_segments(Y[:, :-1], Qt, 3)
    n = len(pps)
    reached = np.zeros(n, bool)
    base = np.minimum(ks[:, 0], K - 1)
    ystar = np.hstack([Qt, th[:, None] * L])
    err = np.full(n, math.inf)
    for c in range(ks.shape[1]):
        live = np.flatnonzero(~reached)
        if not live.size:
            break
        k, f = ks[live, c], fs[live, c]
        b = np.minimum(np.where(f < 0.5, k, k + 1), K - 1)
        thu = th[live]
        if an.drive.rotary:  # the trace's drive is continuous (may pass 2π): the sample's turn
            thu = circ.drive[b] + np.remainder(thu - circ.drive[b] + math.pi, 2 * math.pi) - math.pi
        yt = np.hstack([Qt[live], thu[:, None] * L])
        y0 = Y[k] + f[:, None] * (Y[k + 1] - Y[k])
        y, conv = _member(an, circ, Y, b, y0, yt, L)
        e = np.where(conv, np.linalg.norm(y[:, :-1] - Qt[live], axis=1) / size, math.inf)
        better = e < err[live]
        err[live[better]] = e[better]
        ok = conv & (e <= tol)
        idx = live[ok]
        reached[idx], base[idx], ystar[idx] = True, b[ok], y[ok]
    return _rows(an, circ, pps, reached, base, ystar, err, S, L)


def _rows(an, circ, pps, reached, base, ystar, err, S, L) -> list[dict[str, Any]]:
    """Report rows: a reached point's arclength from its base sample along that sample's tangent;
    next to a limit, the input's direction at the point itself says which side it is on."""
    ls = circ._limit_s()
    near_limit = set()
    for lk in circ.limits:  # the sample where θ was seen to turn, and its neighbours
        near_limit.update(range(lk - 2, lk + 3))
    aug = _Augmented(an, L)
    per = circ.perimeter if circ.closed and circ.perimeter > 0 else None
    rows = []
    for i, pp in enumerate(pps):
        b = int(base[i])
        th = float(ystar[i, -1] / L)
        s = float(S[b] + circ._tangents[b] @ (ystar[i] - np.append(circ.q[b], circ.drive[b] * L)))
        row: dict[str, Any] = {"precision_point": pp, "reached": bool(reached[i]), "sample": b,
                               "s": s, "arc": None, "branch": None, "drive": th,
                               "drive_deg": math.degrees(th) if an.drive.rotary else None,
                               "config_error_rel": float(err[i])}
        rows.append(row)
        if not reached[i]:
            continue
        if ls and b in near_limit:
            t = aug.tangent(ystar[i], circ._tangents[b])
            if abs(t[-1]) > 1e-9:
                j = sum(1 for v in ls if v < (s % per if per else s))
                if (t[-1] > 0) != (j % 2 == 0):  # θ rises on arcs 0, 2, … of the trace
                    li = int(np.argmin([abs(v - (s % per if per else s)) for v in ls]))
                    s = ls[li] + 1e-9 * L if (s % per if per else s) < ls[li] else ls[li] - 1e-9 * L
        if per:
            s %= per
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
