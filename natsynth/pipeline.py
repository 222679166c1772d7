"""synthesize → export → MuJoCo sweep → compare: the ``natsynth run`` job and its parts.

Everything MuJoCo measures comes from ``validate`` (which never imports ``synth``); the solver's
own reference curves come from ``synth.kinematics``; this module only lines them up.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from synth.branches import branch_report
from synth.cli import CLIError, print_summary
from synth.io import atomic_write_text, write_json
from synth.kinematics import Analysis, Drive, mobility
from synth.model import Model
from synth.solve import synthesize
from synth.spec import analysis_options, load_spec, validate_options

from . import measure


@dataclass
class Check:
    """One pass/fail line of a run."""

    group: str
    name: str
    value: float
    tolerance: float
    unit: str = ""
    detail: str = ""
    #: a reported residual, not a requirement: a least-squares target without a tolerance of its own
    info: bool = False

    @property
    def ok(self) -> bool:
        return self.info or bool(np.isfinite(self.value) and self.value <= self.tolerance)

    def to_dict(self) -> dict[str, Any]:
        return {"group": self.group, "name": self.name, "value": self.value,
                "tolerance": None if self.info else self.tolerance, "unit": self.unit, "ok": self.ok,
                "requirement": not self.info, "detail": self.detail}


@dataclass
class RunReport:
    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)

    def add(self, *a, **k) -> Check:
        c = Check(*a, **k)
        self.checks.append(c)
        return c

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)


# -- helpers ---------------------------------------------------------------------------------------
def _size(coords: dict[str, list[float]]) -> float:
    p = np.array(list(coords.values()), float)
    return max(float(np.ptp(p, axis=0).max()), 1e-12)


def reference_pp(model: Model) -> str:
    """The configuration the export writes and sweeps start from: ``[analysis] reference``;
    else, for a coordinate drive with a range (wheel travel), the precision point nearest the
    middle of the range (equilibrium); else the first precision point."""
    ref = analysis_options(model)["reference"]
    if ref is not None:
        return ref
    d = model.meta.get("drive", {})
    if d.get("kind") == "coordinate" and "range" in d:
        mid = 0.5 * sum(d["range"])
        drv = Drive.from_meta(d)
        vals = {}
        for p in model.precision_points:
            e = model.entities[drv.point]
            c = e.initial.get(p) if e.kind != "fixed" else None
            if c is not None:
                vals[p] = abs(float(c["xyz".index(drv.axis)]) - mid)
        if vals:
            return min(vals, key=vals.get)
    return model.precision_points[0]


def sweep_values(model: Model, drive: Drive, result, branches: dict | None,
                 steps: int = 0) -> np.ndarray:
    """Default drive values: the spec's range; else a full turn for a crank that turns fully, the
    reference branch between its limit positions otherwise; else the precision-point range with
    margin. Values run from the reference configuration outwards, ordered along the sweep."""
    meta = model.meta.get("drive", {})
    ref = drive.value(result.coordinates[reference_pp(model)])
    if drive.kind == "crank":
        if "range_deg" in meta:
            lo, hi = (math.radians(v) for v in meta["range_deg"])
        elif branches and branches["full_rotation"]:
            lo, hi = ref, ref + 2 * math.pi
        elif branches and branches["limit_positions"]:
            lims = sorted(lm["drive"] for lm in branches["limit_positions"][:2])
            lo, hi = lims[0] + 1e-3, lims[-1] - 1e-3
        else:
            vals = [drive.value(result.coordinates[p]) for p in model.precision_points]
            lo, hi = min(vals) - math.radians(10), max(vals) + math.radians(10)
        n = steps or 361
    else:
        if "range" in meta:
            lo, hi = meta["range"]
        else:
            vals = [drive.value(result.coordinates[p]) for p in model.precision_points]
            span = max(vals) - min(vals) or 1.0
            lo, hi = min(vals) - 0.1 * span, max(vals) + 0.1 * span
        n = steps or 201
    return with_precision_points(np.linspace(lo, hi, n), model, drive, result)


def with_precision_points(values: np.ndarray, model: Model, drive: Drive, result) -> np.ndarray:
    """``values`` (ascending) with every precision point's own drive value inserted, so each
    precision point is a sweep station and can be compared exactly, for every drive kind. A crank
    angle is first brought into the swept interval (mod 360°); a value outside the range is left
    out here and reported by the precision-point checks."""
    lo, hi = float(values[0]), float(values[-1])
    extra = []
    for p in model.precision_points:
        v = drive.value(result.coordinates[p])
        if drive.kind == "crank":
            v = lo + (v - lo) % (2 * math.pi)
        if lo - 1e-12 <= v <= hi + 1e-12:
            extra.append(min(max(v, lo), hi))
    out = np.unique(np.concatenate([values, extra]))
    # two stations closer than 1e-9 of the range would be one station twice: keep the inserted one
    keep = np.ones(out.size, bool)
    gap = 1e-9 * max(hi - lo, 1e-300)
    ex = np.asarray(extra)
    for i in range(1, out.size):
        if out[i] - out[i - 1] < gap:
            drop = i - 1 if ex.size and np.min(np.abs(ex - out[i])) < gap else i
            keep[drop] = False
    return out[keep]


def _two_way(values: np.ndarray, ref: float) -> tuple[np.ndarray, np.ndarray]:
    """Split sorted ``values`` into the part above ``ref`` (ascending) and below (descending)."""
    up = values[values >= ref]
    down = values[values < ref][::-1]
    return up, down


def solver_sweep(model: Model, design: dict[str, float], pose: dict[str, list[float]],
                 drive: Drive, values: np.ndarray) -> tuple[list[dict], np.ndarray, str]:
    """Continuous kinematic analysis from ``pose`` through ``values`` (both ways from it)."""
    an = Analysis(model, design, pose, drive)
    ref = drive.value(pose)
    up, down = _two_way(values, ref)
    out_up = an.sweep(up) if len(up) else None
    out_dn = an.sweep(down) if len(down) else None
    coords, vals, msgs = [], [], []
    if out_dn is not None:
        coords += out_dn.coordinates[::-1]
        vals += list(down[out_dn.ok][::-1])
        msgs.append(out_dn.message)
    if out_up is not None:
        coords += out_up.coordinates
        vals += list(up[out_up.ok])
        msgs.append(out_up.message)
    complete = all(m == "complete" for m in msgs)
    return coords, np.array(vals), "complete" if complete else "; ".join(msgs)


# -- MuJoCo side (validate) ---------------------------------------------------------------------
def mujoco_sweep(xml: Path, values: np.ndarray, points: list[str]) -> dict[str, Any]:
    """One MuJoCo sweep of the MJCF through ``values`` (validate walks outward from the written
    pose, both ways); the measured arrays, keyed by the spec's point names (the MJCF's site names
    are their escaped forms, :func:`mjcf_export.site_name`), plus the measurement itself."""
    import validate
    from mjcf_export import site_name

    sites = {p: site_name(p) for p in points}
    meas = validate.sweep(str(xml), values=values, sites=list(sites.values()), warn=False)
    return {
        "drive": np.asarray(meas.drive_actual), "sites": {p: np.asarray(meas.path(s)) for p, s in sites.items()},
        "settled": np.asarray(meas.settled), "max_violation": float(np.max(meas.eq_violation)),
        "branch_jumps": [float(values[j]) for j in meas.branch_jumps],
        "ok": meas.ok, "message": "; ".join(meas.messages) or "settled at every point",
        "points_per_s": meas.points_per_s, "measurement": meas,
    }


def _plain(o: Any) -> Any:
    """JSON for numpy values (the result dict holds a few)."""
    return o.tolist() if hasattr(o, "tolist") else str(o)


# -- the run ---------------------------------------------------------------------------------------
def run(spec: str, out: str, method: str | None = None, steps: int = 0,
        perturb: dict[str, float] | None = None) -> int:
    from synth.io import check_output_path

    from .outputset import OutputSet

    # an unusable --out fails now, not after a minute of synthesis and sweeps
    outdir = check_output_path(out, kind="dir", inputs=[spec], option="--out")
    OutputSet(outdir).check()
    model = load_spec(spec)
    unknown = sorted(set(perturb or {}) - set(model.design))
    if unknown:  # before the synthesis, not after it
        raise CLIError(f"--perturb: unknown design variable(s) {', '.join(unknown)}; known: {', '.join(model.design)}")
    original = model.copy()  # the baseline design and its poses, before any solver touched them
    result = synthesize(model, method=method)
    print_summary(model, result, out=sys.stdout)  # the current stdout (the default is bound at import)
    motion = None
    if result.strategy is not None:
        st = result.strategy
        model, motion = st.model, st.motion
        for s in st.stages:
            print(f"  stage {'+'.join(s['precision_points'])}: ΦᵀΦ {s['objective_initial']:.4g} -> "
                  f"{s['objective_final']:.4g} in {s['iterations']} iterations ({s['status']})")
        print(f"  synthesis {st.time_synthesis:.3f} s, motion check {st.time_check:.3f} s")
    # a plain-data copy: a --perturb what-if changes result.design later, never what result.json says
    res_d = json.loads(json.dumps(result.to_dict(), default=_plain))
    res_d["spec"] = str(Path(spec).resolve())
    if not result.accepted:
        # a new set too (so a kill cannot leave a mix), holding the previous set's files: the
        # earlier good result.json stays beside this run's result.failed.json
        with OutputSet(outdir, carry_previous=True,
                       info={"spec": res_d["spec"], "verdict": "synthesis did not converge"}) as s:
            write_json(s.path / "result.failed.json", res_d)
        print(f"natsynth run: synthesis did not converge; wrote {outdir / 'result.failed.json'}, "
              "nothing else (an earlier result.json is kept)")
        return 1
    # everything is written into a staging folder that becomes the set --out shows in one swap at
    # the end (natsynth.outputset): a run that fails or is killed half-way changes nothing
    with OutputSet(outdir, info={"spec": res_d["spec"]}) as s:
        code = _verify(spec, model, original, result, res_d, motion, s.path, steps, perturb)
        s.info["verdict"] = "PASS" if code == 0 else "FAIL"
    return code




def _verify(spec, model, original, result, res_d, motion, outdir: Path, steps: int,
            perturb: dict[str, float] | None) -> int:
    """Export, sweep in MuJoCo and the solver, compare, write the files into ``outdir``."""
    from mjcf_export import export_mjcf

    report = RunReport()
    if motion is not None:
        md = motion.to_dict()
        report.data["motion_check_solver"] = md
        report.add("solver", "motion check: the continuous sweep from equilibrium passes through every "
                   "precision pose and meets the targets", 0.0 if motion.ok else 1.0, 0.0,
                   detail="; ".join(md.get("problems", [])) or "ok")
    vopt = validate_options(model)
    ref = reference_pp(model)
    pose = result.coordinates[ref]
    size = _size(pose)
    if "drive" not in model.meta:
        raise CLIError(f"{spec}: drive: missing: a run sweeps the declared input")
    drive = Drive.from_meta(model.meta["drive"])
    if perturb:
        pose = _perturb(model, result, drive, pose, perturb, report, outdir, spec)
    # 0. with the drive held the analysis model must be rigid: a missing constraint would make
    #    every sweep below wander in its free directions (bogus limits, a false circuit defect)
    mob = mobility(Analysis(model, result.design, pose, drive),
                   [result.coordinates[p] for p in model.precision_points])
    if mob.dof:
        raise CLIError(f"{spec}: constraint: {mob.message}", 2)

    # 1. solver-side branch analysis: a crank's whole circuit through every precision point (a
    #    coordinate drive is checked on the continuous sweep below, in the solver and in MuJoCo)
    branches = None
    if drive.kind == "crank":
        branches = branch_report(model, result.design, result.coordinates, drive,
                                 tol=vopt["position_tol_rel"])
        circ = branches.pop("_circuit", None)
        if circ is not None:
            an = Analysis(model, result.design, result.coordinates[model.precision_points[0]], drive)
            report.data["_solver_circuit"] = [an.coordinates(q) for q in circ.q]
        report.data["branches_solver"] = branches

    # 2. export
    values = sweep_values(model, drive, result, branches, steps or vopt["steps"])
    xml_text = export_mjcf(model, result.design, pose, drive_range=(float(values[0]), float(values[-1])))
    write_json(outdir / "result.json", res_d)
    xml = outdir / "model.xml"
    atomic_write_text(xml, xml_text)

    # 3. sweeps: MuJoCo and solver
    points = [n for n, e in model.entities.items() if not e.vector]
    mj = mujoco_sweep(xml, values, points)
    s_coords, s_vals, s_msg = solver_sweep(model, result.design, pose, drive, values)
    report.add("mujoco", "settled at every sweep point", 0.0 if mj["ok"] else 1.0, 0.0,
               detail=mj["message"])
    report.add("mujoco", "largest loop-closure violation", mj["max_violation"] / size,
               vopt["position_tol_rel"], "rel")
    report.add("mujoco", "branch jumps in the sweep", float(len(mj["branch_jumps"])), 0.0,
               detail=json.dumps(mj["branch_jumps"])[:200])
    report.add("solver", "continuous kinematic sweep", 0.0 if s_msg == "complete" else 1.0, 0.0,
               detail=s_msg)

    curves: dict[str, dict[str, np.ndarray]] = {"solver": {}, "mujoco": {}}
    n_common = min(len(s_coords), len(mj["drive"]))
    unit = "deg" if drive.kind == "crank" else model.meta.get("units", "")
    x_mj = np.degrees(mj["drive"]) if drive.kind == "crank" else mj["drive"]
    curves["mujoco"]["drive"] = x_mj
    curves["solver"]["drive"] = np.degrees(s_vals) if drive.kind == "crank" else s_vals
    for p in points:
        curves["mujoco"][f"{p}"] = mj["sites"][p]
        if s_coords:
            curves["solver"][f"{p}"] = measure.xyz(s_coords, p)
    if n_common == len(values):
        dmax = max(float(np.abs(curves["mujoco"][p] - curves["solver"][p]).max()) for p in points)
        report.add("agreement", "point paths, solver vs MuJoCo (max |Δ| / size)", dmax / size,
                   vopt["agreement_tol_rel"], "rel")
    else:
        report.add("agreement", "point paths, solver vs MuJoCo", math.inf, vopt["agreement_tol_rel"],
                   detail=f"sweeps cover {len(s_coords)} (solver) and {len(mj['drive'])} (MuJoCo) "
                          f"of {len(values)} points")
    for o in model.meta.get("output", []):
        if o["kind"] != "angle":
            continue
        frm, to = o["segment"]
        a_mj = np.degrees(np.unwrap(np.arctan2(*(mj["sites"][to] - mj["sites"][frm])[:, [1, 0]].T)))
        curves["mujoco"][o["name"]] = a_mj
        if n_common == len(values):
            a_s = measure.segment_angle_deg(s_coords, frm, to)
            curves["solver"][o["name"]] = a_s
            report.add("agreement", f"{o['name']} angle, solver vs MuJoCo", float(np.abs(a_s - a_mj).max()),
                       vopt["agreement_tol_deg"], "deg")
        report.data.setdefault("swing", {})[o["name"]] = {
            "min_deg": float(a_mj.min()), "max_deg": float(a_mj.max()),
            "swing_deg": float(a_mj.max() - a_mj.min())}
    report.data["mujoco_sweep"] = {"points": int(len(mj["drive"])), "range": [float(values[0]), float(values[-1])],
                                   "unit": "rad" if drive.kind == "crank" else unit}

    # 4. precision points in MuJoCo: circuit trace through limit positions, pp located on it
    if drive.kind == "crank":
        _precision_points_in_mujoco(model, result, drive, xml, report, vopt, size)
    else:
        aligned = s_coords if len(s_coords) == len(mj["drive"]) else None
        _precision_poses_on_sweep(model, result, drive, mj, report, vopt, size, solver_coords=aligned)
        if s_coords:
            solver_side = {"drive": s_vals, "sites": {p: measure.xyz(s_coords, p) for p in points}}
            _precision_poses_on_sweep(model, result, drive, solver_side, report, vopt, size, "solver",
                                      solver_coords=s_coords)
    if "wheel" in model.meta:
        _wheel(model, original, result, drive, mj["measurement"], values, s_coords, pose, report, vopt, outdir)

    # 5. files
    _write_curves(outdir, curves)
    _plots(outdir, model, result, drive, curves, report)
    write_json(outdir / "validation.json", {
        "ok": report.ok, "checks": [c.to_dict() for c in report.checks], "notes": report.notes,
        **{k: v for k, v in report.data.items() if not k.startswith("_")}})
    _print_table(model, report)
    return 0 if report.ok else 1


def _precision_points_in_mujoco(model, result, drive, xml, report, vopt, size) -> None:
    import validate.circuit as vc
    from mjcf_export import site_name

    from .targets import crank_input, precision_targets

    points = [n for n, e in model.entities.items() if not e.vector]
    moving = [n for n in points if model.entities[n].kind != "fixed"]
    tol = vopt["position_tol_rel"]
    rows = []
    if drive.kind == "crank":
        trace = vc.trace_circuit(str(xml), [site_name(n) for n in moving])
        report.data["_trace"] = trace  # for the plots; not written to JSON
        ptargets = precision_targets(model, result.design, drive)
        inputs = crank_input(model, result.design, drive)
        least_squares = model.meta.get("solver", {}).get("goal") == "least_squares"
        unit = model.meta.get("units", "")
        limits_deg = [math.degrees(lm["drive"]) for lm in trace.limits]
        report.data["branches_mujoco"] = {"closed": trace.closed, "message": trace.message,
                                          "limit_positions_deg": limits_deg,
                                          "samples": int(len(trace.drive))}
        # the point that carries the design requirement: a prescribed point, else the last moving one
        # the whole configuration (every moving point) is matched: one point alone can pass its
        # target twice per turn (a rocker tip), a configuration occurs once on a circuit
        probe = ", ".join(moving)
        targets_xyz = np.array([np.concatenate([np.pad(np.asarray(result.coordinates[pp][n], float),
                                                       (0, 3 - model.dim)) for n in moving])
                                for pp in model.precision_points])
        hits = vc.locate_many(trace, [site_name(n) for n in moving], targets_xyz, tol=tol)  # all at once: O(N) settles
        canon: dict[int, int] = {}  # branch labels in precision-point order, as the solver's
        for pp, hit in zip(model.precision_points, hits):
            hit["precision_point"] = pp
            if "branch" in hit:  # the nearest branch even when missed: the input targets are read there
                hit["trace_branch"] = hit["branch"]
                hit["branch"] = canon.setdefault(hit["trace_branch"], len(canon)) if hit["reached"] else None
            hit["drive_deg"] = math.degrees(hit.get("drive", math.nan))
            hit["solver_drive_deg"] = math.degrees(drive.value(result.coordinates[pp]))
            rows.append(hit)
            # the design requirements themselves, measured on MuJoCo's sites at this precision point
            v_in = inputs.get(pp)
            if v_in is None or "trace_branch" not in hit:
                report.add("targets", f"P{pp}: MuJoCo puts {probe} on their targets (|Δ| / size)",
                           hit["distance_rel"], tol, "rel",
                           detail=f"branch {hit.get('branch')}, crank {hit['drive_deg']:.6f} deg")
                if v_in is None:
                    continue
            if "trace_branch" not in hit:
                continue
            got = vc.drive_on_branch(trace, hit["trace_branch"], v_in, [site_name(n) for n in points])
            hit["input_deg"] = math.degrees(v_in)
            coords = {n: np.asarray(got["sites"][site_name(n)], float)[: model.dim] for n in points}
            at = f"at input {math.degrees(v_in):.4f} deg"
            for t in ptargets[pp]:
                if t.vector:  # nothing to measure it on in MuJoCo: an unchecked target fails the run
                    report.add("targets", f"P{pp}: {t.describe()} {at}", math.inf, 0.0,
                               detail="a target on a unit vector: MuJoCo has no site to measure it on")
                    continue
                _target_line(report, "targets", pp, t, coords, vopt, size, unit, least_squares,
                             f" {at}", detail=f"branch {hit['branch']}")
        report.data["branches_mujoco"]["precision_points"] = rows
        sb = report.data["branches_solver"]
        order, in_order = vc.sequence(trace, rows)
        seq = [rows[i]["precision_point"] for i in order]
        report.data["branches_mujoco"]["sequence"] = seq
        report.data["branches_mujoco"]["in_order"] = in_order
        # the same branches (labels are canonical on both sides), the same limits and the same order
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
                       1.0, 0.0, detail=_defect_text(sb))
    report.data["precision_points_mujoco"] = rows


def _perturb(model, result, drive, pose, perturb, report, outdir: Path, spec: str):
    """What-if: change design variables after synthesis (to prove the checks catch it). The
    synthesised result (``result.json``) is kept as it was; ``result.perturbed.json`` records the
    perturbation, the changed design and its poses re-assembled at every precision point's input
    (None where the changed design does not assemble there). Returns the re-assembled reference
    pose; ``result.design`` is the changed design from here on (export and sweeps use it)."""
    design = dict(result.design)
    for k, dv in perturb.items():
        if k not in design:
            raise CLIError(f"--perturb: unknown design variable {k!r}; known: {', '.join(design)}")
        if not math.isfinite(dv):
            raise CLIError(f"--perturb: {k}={dv}: the change must be a finite number")
        design[k] += dv
        report.notes.append(f"design variable {k} perturbed by {dv:+g} after synthesis")
        print(f"natsynth run: --perturb {k} {dv:+g} -> {design[k]:.6g} (after synthesis)")
    coords: dict[str, Any] = {}
    for pp in model.precision_points:
        an = Analysis(model, design, result.coordinates[pp], drive)
        q, ok = an.solve(drive.value(result.coordinates[pp]), an.q0)
        coords[pp] = an.coordinates(q) if ok else None
    an = Analysis(model, design, pose, drive)
    q, ok = an.solve(drive.value(pose), an.q0)
    if not ok:
        raise CLIError("--perturb: the perturbed design does not assemble at the reference input", 1)
    write_json(outdir / "result.perturbed.json", {
        "outcome": "perturbed", "solved": False,
        "note": "a what-if: the synthesised design changed by --perturb after synthesis; not a synthesis "
                "result (result.json holds the synthesised design)",
        "perturbation": dict(perturb), "design_synthesised": dict(result.design), "design": design,
        "coordinates": coords, "spec": str(Path(spec).resolve()), "method": result.method})
    result.design.update(design)
    return an.coordinates(q)


def _target_line(report, group: str, pp: str, t, coords: dict[str, np.ndarray], vopt, size: float,
                 unit: str, least_squares: bool, note: str = "", detail: str = "",
                 source: str = "MuJoCo") -> dict[str, Any]:
    """One functional target measured on ``coords`` as one check line, in the target's own unit
    (its own tolerance, else the run's default). A least-squares goal's target without a tolerance
    of its own is a compromise: reported (info), not required."""
    e = t.error(coords)
    if t.kind == "angle":
        tol, u = (t.tolerance if t.tolerance is not None else vopt["angle_tol_deg"]), "deg"
    else:
        tol = t.tolerance if t.tolerance is not None else vopt["position_tol_rel"] * size
        u = unit or "length"
    got = ", ".join(f"{v:.6f}" for v in t.measured(coords))
    report.add(group, f"P{pp}: {t.describe()}{note} ({source} {got})", e, tol, u, detail=detail,
               info=least_squares and t.tolerance is None)
    return {"label": t.label, "error": e, "tolerance": tol, "unit": u}


def _precision_poses_on_sweep(model, result, drive, mj, report, vopt, size, who: str = "MuJoCo",
                              solver_coords: list | None = None) -> None:
    """Coordinate drive: the continuous sweep (MuJoCo's, or the solver's) must pass through every
    precision pose, and every functional target of every precision point is measured there, each
    on its own check line. Every precision point's drive value is a sweep station
    (:func:`with_precision_points`); one that is not (outside the range) fails its line."""
    from .targets import precision_targets

    names = [n for n, e in model.entities.items() if not e.vector and e.kind != "fixed"]
    targets = precision_targets(model, result.design, drive)
    least_squares = model.meta.get("solver", {}).get("goal") == "least_squares"
    group = "targets" if who == "MuJoCo" else "solver"
    unit = model.meta.get("units", "")
    rows = []
    for pp in model.precision_points:
        c = result.coordinates[pp]
        v = drive.value(c)
        lo, hi = float(mj["drive"].min()), float(mj["drive"].max())
        k = int(np.argmin(np.abs(mj["drive"] - v)))
        exact = bool(lo - 1e-12 <= v <= hi + 1e-12 and abs(mj["drive"][k] - v) <= 1e-9 * max(1.0, abs(v)))
        if not exact:
            report.add(group, f"P{pp}: on the {who} sweep", math.inf, 0.0,
                       detail=f"drive {v:.6g} is not a station of the sweep [{lo:.6g}, {hi:.6g}]: "
                              "its pose and targets are not checked")
            rows.append({"precision_point": pp, "drive": v, "checked": False})
            continue
        err = max(float(np.linalg.norm(mj["sites"][n][k] - np.pad(c[n], (0, 3 - len(c[n]))))) for n in names)
        row = {"precision_point": pp, "drive": v, "pose_error": err, "checked": True, "targets": []}
        report.add(group, f"P{pp}: {who} sweep passes through the precision pose (max |Δ| / size)",
                   err / size, vopt["position_tol_rel"], "rel", detail=f"drive {v:.6g}")
        sites = {n: mj["sites"][n][k][: model.dim] for n in mj["sites"]}
        for t in targets[pp]:
            src, coords = who, sites
            if t.vector or t.point not in sites:
                if solver_coords is None:
                    continue  # measured on the solver's sweep, where vectors exist
                src, coords = "solver", {n: np.asarray(x, float) for n, x in solver_coords[k].items()}
            note = "" if src == who else " (solver sweep: MuJoCo has no site for a vector)"
            line = _target_line(report, group, pp, t, coords, vopt, size, unit, least_squares, note,
                                detail=f"drive {v:.6g}", source=src)
            row["targets"].append({**line, "source": src})
        rows.append(row)
    report.data[f"precision_points_{who.lower()}"] = rows


def _wheel(model, original, result, drive, meas, values, s_coords, pose, report, vopt, outdir) -> None:
    """Camber / toe / wheel-centre curves: MuJoCo (validate) vs solver, targets, clearances, golden."""
    import validate
    from mjcf_export import export_mjcf, site_name

    from . import plots

    w = model.meta["wheel"]
    side = w.get("side", "left")
    mc = meas.curves()
    ref_centre = np.asarray(pose[w["centre"]], float)
    travel = (values - drive.value(pose)) * 1000.0
    report.data["wheel_mujoco"] = {k: mc[k].tolist() for k in ("camber_deg", "toe_deg", "lateral_mm",
                                                               "longitudinal_mm", "vertical_mm")}
    series = {}
    if len(s_coords) == len(values):
        sc = measure.wheel_curves(s_coords, w["centre"], w["axis_point"], side, ref_centre)
        for q, tol, unit in (("camber_deg", vopt["agreement_tol_deg"], "deg"),
                             ("toe_deg", vopt["agreement_tol_deg"], "deg"),
                             ("lateral_mm", vopt["agreement_tol_mm"], "mm"),
                             ("longitudinal_mm", vopt["agreement_tol_mm"], "mm")):
            report.add("agreement", f"{q}, solver vs MuJoCo", float(np.abs(sc[q] - mc[q]).max()), tol, unit)
        series["synthesised: solver"] = {"travel_mm": travel, **sc}
    series["synthesised: MuJoCo"] = {"travel_mm": travel, **mc}
    # design targets on MuJoCo's curves
    for t in vopt["targets"]["point"]:
        q = t["quantity"]
        at_mm = float(t["travel_mm"])
        val = float(np.interp(at_mm, travel, mc[q]))
        report.add("targets", f"{q} at {at_mm:+.0f} mm travel = {t['value']:g} (MuJoCo {val:.6g})",
                   abs(val - float(t["value"])), float(t["tolerance"]), q.rsplit("_", 1)[-1])
    for t in vopt["targets"]["bound"]:
        q = t["quantity"]
        lo, hi = t.get("travel_mm", [travel.min(), travel.max()])
        sel = (travel >= lo - 1e-9) & (travel <= hi + 1e-9)
        dev = float(np.abs(mc[q][sel] - float(t.get("value", 0.0))).max())
        report.add("targets", f"worst |{q} − {t.get('value', 0.0):g}| over {lo:+.0f}..{hi:+.0f} mm (MuJoCo)",
                   dev, float(t["tolerance"]), q.rsplit("_", 1)[-1])
    # rod clearance along MuJoCo's sweep
    rods = [b["points"] for b in model.meta.get("body", []) if len(b["points"]) == 2]
    if len(rods) > 1 and vopt["min_rod_clearance"] is not None:
        paths = {n: meas.path(site_name(n)) for r in rods for n in r}
        worst, pair = math.inf, None
        for i in range(len(rods)):
            for j in range(i + 1, len(rods)):
                a, b = rods[i], rods[j]
                if set(a) & set(b):
                    continue
                dmin = float(measure.segment_distance(paths[a[0]], paths[a[1]], paths[b[0]], paths[b[1]]).min())
                if dmin < worst:
                    worst, pair = dmin, (a, b)
        need = float(vopt["min_rod_clearance"])
        report.add("targets", f"closest approach of two rods over the sweep ≥ {need * 1000:g} mm "
                   "(MuJoCo; value = shortfall)", max(0.0, need - worst) * 1000, 0.0, "mm",
                   detail=f"{worst * 1000:.2f} mm between rods {pair}")
        report.data["min_rod_clearance_mm"] = worst * 1000
    # the original design, for comparison (solver and MuJoCo)
    try:
        base = original
        ref = reference_pp(base)
        p0 = base.compile()
        pose0 = p0.coordinates(p0.x0)[ref]
        design0 = p0.design_values(p0.x0)
        c0, v0, msg0 = solver_sweep(base, design0, pose0, drive, values)
        if len(c0) == len(values):
            series["original: solver"] = {"travel_mm": travel, **measure.wheel_curves(
                c0, w["centre"], w["axis_point"], side, np.asarray(pose0[w["centre"]], float))}
        xml0 = outdir / "model_original.xml"
        atomic_write_text(xml0, export_mjcf(base, design0, pose0, drive_range=(float(values[0]), float(values[-1]))))
        m0 = validate.sweep(str(xml0), values=values, warn=False)
        series["original: MuJoCo"] = {"travel_mm": travel, **m0.curves()}
        m0.to_csv(outdir / "golden_original.csv", columns=GOLDEN_COLUMNS)
    except Exception as e:  # the original is context, not a check: say why it is missing
        report.notes.append(f"original design not swept: {type(e).__name__}: {e}")
    meas.to_csv(outdir / "golden_synthesised.csv", columns=GOLDEN_COLUMNS)
    plots.suspension_curves(outdir / "suspension_curves.png", f"{model.name}: wheel travel ±100 mm",
                            travel, series, _target_marks(vopt))


GOLDEN_COLUMNS = ["travel_mm", "camber_deg", "toe_deg", "lateral_mm", "longitudinal_mm", "vertical_mm"]


def _target_marks(vopt) -> dict[str, list[tuple[float, float]]]:
    marks: dict[str, list[tuple[float, float]]] = {}
    for t in vopt["targets"]["point"]:
        marks.setdefault(t["quantity"], []).append((float(t["travel_mm"]), float(t["value"])))
    return marks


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


def _defect_text(sb: dict) -> str:
    parts = [f"{', '.join(sb['defects'])} defect"]
    passes = []
    for b in sb["between"]:
        key = "limit_positions_deg" if "limit_positions_deg" in b else "limit_positions"
        if b[key]:
            passes.append(f"P{b['from']}→P{b['to']} passes limit position(s) at "
                          f"{', '.join(f'{v:.4f}' for v in b[key])}")
    parts += passes[:5] + ([f"and {len(passes) - 5} more"] if len(passes) > 5 else [])
    missing = [p["precision_point"] for p in sb["precision_points"] if not p["reached"]]
    if missing:
        ref = sb.get("reference", "1")
        parts.append(f"not on the circuit of P{ref}: {', '.join(missing[:10])}"
                     + (f" and {len(missing) - 10} more" if len(missing) > 10 else ""))
    if "order" in sb["defects"]:
        seq = sb["sequence"]
        parts.append("met in the order " + " → ".join(f"P{p}" for p in seq[:12]) + (" …" if len(seq) > 12 else ""))
    return "; ".join(parts)


def _write_curves(outdir: Path, curves: dict[str, dict[str, np.ndarray]]) -> None:
    for side, c in curves.items():
        if not c:
            continue
        cols, data = [], []
        for k, v in c.items():
            v = np.asarray(v)
            if v.ndim == 1:
                cols.append(k)
                data.append(v)
            else:
                for j, ax in enumerate("xyz"[: v.shape[1]]):
                    cols.append(f"{k}.{ax}")
                    data.append(v[:, j])
        n = min(len(d) for d in data)
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(cols)
        for i in range(n):
            w.writerow([f"{d[i]:.12g}" for d in data])
        atomic_write_text(outdir / f"curves_{side}.csv", buf.getvalue())


def _plots(outdir, model, result, drive, curves, report) -> None:
    from mjcf_export import site_name

    from . import plots

    prescribed = [n for n, e in model.entities.items() if e.kind == "prescribed" and not e.vector]
    fixed = {n: np.pad(np.asarray(e.value, float), (0, 3 - model.dim))
             for n, e in model.entities.items() if e.kind == "fixed" and not e.vector
             and all(not isinstance(v, str) for v in e.value)}
    if drive.kind == "crank" and prescribed:
        p = prescribed[0]
        targets = np.array([result.coordinates[pp][p] for pp in model.precision_points])
        trace = report.data.get("_trace")
        circ = report.data.get("_solver_circuit")
        s_path = measure.xyz(circ, p) if circ else curves["solver"].get(p, np.zeros((0, 3)))
        m_path = trace.sites[site_name(p)] if trace is not None else curves["mujoco"][p]
        plots.coupler_path(outdir / "coupler_path.png", f"{model.name}: coupler point {p} over the whole circuit",
                           s_path, m_path, targets, fixed, _evolution(model, result, drive, p))
    angles = [o for o in model.meta.get("output", []) if o["kind"] == "angle"]
    if drive.kind == "crank" and angles:
        x = curves["mujoco"]["drive"]
        cs = {o["name"]: (curves["solver"].get(o["name"], np.full_like(x, np.nan)), curves["mujoco"][o["name"]])
              for o in angles}
        targets = []
        for pp in model.precision_points:
            c = result.coordinates[pp]
            xin = math.degrees(drive.value(c))
            for o in angles:
                frm, to = o["segment"]
                d = np.subtract(c[to], c[frm])
                xin = x.min() + (xin - x.min()) % 360  # into the swept interval
                targets.append((xin, math.degrees(math.atan2(d[1], d[0])), f"P{pp} {o['name']}"))
        plots.function_curves(outdir / "output_angles.png", f"{model.name}: output vs input", x, cs, targets)


def _evolution(model, result, drive, point) -> list[tuple[str, np.ndarray]]:
    """Coupler path of the mechanism at a few iterations (paper Fig. 9)."""
    from synth.branches import trace_circuit

    problem = model.compile()
    hist = result.history
    picks = sorted({0, len(hist) // 4, len(hist) // 2, len(hist) - 1})
    out = []
    for i in picks:
        x = hist[i]
        design = problem.design_values(x)
        pose = problem.coordinates(x)[model.precision_points[0]]
        # an iterate's design variables need not agree exactly (the paper's start is rounded to
        # two decimals): draw its least-squares assembly, and say so in the label
        an = Analysis(model, design, pose, drive, tol=1e-3)
        th = drive.value(pose)
        q, ok = an.solve(th, an.q0, max_iter=100)
        if not ok:
            out.append((f"iteration {i} (does not assemble)", np.zeros((0, 3))))
            continue
        exact = an.residual_norm(q) <= 1e-12 * an.scale**2
        circ = trace_circuit(an, q, th, _size(pose), max_steps=3000)
        coords = [an.problem.coordinates(qq)["0"] for qq in circ.q]
        out.append((f"iteration {i}" + ("" if exact else " (least-squares assembly)"), measure.xyz(coords, point)))
    return out


#: more precision-point lines than this are summarised on screen (all are in validation.json)
SUMMARY_LINES = 24


def _line(c: Check, w: int) -> str:
    mark = "info" if c.info else ("ok  " if c.ok else "FAIL")
    tol = "residual, no tolerance" if c.info else f"tol {c.tolerance:.3g}"
    return (f"[{mark}] {c.group:<9} {c.name:<{w}}  {c.value:.3g} ({tol} {c.unit})"
            + (f"  — {c.detail}" if c.detail and (not c.ok or c.group in ('targets', 'branches')) else ""))


def _print_table(model, report: RunReport) -> None:
    print(f"\nnatsynth run: {model.name} — checks")
    per_pp = [c for c in report.checks if c.name.startswith("P")]
    long = len(per_pp) > SUMMARY_LINES
    shown = [c for c in report.checks if not (long and c in per_pp and c.ok)]
    w = max(len(c.name) for c in shown) if shown else 10
    for c in shown:
        print("  " + _line(c, w))
    if long:
        for g in dict.fromkeys(c.group for c in per_pp):
            lines = [c for c in per_pp if c.group == g]
            req = [c for c in lines if not c.info]
            worst = max(req, key=lambda c: c.value / c.tolerance if c.tolerance > 0 else math.inf, default=None)
            print(f"  {g}: {len(lines)} precision-point lines — {sum(c.ok for c in req)} of {len(req)} "
                  f"requirements met, {len(lines) - len(req)} residuals reported"
                  + (f"; worst: {worst.name} {worst.value:.3g} (tol {worst.tolerance:.3g} {worst.unit})"
                     if worst else "") + "; every line is in validation.json")
    for k, v in report.data.get("swing", {}).items():
        print(f"  {k}: MuJoCo swing {v['swing_deg']:.6f} deg ({v['min_deg']:.6f} .. {v['max_deg']:.6f})")
    mc = report.data.get("motion_check_solver")
    if mc:
        rl = mc.get("rod_length_ratio", {})
        km = mc.get("knuckle_moves", {})
        print("  rod length / original: " + ", ".join(f"{k} {v:.3f}" for k, v in rl.items()))
        print("  knuckle point moves [mm]: " + ", ".join(f"{k} {1000 * v:.1f}" for k, v in km.items()))
        if "rod_clearance" in mc:
            print(f"  closest rod approach (solver sweep): {1000 * mc['rod_clearance']:.2f} mm "
                  f"({' / '.join(mc.get('rod_clearance_pair') or [])})")
        if "worst_camber_error_deg" in mc:
            print(f"  worst |camber error| over the travel (solver): {mc['worst_camber_error_deg']:.4f} deg")
    if "min_rod_clearance_mm" in report.data:
        print(f"  closest rod approach (MuJoCo sweep): {report.data['min_rod_clearance_mm']:.2f} mm")
    bm = report.data.get("branches_mujoco")
    if bm:
        print(f"  MuJoCo circuit: {bm['message']}; limit positions at "
              f"{', '.join(f'{v:.4f}' for v in bm['limit_positions_deg']) or 'none'} deg; "
              f"precision points met in order: {' → '.join('P' + p for p in bm.get('sequence', []))}")
    print(f"  RESULT: {'PASS' if report.ok else 'FAIL'}")
    for c in report.checks:
        if not c.ok:
            print(f"  failed: {c.group}: {c.name}: {c.value:.6g} > {c.tolerance:.3g} {c.unit} {c.detail}")


# -- CLI registration ------------------------------------------------------------------------------
def cmd_run(args) -> int:
    from synth.spec_options import MAX_STEPS

    from .commands import parse_assignments

    perturb = parse_assignments(args.perturb, "--perturb")
    for k, v in perturb.items():
        if not math.isfinite(v):
            raise CLIError(f"--perturb {k}={v}: the change must be a finite number")
    if args.steps and not 2 <= args.steps <= MAX_STEPS:
        raise CLIError(f"--steps {args.steps}: expected a whole number from 2 to {MAX_STEPS} (0: the default)")
    return run(args.spec, args.out, method=args.method, steps=args.steps, perturb=perturb)


def register(sub) -> None:
    r = sub.add_parser("run", help="synthesize, export, sweep in MuJoCo, compare, report")
    r.add_argument("spec")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--method", choices=["gn", "lm", "trf", "motion"])
    r.add_argument("--steps", type=int, default=0, help="sweep points (default 361 crank / 201)")
    r.add_argument("--perturb", nargs="+", metavar="NAME=DELTA",
                   help="change design variables after synthesis (a what-if that the checks must catch)")
    r.set_defaults(func=cmd_run)
