"""synthesize → export → MuJoCo sweep → compare: the ``natsynth run`` job.

This module only composes: the sweeps (``natsynth.sweeps``), the checks (``natsynth.checks``, one
small unit each, all with the interface ``check(ctx)``), the report (``natsynth.report``) and the
artefacts (``natsynth.figures``, ``natsynth.wheel_outputs``). Everything MuJoCo measures comes from
``validate`` (which never imports ``synth``); the solver's own reference curves come from
``synth.analysis.kinematics``.
"""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

from natsynth.cli_synthesize import print_summary
from natsynth.errors import CLIError
from natsynth.output_files import atomic_write_text, write_json
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.analysis.mobility import mobility
from natsynth.synth.core.problem import Problem
from natsynth.synth.spec.load import validate_options
from natsynth.synth.spec.units import result_to_spec_units
from natsynth.synth.synthesis import load_spec, synthesize

from . import figures, wheel_outputs
from . import perturb as what_if
from .checks import CHECKS
from .checks.circuit import prepare as solver_branches
from .context import RunContext
from .jitter import Jitter, add_jitter_option, jitter_design, jitter_poses, jitter_starts
from .jitter import parse as parse_jitter
from .progress import Stage
from .provenance import provenance
from .sweeps import mujoco_sweep, reference_pp, size_of, solver_sweep, sweep_values, with_precision_points

__all__ = ["register", "run", "with_precision_points"]


def run(spec: str, out: str, method: str | None = None, steps: int = 0,
        perturb: dict[str, float] | None = None, jitter: Jitter | None = None, hold: bool = False,
        figure_worker: bool = False) -> int:
    """The ``natsynth run`` job. ``jitter`` (natsynth.jitter, a development hook): every start and
    the solved design perturbed by a tiny relative amount, to prove no verdict hangs on the last bits.
    ``hold`` (``natsynth check``): every design variable held at its value, so the "synthesis" only
    assembles each precision point from its start and the run verifies the design as given.
    ``figure_worker``: the figures drawn in a forked process (natsynth.plots_worker) while the
    synthesis, the sweeps and the checks run; it is ended here whatever happens."""
    workers: list = [] if figure_worker else None
    try:
        return _run(spec, out, method, steps, perturb, jitter, hold, workers)
    finally:
        for w in workers or []:
            w.stop()


def _run(spec: str, out: str, method: str | None, steps: int, perturb: dict[str, float] | None,
         jitter: Jitter | None, hold: bool, workers: list | None) -> int:
    from .outputset import OutputSet, check_out

    if workers is not None:  # forked first, before any thread: it imports matplotlib while we load and synthesise
        from .plots_worker import FigureWorker, take_early

        # natsynth.cli's, forked at start-up, if any
        workers.append(take_early() or FigureWorker())
    # an unusable --out fails now, not after a minute of synthesis and sweeps
    outdir = check_out(out, inputs=[spec])
    model = load_spec(spec)
    if hold:
        hold_design(model)
    unknown = sorted(set(perturb or {}) - set(model.design))
    if unknown:  # before the synthesis, not after it
        raise CLIError(f"--perturb: unknown design variable(s) {', '.join(unknown)}; known: {', '.join(model.design)}")
    original = model.copy()  # the baseline design and its poses, before any solver touched them
    if jitter is not None:
        model = jitter_starts(model, jitter)
    with Stage(f"synthesis ({len(model.precision_points)} precision points)"):
        result = synthesize(model, method=method)
    print_summary(model, result, out=sys.stdout)  # the current stdout (the default is bound at import)
    motion = None
    if result.strategy is not None:  # the motion strategy: its working model and motion check
        model, motion = result.strategy.model, result.strategy.motion
    # a plain-data copy: a --perturb what-if changes result.design later, never what result.json says
    # design and coordinates in the spec's length unit, with "units" saying so (synth.spec.units)
    res_d = result_to_spec_units(original, copy.deepcopy(result.to_dict()))
    res_d["spec"] = str(Path(spec).resolve())
    # a held design that assembles is verified in MuJoCo even when it misses a target's tolerance:
    # the checks then say by how much, in the target's unit (a synthesis would stop here); the held
    # design must close every joint at every precision point (a least-squares compromise that
    # leaves one open is no configuration of it); then MuJoCo measures the rest
    stop = not (result.assessment.hard_ok if hold else result.accepted)
    if not stop:
        # MuJoCo, which the run sweeps in, loaded before the provenance: its version is then the
        # loaded module's, and the metadata reader it imports itself (importlib.metadata, for its
        # plugins' entry points) reads the other two here in ~10 ms; the figure worker spent
        # 55-70 ms of CPU importing that reader and reading all three before its warm-up, the
        # longer of the run's two paths (measured at load 2-4)
        import natsynth.validate  # noqa: F401
    res_d["provenance"] = provenance(spec)
    res_d["command"] = "check" if hold else "run"
    res_d["held"] = [n for n, v in original.design.items() if v.fixed]   # check: every one
    if jitter is not None:  # a jittered run says so in every file that could be mistaken for a real one
        res_d["jitter"] = jitter.record()
    if hold:
        if stop:
            print(f"natsynth check: {unassembled(model, result)}")
        elif not result.accepted:
            print("natsynth check: the design assembles at every precision point; MuJoCo measures each target")
    if stop:
        # a new set too (so a kill cannot leave a mix), holding the previous set's files: the
        # earlier good result.json stays beside this run's result.failed.json
        with OutputSet(outdir, carry_previous=True,
                       info={"spec": res_d["spec"], "verdict": "synthesis did not converge"}) as s:
            write_json(s.path / "result.failed.json", res_d)
        what = "check: RESULT: FAIL (the held design does not assemble)" if hold else \
            "run: synthesis did not converge"
        print(f"natsynth {what}; wrote {outdir / 'result.failed.json'}, nothing else (an earlier result.json is kept)")
        return 1
    # everything is written into a staging folder that becomes the set --out shows in one swap at
    # the end (natsynth.outputset): a run that fails or is killed half-way changes nothing
    with OutputSet(outdir, info={"spec": res_d["spec"]}) as s:
        try:
            code = _verify(spec, model, original, result, res_d, motion, s.path, steps, perturb, jitter,
                           workers[0] if workers else None)
        finally:  # a worker still drawing is killed before a failed set's staging folder goes
            for w in workers or []:
                w.stop()
        s.info["verdict"] = "PASS" if code == 0 else "FAIL"
    return code


def hold_design(model) -> None:
    """Hold every design variable at its spec value and say so (``natsynth check``)."""
    free = [n for n, v in model.design.items() if not v.fixed]
    for n in free:
        model.design[n].fixed = True
    # a held design meets its functional rows (targets) only if it is exact: fitted, not forced,
    # so the joints close exactly and the checks below measure how far each target is missed
    model.meta["solver"] = {**model.meta.get("solver", {}), "goal": "least_squares"}
    print(f"natsynth check: the design as given ({len(model.design)} design variables held"
          + (f", {len(free)} of them free in the spec: {', '.join(free)}" if free else "")
          + "); each precision point assembled from its start")


def unassembled(model, result) -> str:
    """Which precision points a held design does not assemble at, from their starts, with each
    one's worst hard row (relative to the mechanism's size, to that row's length power): the rule
    of the verdict itself (synth.solvers.outcome.hard_rows_off)."""
    from natsynth.synth.solvers.outcome import hard_rows_off

    worst = hard_rows_off(Problem.from_model(model), result.x, result.assessment.tol)
    if not worst:
        return "the design does not assemble from the given starts"
    pts = ", ".join(f"{row} ({label} off by {r:.3g} of the size)" for row, (r, label) in worst.items())
    return (f"the design does not assemble at precision point(s) {pts} from the given starts: give each a "
            f"start near its configuration (initial = {{ \"<pp>\" = [...] }}), or the design cannot reach it")


def _verify(spec, model, original, result, res_d, motion, outdir: Path, steps: int,
            perturb: dict[str, float] | None, jitter: Jitter | None = None, worker=None) -> int:
    """Export, sweep in MuJoCo and the solver, check, write the files into ``outdir``; the figures
    in ``worker`` (natsynth.plots_worker) if given, waited for before report.html embeds them."""
    from .export_pose import export_assembled

    if "drive" not in model.meta:
        raise CLIError(f"{spec}: drive: missing: a run sweeps the declared input")
    pose = result.coordinates[reference_pp(model)]
    ctx = RunContext(spec=spec, model=model, original=original, result=result, outdir=outdir,
                     drive=Drive.from_meta(model.meta["drive"]), pose=pose, size=size_of(pose),
                     vopt=validate_options(model), motion=motion, provenance=res_d["provenance"],
                     figures=worker)
    if perturb:
        ctx.pose = what_if.apply(model, result, ctx.drive, pose, perturb, ctx.report, outdir, spec)
    if jitter is not None:
        ctx.pose = _jitter_design(ctx, jitter, None if perturb else reference_pp(model))
    if perturb or jitter is not None:
        ctx.design_label = "perturbed" if perturb else "jittered"
        if motion is not None:
            ctx.motion = _motion_of_changed(model, original, result)
    # with the drive held the analysis model must be rigid: a missing constraint would make every
    # sweep below wander in its free directions (bogus limits, a false circuit defect)
    with Stage("mobility and branch analysis"):
        mob = mobility(Analysis(model, result.design, ctx.pose, ctx.drive),
                       [result.coordinates[p] for p in model.precision_points])
        if mob.dof:
            raise CLIError(f"{spec}: constraint: {mob.message}", 2)
        solver_branches(ctx)  # a crank's limits set the sweep range

    # export, then both sweeps through the same drive values
    ctx.values = sweep_values(model, ctx.drive, result, ctx.branches, steps or ctx.vopt["steps"])
    xml_text = export_assembled(model, result.design, ctx.pose,
                                drive_range=(float(ctx.values[0]), float(ctx.values[-1])),
                                provenance=ctx.provenance, design_note=_what_if_note(perturb, jitter))
    write_json(outdir / "result.json", res_d)
    ctx.xml = outdir / "model.xml"
    atomic_write_text(ctx.xml, xml_text)
    ctx.points = [n for n, e in model.entities.items() if not e.vector]
    with Stage(f"MuJoCo and solver sweeps ({len(ctx.values)} stations)"):
        ctx.mj = mujoco_sweep(ctx.xml, ctx.values, ctx.points)
        ctx.s_coords, ctx.s_vals, ctx.s_msg = solver_sweep(model, result.design, ctx.pose, ctx.drive, ctx.values)
    figures.collect_curves(ctx)
    # a wheel's figure needs the sweeps only (and the original design's, made now): with a worker it
    # is drawn while the checks run and the files are written
    compared = wheel_outputs.compare(ctx)
    # the keyframes once a wheel's figure is asked for (the worker draws it meanwhile): no sweep reads
    # them, and model.xml holds them before any check reads it; a what-if design does not pass
    # through the synthesised poses
    if ctx.design_label == "synthesised":
        atomic_write_text(ctx.xml, precision_keyframes(xml_text, model, result, ctx.report))
    crank = ctx.drive.rotary
    ctx.report.data["mujoco_sweep"] = {"points": int(len(ctx.mj["drive"])),
                                       "range": [float(ctx.values[0]), float(ctx.values[-1])],
                                       "unit": "rad" if crank else ctx.unit}

    with Stage("checks", total=len(CHECKS), unit="checks") as st:
        for check in CHECKS:
            check(ctx)
            st.advance()

    with Stage("files and figures"):
        wheel_outputs.write(ctx, compared)
        figures.write_curves(ctx)
        _plots(ctx)
    ctx.report.write(outdir / "validation.json", ctx.provenance)
    if worker is not None:
        with Stage("figures (drawn in a worker process)"):
            worker.finish()
    from . import report_html

    checked = None
    if ctx.design_label != "synthesised":  # the design every check judged, beside result.json's
        checked = result_to_spec_units(original, {"design": dict(result.design)})["design"]
    report_html.write_run(outdir, model.name, ctx.report.to_dict(ctx.provenance), res_d,
                          res_d["command"], checked)
    ctx.report.print_table(model.name, res_d["command"])
    return 0 if ctx.report.ok else 1


def precision_keyframes(xml_text: str, model, result, report) -> str:
    """The MJCF with one keyframe per precision point (``P<name>``: every site on its solved
    configuration, fitted by validate.keyframes in MuJoCo), or unchanged with a note why not."""
    from natsynth.mjcf_export import site_name
    from natsynth.validate.keyframes import fit_keyframes, with_keyframes
    from natsynth.validate.model import ModelError

    targets = {f"P{pp}": {site_name(n): c for n, c in result.coordinates[pp].items()
                          if n in model.entities and not model.entities[n].vector}
               for pp in model.precision_points}
    try:
        keys = fit_keyframes(xml_text, targets)
    except ModelError as e:
        report.notes.append(f"no precision-point keyframes in model.xml: {e}")
        return xml_text
    report.data["keyframes"] = {k: err for k, _, err in keys}
    return with_keyframes(xml_text, [(k, q) for k, q, _ in keys])


def _what_if_note(perturb: dict[str, float] | None, jitter: Jitter | None) -> str | None:
    """model.xml's ``natsynth:design_note`` of a run whose design changed after synthesis (the
    options as typed, in the spec's units), else None."""
    said = [f"--perturb {k}={v:+g}" for k, v in (perturb or {}).items()]
    if jitter is not None:
        said.append(f"--jitter {jitter.relative:g}:{jitter.seed}")
    return f"not the synthesised design (result.json): {' '.join(said)} after synthesis" if said else None


def _motion_of_changed(model, original, result):
    """The motion check of the design this run verifies, once --perturb or --jitter changed it
    after synthesis (``result.design`` changed in place): the synthesis checked the synthesised
    design, and its line and figures must not stand for another one. The same check as the
    motion strategy's, against the synthesised (or jittered) precision poses and the model as
    loaded."""
    from natsynth.synth.synthesis import motion_check

    return motion_check(model, result, baseline=original)  # its step: the spec's [analysis] sweep_step


def _jitter_design(ctx: RunContext, j: Jitter, ref: str | None) -> dict[str, list[float]]:
    """The solved design and precision poses jittered before export (natsynth.jitter): every sweep,
    the export and every check see them; the reference pose (``ref``'s jittered one, or the
    --perturb re-assembly when ``ref`` is None) is re-assembled on the jittered design."""
    ctx.result.design.update(jitter_design(ctx.model, ctx.result.design, j))
    ctx.result.coordinates = jitter_poses(ctx.model, ctx.result.coordinates, j)
    if ref is not None:
        ctx.pose = ctx.result.coordinates[ref]
    ctx.report.notes.append(f"jitter: every start and the solved design x (1 + {j.relative:g} N(0,1)), seed {j.seed}")
    an = Analysis(ctx.model, ctx.result.design, ctx.pose, ctx.drive)
    # Newton may stop short of its 1e-12 tolerance: a design with redundant rows (a rigid coupler
    # over-specified by its design variables) is no longer exactly consistent once jittered. The
    # least-squares pose is kept and its residual noted; the checks downstream judge the design.
    q, ok, resid = an._solve(ctx.drive.value(ctx.pose), an.q0)
    if not ok:
        ctx.report.notes.append(f"jitter: the jittered design assembles to |Φ| {resid:.2g} at the reference input")
    return an.coordinates(q)


def _plots(ctx: RunContext) -> None:
    """The figures (a name of its own: tests replace it to time a run without matplotlib): the
    matplotlib ones asked for (in the worker, if there is one), then ``motion.gif`` drawn here.
    Pillow alone draws the GIF (no matplotlib: cheap to import here), and a worker is busy with
    the matplotlib figures the whole time this process goes on, so it is drawn while this
    process would otherwise wait for them (measured: benchmarks/main_job.py --trace)."""
    figures.draw(ctx)
    figures.animate(ctx)


def cmd_run(args) -> int:
    from natsynth.synth.spec.options import MAX_STEPS

    from .commands import parse_assignments

    perturb = parse_assignments(args.perturb, "--perturb")
    for k, v in perturb.items():
        if not math.isfinite(v):
            raise CLIError(f"--perturb {k}={v}: the change must be a finite number")
    if args.steps and not 2 <= args.steps <= MAX_STEPS:
        raise CLIError(f"--steps {args.steps}: expected a whole number from 2 to {MAX_STEPS} (0: the default)")
    from .plots_worker import wanted

    return run(args.spec, args.out, method=args.method, steps=args.steps, perturb=perturb,
               jitter=parse_jitter(args.jitter), hold=getattr(args, "hold", False), figure_worker=wanted())


def register(sub) -> None:
    r = sub.add_parser("run", help="synthesize, export, sweep in MuJoCo, compare, report")
    r.add_argument("spec", help="spec file (.toml; docs/spec.md)")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--method", choices=["gn", "lm", "trf", "motion"],
                   help="solver method (default: the spec's [solver] method; motion: the motion strategy)")
    r.add_argument("--steps", type=int, default=0, help="sweep points (default 361 crank / 201)")
    r.add_argument("--perturb", nargs="+", metavar="NAME=DELTA",
                   help="change design variables after synthesis (a what-if that the checks must catch)")
    add_jitter_option(r)
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("check", help="verify an existing design: run with every design variable held "
                                     "(each precision point assembled from its start)")
    c.add_argument("spec", help="spec file with the design's values and a start per precision point")
    c.add_argument("--out", required=True, help="output folder")
    c.add_argument("--steps", type=int, default=0, help="sweep points (default 361 crank / 201)")
    c.add_argument("--perturb", nargs="+", metavar="NAME=DELTA",
                   help="change design variables before the checks (a what-if that the checks must catch)")
    add_jitter_option(c)
    c.set_defaults(func=cmd_run, hold=True, method=None)

