"""``natsynth analyze HARDPOINTS --travel LO HI --steps N [--rack LO HI] --out DIR`` (mm).

Hardpoint file → natural-coordinate model (synth.suspension.hardpoints) → solver sweep and every metric
(synth.suspension.metrics) → MJCF (mjcf_export) → MuJoCo sweep measured on MuJoCo's own sites
(validate.metrics) → agreement per column. Writes, as one output set (natsynth.outputset):
curves_solver.csv, curves_mujoco.csv, model.xml, agreement.json, curves.png.
Exit 0: both sweeps complete and agree on every column within --tol; 1: a verdict failed (or the
MuJoCo part could not be run: said so); 2: bad input (one line: file, field, what is wrong) or a
travel the suspension cannot reach (at which travel and why).
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from natsynth.corner_checks import check_assembles, corner_spec, hardpoint_sanity
from natsynth.errors import CLIError

MAX_STEPS = 10_001
#: the sweep ranges a command line may ask for: far beyond any road vehicle's corner (rack travel
#: of ~100 mm, body roll of a few degrees), far below what turns the stations into overflow; wheel
#: travel as a tune target's (synth.suspension.schema.MAX_TRAVEL_MM, 1000 mm)
MAX_RACK_MM = 500.0
MAX_ROLL_DEG = 45.0


def check_ranges(travel_mm: tuple[float, float], steps: int, tol: float,
                 rack_mm: tuple[float, float] | None, roll_deg: tuple[float, float] | None) -> None:
    """One line (CLIError, exit 2) for a sweep range or tolerance no sweep can use: NaN, infinite,
    reversed, empty, or beyond the MAX_* limits above."""
    import math

    from natsynth.synth.suspension.schema import MAX_TRAVEL_MM

    lo, hi = travel_mm
    if not (math.isfinite(lo) and math.isfinite(hi) and -MAX_TRAVEL_MM <= lo < 0 < hi <= MAX_TRAVEL_MM):
        raise CLIError(f"--travel: expected -{MAX_TRAVEL_MM:g} <= LO < 0 < HI <= {MAX_TRAVEL_MM:g} "
                       f"(mm from design), got {lo} {hi}")
    if not (2 <= steps <= MAX_STEPS):
        raise CLIError(f"--steps: expected 2 .. {MAX_STEPS}, got {steps}")
    if not (math.isfinite(tol) and tol > 0):
        raise CLIError(f"--tol: expected a finite tolerance > 0 (deg and mm), got {tol}")
    for option, rng, cap, unit in (("--rack", rack_mm, MAX_RACK_MM, "mm along y"),
                                   ("--roll", roll_deg, MAX_ROLL_DEG, "deg")):
        if rng is not None and not (all(math.isfinite(v) for v in rng)
                                    and -cap <= rng[0] < rng[1] <= cap):
            raise CLIError(f"{option}: expected -{cap:g} <= LO < HI <= {cap:g} ({unit}), got {rng[0]} {rng[1]}")


def _write_csv(path: Path, cols: dict, prov: dict, about: str) -> None:
    """natsynth's one CSV writer (header row first; ``prov`` in the sidecar ``path.json``)."""
    import numpy as np

    from natsynth.validate.tables import write_table

    write_table(path, {k: np.asarray(v, float) for k, v in cols.items()}, provenance=prov, about=about)


IC_NOTE = ("instant-centre columns (fvic_*, svic_*, fvsa_length_mm, svsa_length_mm; the roll centre, d its "
           "height above the ground point) are compared at a 1 m "
           "lever: the difference divided "
           "by max(1, d/1 m)^2, d = the centre's distance from the wheel centre in that view (an IC d away "
           "moves by d^2 x the angular-velocity difference; a near-parallel arm pair puts it km away); "
           "they and the *_deg_per_m gradients are central differences over the difference stations, so "
           "each is compared as that times half the stations' span / 1 m: the position or angle difference "
           "that would produce it (two values within tol, differenced over a span s, are within 2 tol / s)")
IC_COLS = {"fvic_y_mm": ("fvic_y_mm", "fvic_z_mm", "wheel_centre_y_mm"),
           "fvic_z_mm": ("fvic_y_mm", "fvic_z_mm", "wheel_centre_y_mm"),
           "svic_x_mm": ("svic_x_mm", "svic_z_mm", "wheel_centre_x_mm"),
           "svic_z_mm": ("svic_x_mm", "svic_z_mm", "wheel_centre_x_mm"),
           # a swing arm's length is the instant centre's distance from the contact point: the same lever
           "fvsa_length_mm": ("fvic_y_mm", "fvic_z_mm", "wheel_centre_y_mm"),
           "svsa_length_mm": ("svic_x_mm", "svic_z_mm", "wheel_centre_x_mm")}


def agreement(sol: dict, mj: dict, half_span_m=None) -> dict[str, float]:
    """Largest solver - MuJoCo difference per column (deg, mm; instant centres and gradients: see
    IC_NOTE). ``half_span_m``: half the difference stations' span per station, (dm + dp) / 2 in m
    (None: the differences themselves)."""
    import numpy as np

    out = {}
    for c in sol:
        d = np.abs(np.asarray(mj[c]) - np.asarray(sol[c]))
        if c in IC_COLS:
            a, b, w = IC_COLS[c]
            lever = np.hypot(np.asarray(sol[a]) - np.asarray(sol[w]),
                             np.asarray(sol[b]) - np.asarray(sol["wheel_centre_z_mm"]))
            d = d / np.maximum(1.0, lever / 1000.0) ** 2
        elif c == "roll_centre_z_mm":  # on the centreline: its distance from the ground point (the axle's lever)
            d = d / np.maximum(1.0, np.abs(np.asarray(sol[c])) / 1000.0) ** 2
        out[c] = float(np.max(by_span(c, d, half_span_m)))
    return out


def by_span(column: str, d, half_span_m):
    """``d`` of a velocity column (an instant or roll centre after its lever, a ``*_deg_per_m`` gradient) times
    half its difference span / 1 m: the difference in the positions and angles that would produce it.
    Without it a centre 2.15 m from the wheel centre read MuJoCo's ~2e-12 rad settling noise as
    1.2e-6 mm and failed a 1e-6 tolerance on one machine and not on another (macpherson_camber_gain's
    tune). Other columns: ``d`` as it is."""
    base = column.removeprefix("left_").removeprefix("right_")  # an axle's corner columns
    if half_span_m is None or not (base in IC_COLS or base.endswith("_deg_per_m") or base.startswith("roll_centre_")):
        return d
    return d * half_span_m


@dataclass
class _Run:
    """What every step of one analysis reads: the input, its hardpoints and model, the stations."""

    path: str
    h: object
    model: object
    steps: int
    tol: float
    travel_mm: tuple[float, float]
    travel: object                      # the stations, m from design
    prov: dict
    report: dict


def _load(path: str, mirror: bool, jitter):
    """The hardpoints (mirrored, jittered) and their model; one line when they do not assemble or
    are not rigid with the travel held."""
    from natsynth.synth.core.errors import SpecError
    from natsynth.synth.suspension.hardpoints import build_model, load_hardpoints

    try:
        h = load_hardpoints(path)
    except SpecError as e:
        raise CLIError(str(e)) from None
    if mirror:
        h = h.mirrored()
    if jitter is not None:
        from .jitter import jitter_hardpoints

        h = jitter_hardpoints(h, jitter)
    model = build_model(h)
    check_assembles(h, model)
    hardpoint_sanity(h, model)
    return h, model


def _report_head(path: str, h, steps: int, travel_mm: tuple[float, float], tol: float, one_sided: bool,
                 jitter) -> dict:
    """agreement.json's first keys (the one-sided note printed), its provenance last."""
    from natsynth.synth.suspension.metrics import DELTA

    from .provenance import provenance

    report = {"file": path, "architecture": h.architecture, "side": h.side, "steps": steps,
              "travel_mm": list(travel_mm), "tolerance": tol}
    if one_sided:
        report["differences"] = (f"one-sided at the ends of the travel: the +-{DELTA * 1000:g} mm difference "
                                 f"stations beyond it are past a limit position")
        print(f"note: {report['differences']} (velocity columns at the ends: first order)")
    if jitter is not None:  # a jittered analysis says so
        report["jitter"] = jitter.record()
    report["provenance"] = provenance(path)
    return report


def _steer_xml(folder: Path, r: _Run, design: dict) -> Path | None:
    """model_steer.xml when the layout has no steering axis: the steering screw axis is then the
    same corner driven by the held point's height (rack moved in MuJoCo)."""
    from natsynth.synth.suspension.hardpoints import STEER_HELD, build_model, design_pose
    from natsynth.synth.suspension.metrics import layout_of

    from .export_pose import export_assembled

    if layout_of(r.h).steer_axis is not None:
        return None
    lo, hi = r.travel_mm
    sm = build_model(r.h, drive_point=STEER_HELD[r.h.architecture])
    zh = float(r.h.points[STEER_HELD[r.h.architecture]][2])
    xml = folder / "model_steer.xml"
    xml.write_text(export_assembled(sm, design, design_pose(sm),
                                    drive_range=(zh + 2 * lo * 1e-3, zh + 2 * hi * 1e-3), provenance=r.prov))
    return xml


def _mujoco(folder: Path, r: _Run, sol: dict, design: dict, pose, offsets) -> tuple[dict | None, int]:
    """Export, MuJoCo sweep and agreement into ``r.report``: (MuJoCo's curves or None, exit code)."""
    import numpy as np

    from natsynth.mjcf_export import ExportError
    from natsynth.synth.suspension.hardpoints import CENTRE

    from .export_pose import export_assembled
    from .progress import Stage

    lo, hi = r.travel_mm
    z0 = float(r.h.points[CENTRE][2])
    try:
        xml_text = export_assembled(r.model, design, pose, drive_range=(z0 + lo * 1e-3, z0 + hi * 1e-3),
                                    provenance=r.prov)
    except ExportError as e:
        r.report["mujoco"] = f"NOT RUN: the exporter refuses this model ({e.reason})"
        return None, 1
    xml = folder / "model.xml"
    xml.write_text(xml_text)
    from natsynth.validate.metrics import mujoco_curves

    steer_xml = _steer_xml(folder, r, design)
    with Stage(f"analyze: MuJoCo sweep ({r.steps} stations)"):
        mj, problems = mujoco_curves(str(xml), corner_spec(r.h), z0, r.travel,
                                     steer_xml=str(steer_xml) if steer_xml else None, offsets=offsets)
    _write_csv(folder / "curves_mujoco.csv", mj, r.prov, f"natsynth analyze of {r.h.name}: curves mujoco")
    raw = {c: float(np.max(np.abs(np.asarray(mj[c]) - np.asarray(sol[c])))) for c in sol}
    diff = agreement(sol, mj, (offsets[0] + offsets[1]) / 2)
    worst = {c: d for c, d in diff.items() if not d <= r.tol}
    r.report.update({"agreement_max_abs": raw, "agreement_compared": diff, "agreement_note": IC_NOTE,
                     "mujoco_problems": problems, "agree": not worst and not problems, "mujoco": "ran"})
    return mj, 1 if worst or problems else 0


def _steer(folder: Path, r: _Run, rack_mm: tuple[float, float], on_mujoco: bool) -> tuple[int, Any]:
    """``--rack``: the solver's steer sweep, and MuJoCo's beside it when the model exported
    (``r.report``'s steer keys); (1 when they differ or MuJoCo had problems, else 0; the grid's
    steer row)."""
    import numpy as np

    from natsynth.synth.suspension.hardpoints import CENTRE
    from natsynth.synth.suspension.metrics import TravelNotReached, steer_curves

    rk = np.linspace(rack_mm[0], rack_mm[1], r.steps) * 1e-3
    try:
        st = steer_curves(r.h, rk)
    except TravelNotReached as e:
        raise CLIError(f"{r.path}: --rack: {e}") from None
    _write_csv(folder / "steer_solver.csv", st, r.prov, f"natsynth analyze of {r.h.name}: steer solver")
    from .plots_suspension import steer_sweep

    if not on_mujoco:
        return 0, steer_sweep(st, None)
    from natsynth.validate.metrics import mujoco_steer_curves

    z0 = float(r.h.points[CENTRE][2])
    smj, sp = mujoco_steer_curves(str(folder / "model.xml"), corner_spec(r.h), z0, rk)
    _write_csv(folder / "steer_mujoco.csv", smj, r.prov, f"natsynth analyze of {r.h.name}: steer mujoco")
    sd = {c: float(np.max(np.abs(smj[c] - st[c]))) for c in st}
    r.report["steer_agreement_max_abs"] = sd
    code = 0
    if sp or any(not d <= r.tol for d in sd.values()):
        code = 1
        r.report["steer_problems"] = sp
    print(f"steer sweep ({r.steps} rack stations, {rack_mm[0]:g}..{rack_mm[1]:g} mm): steer "
          f"{st['steer_deg'][0]:.4g}..{st['steer_deg'][-1]:.4g} deg; solver vs MuJoCo largest difference "
          f"{max(sd.values()):.3g} (deg, mm)")
    return code, steer_sweep(st, smj)


def _roll(folder: Path, r: _Run, roll_deg: tuple[float, float]) -> Any:
    """``--roll``: the solver's axle roll sweep (this corner and its mirror image); the grid's
    roll row."""
    import numpy as np

    from natsynth.synth.suspension.metrics import TravelNotReached, roll_curves

    try:
        rl = roll_curves(r.h, np.linspace(roll_deg[0], roll_deg[1], r.steps))
    except TravelNotReached as e:
        raise CLIError(f"{r.path}: --roll: {e}") from None
    _write_csv(folder / "roll_solver.csv", rl, r.prov, f"natsynth analyze of {r.h.name}: roll solver")
    r.report["roll"] = ("solver only (axle = this corner + its mirror image); the two-wheel MJCF and its "
                        "MuJoCo roll sweep: natsynth axle")
    print(f"roll sweep ({r.steps} stations, {roll_deg[0]:g}..{roll_deg[1]:g} deg, solver): roll centre "
          f"z {rl['roll_centre_z_mm'].min():.4g}..{rl['roll_centre_z_mm'].max():.4g} mm, "
          f"y {rl['roll_centre_y_mm'].min():.4g}..{rl['roll_centre_y_mm'].max():.4g} mm")
    from .plots_suspension import roll_sweep

    return roll_sweep(rl)


def _summary(out: str, r: _Run, sol: dict, mj: dict | None) -> None:
    """The closing lines: the agreement verdict (or why MuJoCo did not run) and what was written."""
    report, steps, tol = r.report, r.steps, r.tol
    if mj is None:
        print(f"solver: {steps} stations, every metric written; MuJoCo: {report['mujoco']}")
    else:
        bad = [f"{c} {d:.3g}" for c, d in report["agreement_compared"].items() if not d <= tol]
        print(f"solver vs MuJoCo on {len(sol)} columns x {steps} stations: "
              + ("AGREE within " + f"{tol:g} (deg, mm)" if not bad else "DIFFER: " + ", ".join(bad))
              + (f"; MuJoCo: {report['mujoco_problems']}" if report.get("mujoco_problems") else ""))
    print(f"wrote {Path(out)}/ (curves_solver.csv" + (", curves_mujoco.csv, model.xml" if mj is not None else "")
          + ", curves.png, agreement.json, report.html)")


def analyze(path: str, travel_mm: tuple[float, float], steps: int, out: str, tol: float = 1e-6,
            mirror: bool = False, rack_mm: tuple[float, float] | None = None,
            roll_deg: tuple[float, float] | None = None, jitter=None, into: Path | None = None) -> int:
    """``jitter`` (a natsynth.jitter.Jitter, development hook): the hardpoints — this command's
    design — jittered before the model is built, so both sweeps and the export see them.
    ``into``: write into this folder of a caller's output set (``tune``) instead of opening one
    at ``out`` (which then only names it in the messages)."""
    import numpy as np

    from natsynth.synth.suspension.hardpoints import design_pose
    from natsynth.synth.suspension.metrics import DELTA, TravelNotReached, difference_offsets, reachable_curves

    from .outputset import OutputSet, check_out
    from .progress import Stage

    check_ranges(travel_mm, steps, tol, rack_mm, roll_deg)
    lo, hi = travel_mm
    if into is None:
        check_out(out, inputs=[path])
    h, model = _load(path, mirror, jitter)
    travel = np.linspace(lo, hi, steps) * 1e-3
    try:
        with Stage(f"analyze: solver sweep ({steps} stations)"):
            sol, one_sided = reachable_curves(h, travel)
    except TravelNotReached as e:
        raise CLIError(f"{path}: --travel: {e}") from None
    offsets = difference_offsets(travel, DELTA, inside=one_sided)
    pose = design_pose(model)
    design = {k: v.value for k, v in model.design.items()}
    report = _report_head(path, h, steps, (lo, hi), tol, one_sided, jitter)
    r = _Run(path, h, model, steps, tol, (lo, hi), travel, report["provenance"], report)
    if into is not None:
        into.mkdir(parents=True, exist_ok=True)
    with (OutputSet(out, info={"hardpoints": path, "command": "analyze"}) if into is None
          else contextlib.nullcontext(SimpleNamespace(path=into))) as s:
        _write_csv(s.path / "curves_solver.csv", sol, r.prov, f"natsynth analyze of {h.name}: curves solver")
        mj, code = _mujoco(s.path, r, sol, design, pose, offsets)
        sweeps = []
        if rack_mm is not None:
            steer_code, steer = _steer(s.path, r, rack_mm, mj is not None)
            code = max(code, steer_code)
            sweeps.append(steer)
        if roll_deg is not None:
            sweeps.append(_roll(s.path, r, roll_deg))
        from .plots_suspension import plot_curves

        plot_curves(sol, mj, s.path / "curves.png", f"{h.name} ({h.architecture}, {h.side})", sweeps)
        (s.path / "agreement.json").write_text(json.dumps(report, indent=2) + "\n")
        from .report_html import write_analysis

        write_analysis(s.path, h.name, report)
    _summary(out, r, sol, mj)
    return code


def cmd_analyze(args) -> int:
    from .jitter import parse

    return analyze(args.hardpoints, (args.travel[0], args.travel[1]), args.steps, args.out, args.tol,
                   args.mirror, tuple(args.rack) if args.rack else None, tuple(args.roll) if args.roll else None,
                   jitter=parse(args.jitter))


def register(sub) -> None:
    from .jitter import add_jitter_option

    a = sub.add_parser("analyze", help="suspension hardpoints: every kinematic metric vs travel, solver and MuJoCo")
    a.add_argument("hardpoints", help="hardpoint table (.toml, .yaml/.yml or .csv; ISO 8855; docs/hardpoints.md)")
    a.add_argument("--travel", nargs=2, type=float, required=True, metavar=("LO", "HI"), help="wheel travel, mm")
    a.add_argument("--steps", type=int, required=True, help="stations over the travel (2 .. 10,001)")
    a.add_argument("--rack", nargs=2, type=float, metavar=("LO", "HI"),
                   help="also a rack-travel (steer) sweep at design travel, mm along y")
    a.add_argument("--roll", nargs=2, type=float, metavar=("LO", "HI"),
                   help="also an axle roll sweep (this corner and its mirror), deg; solver side")
    a.add_argument("--out", required=True, help="output folder (one complete set: curves, model, report)")
    a.add_argument("--tol", type=float, default=1e-6, help="agreement tolerance, deg and mm")
    a.add_argument("--mirror", action="store_true", help="analyse the mirrored (other-side) corner")
    add_jitter_option(a)
    a.set_defaults(func=cmd_analyze)
