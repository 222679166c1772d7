"""A crank's precision points on its whole circuit: the solver traces it by pseudo-arclength
continuation (:func:`prepare`, before the export: its limits set the sweep range), MuJoCo traces it
itself (:func:`check`); branch, circuit and order defects fail the run."""

from __future__ import annotations

import math

import numpy as np

from natsynth.synth.analysis.branches import branch_report
from natsynth.synth.analysis.kinematics import Analysis

from ..context import RunContext
from ..targets import crank_input, precision_targets
from .precision import target_line


def prepare(ctx: RunContext) -> None:
    """The solver's branch analysis of a crank: the whole circuit through every precision point."""
    if not ctx.drive.rotary:
        return
    m, r = ctx.model, ctx.result
    ctx.branches = branch_report(m, r.design, r.coordinates, ctx.drive, tol=ctx.vopt["position_tol_rel"])
    circ = ctx.branches.pop("_circuit", None)
    if circ is not None:
        an = Analysis(m, r.design, r.coordinates[m.precision_points[0]], ctx.drive)
        ctx.solver_circuit = [an.coordinates(q) for q in circ.q]
        ctx.solver_branch = sample_branches(circ, ctx.branches["precision_points"])
    ctx.report.data["branches_solver"] = ctx.branches


def sample_branches(circ, points: list[dict]) -> list[int]:
    """The branch label of every sample of the solver's circuit trace: the report's canonical
    labels for arcs holding a precision point, the next free numbers for the others."""
    arcs = [circ.branch_of(k) for k in range(len(circ.q))]
    canon = {p["arc"]: p["branch"] for p in points if p.get("reached") and p.get("arc") is not None}
    nxt = max(canon.values(), default=-1) + 1
    for a in sorted(set(arcs) - set(canon)):
        canon[a], nxt = nxt, nxt + 1
    return [canon[a] for a in arcs]


def check(ctx: RunContext) -> None:
    """A crank: MuJoCo traces the whole circuit itself (through limit positions), every precision
    point is located on it and its targets measured at its input; the branch analyses of solver
    and MuJoCo must agree, and a branch / circuit / order defect fails the run."""
    if not ctx.drive.rotary:
        return
    import natsynth.validate.circuit as vc
    from natsynth.mjcf_export import site_name

    model, result, drive, report = ctx.model, ctx.result, ctx.drive, ctx.report
    points = [n for n, e in model.entities.items() if not e.vector]
    moving = [n for n in points if model.entities[n].kind != "fixed"]
    trace = ctx.trace = vc.trace_circuit(str(ctx.xml), [site_name(n) for n in moving])
    ptargets = precision_targets(model, result.design, drive, ctx.problem)
    inputs = crank_input(model, result.design, drive, ctx.problem)
    limits_deg = [math.degrees(lm["drive"]) for lm in trace.limits]
    report.data["branches_mujoco"] = {"closed": trace.closed, "message": trace.message,
                                      "limit_positions_deg": limits_deg,
                                      "samples": int(len(trace.drive))}
    rows = []
    canon: dict[int, int] = {}  # branch labels in precision-point order, as the solver's
    for pp, hit in zip(model.precision_points, _locate(ctx, trace, moving)):
        hit["precision_point"] = pp
        if "branch" in hit:  # the nearest branch even when missed: the input targets are read there
            hit["trace_branch"] = hit["branch"]
            hit["branch"] = canon.setdefault(hit["trace_branch"], len(canon)) if hit["reached"] else None
        hit["drive_deg"] = math.degrees(hit.get("drive", math.nan))
        hit["solver_drive_deg"] = math.degrees(drive.value(result.coordinates[pp]))
        rows.append(hit)
        _measure_targets(ctx, trace, pp, hit, inputs.get(pp), ptargets[pp], points, ", ".join(moving))
    report.data["branches_mujoco"]["precision_points"] = rows
    _compare_branches(ctx, trace, rows, limits_deg)
    report.data["precision_points_mujoco"] = rows


def _locate(ctx: RunContext, trace, moving: list[str]) -> list[dict]:
    """Each precision point's configuration located on MuJoCo's circuit. The whole configuration
    (every moving point) is matched: one point alone can pass its target twice per turn (a rocker
    tip), a configuration occurs once on a circuit."""
    import natsynth.validate.circuit as vc
    from natsynth.mjcf_export import site_name

    model, result = ctx.model, ctx.result
    targets_xyz = np.array([np.concatenate([np.pad(np.asarray(result.coordinates[pp][n], float),
                                                   (0, 3 - model.dim)) for n in moving])
                            for pp in model.precision_points])
    # all at once: O(N) settles
    return vc.locate_many(trace, [site_name(n) for n in moving], targets_xyz, tol=ctx.vopt["position_tol_rel"])


def _measure_targets(ctx: RunContext, trace, pp: str, hit: dict, v_in: float | None, targets: list,
                     points: list[str], probe: str) -> None:
    """The design requirements of precision point ``pp``, measured on MuJoCo's sites at its input
    on the branch it was located on (or, without an input target, where it was located)."""
    import natsynth.validate.circuit as vc
    from natsynth.mjcf_export import site_name

    model, report, tol = ctx.model, ctx.report, ctx.vopt["position_tol_rel"]
    if v_in is None or "trace_branch" not in hit:
        report.add("targets", f"P{pp}: MuJoCo puts {probe} on their targets (|Δ| / size)",
                   hit["distance_rel"], tol, "rel",
                   detail=f"branch {hit.get('branch')}, crank {hit['drive_deg']:.6f} deg")
        if v_in is None:
            return
    if "trace_branch" not in hit:
        return
    got = vc.drive_on_branch(trace, hit["trace_branch"], v_in, [site_name(n) for n in points])
    hit["input_deg"] = math.degrees(v_in)
    coords = {n: np.asarray(got["sites"][site_name(n)], float)[: model.dim] for n in points}
    at = f"at input {math.degrees(v_in):.4f} deg"
    for t in targets:
        if t.vector:  # MuJoCo has no site for a vector: the solver's motion at the same input
            _vector_line(ctx, pp, t, v_in, at)
            continue
        target_line(ctx, "targets", pp, t, coords, f" {at}", detail=f"branch {hit['branch']}")
        if t.kind == "angle":
            want = float(t.value[0])
            got_deg = want + math.remainder(float(t.measured(coords)[0]) - want, 360.0)
            ctx.angle_targets.append((pp, math.degrees(v_in), want, got_deg, t.tolerance))


def _compare_branches(ctx: RunContext, trace, rows: list[dict], limits_deg: list[float]) -> None:
    """Solver and MuJoCo: the same branches (labels are canonical on both sides), the same limits
    and the same order; the solver's defects and a split circuit fail the run."""
    import natsynth.validate.circuit as vc

    report, sb = ctx.report, ctx.branches
    order, in_order = vc.sequence(trace, rows)
    seq = [rows[i]["precision_point"] for i in order]
    report.data["branches_mujoco"]["sequence"] = seq
    report.data["branches_mujoco"]["in_order"] = in_order
    same = ([r.get("branch") if r["reached"] else None for r in rows]
            == [p["branch"] for p in sb["precision_points"]]
            and len(limits_deg) == len(sb["limit_positions"])
            and all(any(abs(a - b["drive_deg"]) < 1e-6 for a in limits_deg) for b in sb["limit_positions"])
            and seq == sb["sequence"])
    report.add("branches", "solver and MuJoCo branch analyses agree (limits to 1e-6 deg)",
               0.0 if same else 1.0, 0.0,
               detail=f"solver limits {[round(b['drive_deg'], 6) for b in sb['limit_positions']]}, "
                      f"MuJoCo {[round(a, 6) for a in limits_deg]} deg; branches solver "
                      f"{_runs([p['branch'] for p in sb['precision_points']])}, MuJoCo "
                      f"{_runs([r.get('branch') for r in rows])}")
    if sb["defects"]:
        report.add("branches", "precision points on one branch, in order (circuit/branch/order defect)",
                   1.0, 0.0, detail=_defect_text(sb, ctx.unit or "length units"))
    if not sb.get("circuit_count_ok", True):  # more circuits traced than the four-bar has: a trace fault
        report.add("branches", "circuits holding precision points ≤ the Grashof type's count",
                   float(sb["circuits_found"]), float(sb["circuits_grashof"]),
                   detail="the solver's trace split one circuit: its circuit verdict is not to be trusted")


def _runs(labels: list) -> str:
    """``[0, 0, 0, 1]`` for a few labels; ``0×4998, 1×2`` (runs) for thousands of precision points."""
    if len(labels) <= 12:
        return str(labels)
    out, prev, n = [], object(), 0
    for b in [*labels, object()]:
        if b == prev:
            n += 1
            continue
        if n:
            out.append(f"{prev}×{n}")
        prev, n = b, 1
    return "[" + ", ".join(out) + "]"


def _defect_text(sb: dict, unit: str) -> str:
    """The defect line's detail; ``unit``: a coordinate drive's (a crank's limits are in deg)."""
    parts = [f"{', '.join(sb['defects'])} defect"]
    passes = []
    for b in sb["between"]:
        rotary = "limit_positions_deg" in b
        at = b["limit_positions_deg" if rotary else "limit_positions"]
        if at:
            passes.append(f"P{b['from']}→P{b['to']} passes limit position(s) at "
                          f"{', '.join(f'{v:.4f}' for v in at)} {'deg' if rotary else unit}")
    parts += passes[:5] + ([f"and {len(passes) - 5} more"] if len(passes) > 5 else [])
    missing = [str(p["precision_point"]) for p in sb["precision_points"] if not p["reached"]]
    if missing:
        ref = str(sb.get("reference", "1"))
        listed = (", ".join(f"P{p}" for p in missing[:10])
                  + (f" and {len(missing) - 10} more" if len(missing) > 10 else ""))
        if ref in missing:
            # the trace starts at the reference's own configuration: not finding it there again is
            # the trace's fault, and every placement on that trace with it (it once read
            # "not on the circuit of P1: 1, ...")
            parts.append(f"the solver's trace from P{ref} does not pass P{ref} itself, so its placements "
                         f"are not to be trusted (a trace fault); not placed on it: {listed}")
        else:
            parts.append(f"not on the circuit of P{ref}: {listed}")
    if "order" in sb["defects"]:
        seq = sb["sequence"]
        parts.append("met in the order " + " → ".join(f"P{p}" for p in seq[:12]) + (" …" if len(seq) > 12 else ""))
    return "; ".join(parts)


def _vector_line(ctx: RunContext, pp: str, t, v_in: float, at: str) -> None:
    """A target on a unit vector (or about a moving axis) at a crank's precision point: measured
    on the solver's own motion of the design (synth.analysis.kinematics, the analysis the solver's sweep
    runs) at the precision point's input, continued from its synthesised pose, as the docs say
    (natsynth.targets); an input the analysis does not reach fails the line."""
    m, r = ctx.model, ctx.result
    an = Analysis(m, r.design, r.coordinates[pp], ctx.drive)
    q, ok = an.solve(v_in, an.q0)
    if not ok:
        ctx.report.add("targets", f"P{pp}: {t.describe()} {at}", math.inf, 0.0,
                       detail="the solver's analysis does not reach the input from the precision pose")
        return
    coords = {n: np.asarray(c, float) for n, c in an.coordinates(q).items()}
    target_line(ctx, "targets", pp, t, coords, f" {at} (solver: MuJoCo has no site for a vector)",
                detail="solver analysis from the precision pose", source="solver")
