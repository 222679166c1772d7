"""The verdict as synth/solvers/outcome.py computed it before issue 28's item 5 (per instance,
in Python): the independent reference tests/test_fast_verdict.py compares the vectorised verdict
with, on every bundled example. Copied from outcome.py at a15cb69 with its structure caches
removed (every call recomputes roles and used slots); not used by the library."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from natsynth.synth.solvers.outcome import (
    AT_BOUND,
    DEFAULT_TOL,
    GOALS,
    LEAST_SQUARES_STOPS,
    SHORT_LINK,
    Assessment,
)


def reference_report(problem, x):
    """problem.report(x) as it was: per instance, from its own error array (label, kind, rows,
    n_eq, max_abs, sum_sq)."""
    out = []
    for inst, err in zip(problem.instances + problem.checks, problem.instance_errors(x)):
        out.append({"label": inst.label, "kind": inst.kind.name, "rows": list(inst.rows),
                    "n_eq": inst.kind.n_eq(), "max_abs": float(np.abs(err).max()) if err.size else 0.0,
                    "sum_sq": float((err**2).sum())})
    return out


def outcome_of(solved: bool, goal: str, stop_reason: str) -> str:
    if solved:
        return "solved"
    if goal == "least_squares" and stop_reason in LEAST_SQUARES_STOPS:
        return "least_squares_minimum"
    return "not_solved"


def mechanism_size(problem, x: np.ndarray) -> float:
    """Bounding-box diagonal of every point over all precision points (1 when degenerate)."""
    ents = problem.model.entities
    index = getattr(getattr(problem, "layout", None), "entity_index", None)
    try:  # the same values as coordinates(x) gives, without its dictionaries of lists
        z = problem.z(x)
        a = np.concatenate([z[ix] for n, ix in index.items() if n in ents and not ents[n].vector])
    except (AttributeError, ValueError, TypeError):  # a problem-like object, or no / mixed points
        pts = [c for per in problem.coordinates(x).values() for n, c in per.items()
               if n in ents and not ents[n].vector]
        a = np.asarray(pts, float) if pts else np.zeros((0, 0))
    if not a.size:
        return 1.0
    d = float(np.linalg.norm(a.max(axis=0) - a.min(axis=0)))
    return d if d > 0 and math.isfinite(d) else 1.0


def assess(problem, x: np.ndarray, stop_reason: str, goal: str = "exact", tol: float = DEFAULT_TOL,
           rank=None) -> Assessment:
    """Judge ``x`` against every row of ``problem`` (see the module docstring for the rule)."""
    if goal not in GOALS:
        raise ValueError(f"unknown goal {goal!r}; known: {', '.join(GOALS)}")
    size = mechanism_size(problem, x)
    unit = str(problem.model.meta.get("units", "") or "")
    targets: list[dict[str, Any]] = []
    soft: list[dict[str, Any]] = []
    worst: dict[str, Any] | None = None
    hard_ok = joints_ok = True
    z = None
    errors = problem.instance_errors(x) if hasattr(problem, "instance_errors") else None
    for i, (inst, role, powers, tolerance) in enumerate(instance_roles(problem)):
        if errors is not None:
            err = errors[i]
        else:
            z = problem.z(x) if z is None else z
            err = np.asarray(inst.kind.compute_error([z[ix] for ix in inst.index]), float)
        if role == "soft":
            soft.append({"label": inst.label, "kind": inst.kind.name,
                         "max_abs": float(np.abs(err).max()) if err.size else 0.0})
            continue
        limit = tol * float(size) ** powers
        scaled = np.abs(err) / limit
        scaled[~np.isfinite(scaled)] = np.inf
        if role == "target":
            z = problem.z(x) if z is None else z
            targets += _target_rows(inst, [z[ix] for ix in inst.index], err, scaled, tolerance, size)
            continue
        top = scaled.max() if err.size else None
        if err.size and top > (worst["scaled"] if worst else -1.0):
            r, j = np.unravel_index(int(np.argmax(scaled)), scaled.shape)
            worst = {"label": inst.label, "kind": inst.kind.name, "row": inst.rows[r],
                     "residual": float(err[r, j]), "limit": float(limit[j]),
                     "scaled": float(scaled[r, j]), "role": inst.kind.role}
        hard_ok = hard_ok and (not err.size or bool(top <= 1.0))
        joints_ok = joints_ok and (inst.kind.role == "guard" or not err.size or bool(top <= 1.0))
    solved = hard_ok and all(t["met"] for t in targets)
    a = Assessment(solved, goal, outcome_of(solved, goal, stop_reason), stop_reason, tol, size,
                   unit, hard_ok, worst, targets, soft)
    a.warnings = design_warnings(problem, x, size, rank) + _check_warnings(problem, x, tol, size)
    if a.outcome == "least_squares_minimum" and not hard_ok and worst is not None:
        if worst.get("role") == "guard":
            # a one-sided guard (keep away from a singularity) past its bound: a margin the
            # compromise gave up, not a joint that fails to close
            a.warnings.append(f"least-squares minimum: guard row {worst['label']} at {worst['row']} is "
                              f"{abs(worst['residual']):.3g} past its bound ({worst['scaled']:.3g} × its "
                              "tolerance): the compromise gives up that much of the guard's margin"
                              + ("; every other geometric row is within its tolerance" if joints_ok else ""))
        else:
            a.warnings.append(f"least-squares minimum: geometric row {worst['label']} at {worst['row']} "
                              f"is off by {abs(worst['residual']):.3g} ({worst['scaled']:.3g} × its "
                              "tolerance): the design does not assemble exactly")
    return a


def hard_rows_off(problem, x: np.ndarray, tol: float) -> dict[str, tuple[float, str]]:
    """Per row (a precision point), the worst hard row outside its tolerance by the rule of
    :func:`assess` (|residual| > tol × size to the row's length power): (|residual| / size^power,
    instance label). Empty when every hard row holds."""
    size = float(mechanism_size(problem, x))
    out: dict[str, tuple[float, str]] = {}
    for (inst, role, powers, _), err in zip(instance_roles(problem), problem.instance_errors(x)):
        if role != "hard" or not err.size:
            continue
        rel = np.abs(err) / size ** powers
        rel[~np.isfinite(rel)] = np.inf
        for row, r in zip(inst.rows, rel.max(axis=1)):
            if r > tol and r > out.get(row, (0.0, ""))[0]:
                out[row] = (float(r), inst.label)
    return out


def instance_roles(problem) -> list[tuple[Any, str, np.ndarray, float | None]]:
    """(instance, "soft" | "target" | "hard", row length powers, tolerance) per instance:
    structure only, computed once per compiled problem (a repeated solve does not pay it). The
    "hard" rows are also the rows a least-squares fit keeps exact (:mod:`synth.solvers.constrained`)."""
    decls = {d.label: d for d in problem.model.constraints}
    out = []
    for inst in problem.instances:
        tolerance = getattr(decls.get(inst.label), "tolerance", None)
        if not inst.kind.hard:
            role = "soft"
        elif inst.kind.role == "functional" or tolerance is not None or any("&" in r for r in inst.rows):
            role = "target"
        else:
            role = "hard"
        out.append((inst, role, inst.kind.row_powers().astype(float), tolerance))
    return out


def _target_rows(inst, args, err, scaled, tolerance, size) -> list[dict[str, Any]]:
    m = inst.kind.measure(args)
    out = []
    for r, row in enumerate(inst.rows):
        if m is None:
            off = float(np.abs(err[r]).max())
            unit = f"length^{int(inst.kind.length_power)}" if inst.kind.length_power else "1"
            met = off <= tolerance if tolerance is not None else bool(scaled[r].max() <= 1.0)
            rec = {"off": off, "unit": unit}
        else:
            off = float(m["off"][r])
            rec = {"off": off, "unit": m["unit"]}
            if tolerance is not None:
                met = abs(off) <= tolerance
                if "radius_off" in m:  # the tip must also sit within the same arc radially
                    met = met and abs(float(m["radius_off"][r])) <= m["radius"][r] * math.radians(tolerance)
            else:
                met = bool(scaled[r].max() <= 1.0)
            if "radius_off" in m:
                rec["radius_off"] = float(m["radius_off"][r])
        if rec["unit"] == "length":
            rec["relative_to_size"] = abs(rec["off"]) / size
        out.append({"label": inst.label, "kind": inst.kind.name, "row": row, **rec,
                    "tolerance": tolerance, "met": bool(met) and math.isfinite(off)})
    return out


def _used_slots(problem) -> frozenset[int]:
    """Slots of z some equation reads: structure only, so computed once per compiled problem
    (a repeated solve of the same problem must not pay it again)."""
    used = None
    if used is None:
        # a set, not np.unique: np.unique without return arrays imports numpy.ma (~30 ms of
        # every `natsynth synthesize`)
        used = frozenset(np.concatenate(
            [ix.ravel() for inst in problem.instances + problem.checks for ix in inst.index]
            or [np.zeros(0, np.int64)]).tolist())
    return used


def design_warnings(problem, x: np.ndarray, size: float, rank=None) -> list[str]:
    """Design variables at a bound, short links, design variables no equation sees, rank."""
    out: list[str] = []
    lay = problem.layout
    xv = np.asarray(x, float)
    for name, i in lay.design_index.items():
        if i >= problem.nx:
            continue
        for side, b in (("lower", problem.lower[i]), ("upper", problem.upper[i])):
            if math.isfinite(b) and abs(xv[i] - b) <= AT_BOUND * max(abs(b), size):
                out.append(f"design variable {name} = {xv[i]:.6g} is at its {side} bound {b:.6g}")
    design = problem.design_values(x)
    for d in problem.model.constraints:
        fields = d.fields
        for f in _length_fields(d.kind):
            v = fields.get(f)
            val = design.get(v) if isinstance(v, str) else v
            if isinstance(val, (int, float)) and abs(val) < SHORT_LINK * size:
                pts = fields.get("points") or [fields.get("point"), fields.get("origin")]
                what = f"design variable {v}" if isinstance(v, str) else f"{f}"
                out.append(f"degenerate link {d.label} ({'-'.join(str(p) for p in pts if p)}): {what} = "
                           f"{val:.4g} is {100 * abs(val) / size:.2g} % of the mechanism size {size:.4g}")
    used = _used_slots(problem)
    for name, i in lay.design_index.items():
        if i not in used:
            out.append(f"design variable {name} is used by no equation: the result does not determine it")
    if rank is not None and rank.rank is not None and rank.rank < rank.n_unknowns:
        und = f": {', '.join(rank.undetermined_design)}" if rank.undetermined_design else ""
        out.append(f"rank deficient: rank of J {rank.rank} < {rank.n_unknowns} unknowns "
                   f"({rank.n_unknowns - rank.rank} direction(s) undetermined){und}")
    return out


@functools.cache
def _length_fields(kind: str) -> tuple[str, ...]:
    from natsynth.synth.core.constraints import KINDS

    cls = KINDS.get(kind)
    return tuple(getattr(cls, "lengths", ())) if cls is not None else ()


def _check_warnings(problem, x: np.ndarray, tol: float, size: float) -> list[str]:
    """Target consistency checks (constraints on constants only) that do not hold."""
    out = []
    if not problem.checks:
        return out
    z = problem.z(x)
    # the checks come after the instances in instance_errors (cached at this x by assess)
    errors = problem.instance_errors(x)[len(problem.instances):] \
        if hasattr(problem, "instance_errors") else [None] * len(problem.checks)
    for inst, e in zip(problem.checks, errors):
        err = np.abs(inst.kind.compute_error([z[ix] for ix in inst.index]) if e is None else e)
        limit = tol * float(size) ** inst.kind.row_powers().astype(float)
        if err.size and (err > limit).any():
            out.append(f"target check {inst.label}: the given data disagree by up to {err.max():.3g}")
    return out




def reference_rank(problem, x) -> tuple:
    """The dense rank report as rank_report computed it before (singular values, then the null
    space from the full Q of Jᵀ or the full SVD): (m, n, rank, undetermined design variables)."""
    m, n = problem.m, problem.nx
    J = problem.jacobian(x).toarray()
    s = np.linalg.svd(J, compute_uv=False)
    rank = int((s > max(s.max(), 1e-300) * 1e-9).sum())
    null_sq = None
    if rank < n:
        if rank == m:
            Q = np.linalg.qr(J.T, mode="reduced")[0]
            null_sq = 1.0 - np.einsum("ij,ij->i", Q, Q)
        else:
            vt = np.linalg.svd(J, full_matrices=True)[2]
            null_sq = np.einsum("ij,ij->j", vt[rank:], vt[rank:])
    und = [name for name, i in problem.layout.design_index.items()
           if null_sq is not None and i < n and null_sq[i] > 1e-6]
    return m, n, rank, und


def reference_to_dict(a: Assessment) -> dict[str, Any]:
    """Assessment.to_dict as it was: dataclasses.asdict (a deep copy), then the derived keys."""
    from dataclasses import asdict

    from natsynth.synth.solvers.outcome import RULE

    d = asdict(a)
    d["targets_met"] = a.targets_met
    d["tolerance"] = {"rule": RULE, "tol": d.pop("tol"), "size": d.pop("size"), "unit": d.pop("unit")}
    return d
