"""``natsynth tune TASK --out DIR``: hardpoint synthesis for metric targets, verified in MuJoCo.

Everything it writes is one output set (natsynth.outputset): ``DIR`` shows the previous complete
tune or this one, never a new table beside an old ``tune.json``. Every option and the task (with
the hardpoint table it starts from) is checked before the set is opened, and an ``--out`` that
is or holds one of them is refused.

A FAIL verdict still commits its set (the analysis says why), but the table is then
``hardpoints.failed.toml``, its first line ``# FAILED: <why>``: a script that takes
``DIR/hardpoints.toml`` finds none rather than a design that missed its targets.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from natsynth.errors import CLIError

TABLE, FAILED_TABLE = "hardpoints.toml", "hardpoints.failed.toml"


def table_names(base_file: str) -> tuple[str, str]:
    """(the tuned table, its FAIL name) in the form of the task's hardpoint table: TOML, YAML or CSV."""
    suffix = Path(base_file).suffix.lower()
    if suffix not in (".yaml", ".yml", ".csv"):
        return TABLE, FAILED_TABLE
    return f"hardpoints{suffix}", f"hardpoints.failed{suffix}"


def _check_options(args) -> None:
    from .analyze import MAX_STEPS

    if not 2 <= args.steps <= MAX_STEPS:
        raise CLIError(f"--steps: expected 2 .. {MAX_STEPS}, got {args.steps}")


def _analysis_travel(task, steps: int) -> tuple[list[tuple[float, float]], float, float]:
    """MuJoCo's analysis spans every target's travel (in either order) and the design position,
    travel 0, which natsynth analyze sweeps outward from: a target on one side of it gets one
    station spacing on the other. Each target is judged on the stations within its own travel."""
    import numpy as np

    spans = [(float(np.min(t["travel"])) * 1000, float(np.max(t["travel"])) * 1000) for t in task.targets]
    lo, hi = min(0.0, *(a for a, _ in spans)), max(0.0, *(b for _, b in spans))
    spacing = (hi - lo or 1.0) / max(steps - 1, 1)
    return spans, (lo if lo < 0 else -spacing), (hi if hi > 0 else spacing)


def _judge(task, spans, new: dict[str, Any]) -> list[dict[str, Any]]:
    import numpy as np

    checks = []
    for i, (t, (t_lo, t_hi)) in enumerate(zip(task.targets, spans)):
        on = (new["travel_mm"] >= t_lo - 1e-6) & (new["travel_mm"] <= t_hi + 1e-6)
        # a target whose travel holds no station of the analysis (a point, a narrow band) was not
        # checked: not met, and said so
        dev = float(np.max(np.abs(new[t["metric"]][on] - t["value"]))) if on.any() else None
        checks.append({"target": i, "metric": t["metric"], "travel_mm": [t_lo, t_hi], "stations": int(on.sum()),
                       "value": t["value"], "tolerance": t["tolerance"], "max_abs_error": dev,
                       "met": dev is not None and dev <= t["tolerance"]})
    return checks


def _read_curves(analysis: Path) -> tuple[dict[str, Any], bool]:
    import numpy as np

    mj_file = analysis / "curves_mujoco.csv"
    on_mujoco = mj_file.is_file()
    with open(mj_file if on_mujoco else analysis / "curves_solver.csv") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}, on_mujoco


def _why_failed(checks: list[dict[str, Any]], code: int, on_mujoco: bool) -> str:
    missed = [f"target[{c['target']}] {c['metric']}" for c in checks if not c["met"]]
    why = ([f"not met: {', '.join(missed)}"] if missed else []) + \
        (["the MuJoCo analysis failed"] if code else []) + ([] if on_mujoco else ["not verified in MuJoCo"])
    return "; ".join(why)


def _mark_failed(folder: Path, why: str, names: tuple[str, str] = (TABLE, FAILED_TABLE)) -> None:
    """The table of a FAIL: renamed and headed ``# FAILED: ...`` (the analysis names it too; a
    comment in each form, as the key of a CSV fact is lowercase)."""
    from natsynth.output_files import atomic_write_text

    table, failed = names
    text = (folder / table).read_text(encoding="utf-8")
    atomic_write_text(folder / failed, f"# FAILED: {why}\n{text}")
    (folder / table).unlink()
    agreement = folder / "analysis" / "agreement.json"
    if agreement.is_file():
        rep = json.loads(agreement.read_text(encoding="utf-8"))
        rep["file"] = f"../{failed}"
        atomic_write_text(agreement, json.dumps(rep, indent=2) + "\n")


def cmd_tune(args) -> int:
    """Hardpoint synthesis, then the MuJoCo analysis of the result over every target's travel (and
    the design position); each target judged on the analysis stations within its own travel."""
    import numpy as np

    from natsynth.output_files import atomic_write_text
    from natsynth.synth.core.errors import SpecError
    from natsynth.synth.suspension.hardpoints import table_text
    from natsynth.synth.suspension.metrics import solver_curves
    from natsynth.synth.suspension.tuning import load_task, motion_refusal, solve, solve_motion

    from .analyze import analyze
    from .jitter import jitter_hardpoints, parse
    from .outputset import OutputSet, check_out
    from .progress import Stage
    from .provenance import provenance

    _check_options(args)
    jit = parse(args.jitter)
    try:
        task = load_task(args.task)
    except SpecError as e:
        raise CLIError(str(e)) from None
    out = check_out(args.out, inputs=[args.task, task.base.file or None])
    from natsynth.synth.suspension.hardpoints import build_model

    from .corner_checks import hardpoint_sanity

    hardpoint_sanity(task.base, build_model(task.base))   # the table's WARNINGs; a loose corner: exit 2
    if jit is not None:  # the starts: the baseline hardpoints every move is measured from
        task.base = jitter_hardpoints(task.base, jit)
    method = args.method
    if method == "auto":  # the motion strategy where the task allows it (one line says why not)
        why = motion_refusal(task)
        method = "motion" if why is None else "trf"
        if why is not None:
            print(f"method trf (not motion: {why})")
    try:
        with Stage(f"tune: {method} synthesis of {len(task.variables)} coordinates"):
            res = solve_motion(task) if method == "motion" else solve(task)
    except SpecError as e:
        raise CLIError(str(e) if e.file else f"{args.task}: {e}") from None
    spans, lo, hi = _analysis_travel(task, args.steps)
    bounds = {f"{p}.{'xyz'[i]}": b for p, i, b in task.variables}
    at_bound = {k for k, v in res["moves_mm"].items() if abs(v) >= bounds[k] * 1000 * (1 - 1e-6)}
    moves = ", ".join(f"{k} {v:+.3f} mm" + (" (at its bound)" if k in at_bound else "")
                      for k, v in res["moves_mm"].items())
    with OutputSet(out, info={"task": str(Path(args.task).resolve()), "command": "tune"}) as oset:
        names = table_names(task.base.file)   # written back in the input's form
        hp = oset.path / names[0]
        atomic_write_text(hp, table_text(res["hardpoints"], hp.suffix, f"synthesised from {args.task}: {moves}"))
        # with --jitter the solved hardpoints are jittered too, inside analyze (the same generator)
        code = analyze(str(hp), (lo, hi), args.steps, str(out / "analysis"), jitter=jit,
                       into=oset.path / "analysis")
        new, on_mujoco = _read_curves(oset.path / "analysis")
        base = solver_curves(task.base, np.linspace(lo, hi, args.steps) / 1000)
        dcam = float(np.max(np.abs(new["camber_deg"] - base["camber_deg"])))
        checks = _judge(task, spans, new)
        ok = all(c["met"] for c in checks) and code == 0 and on_mujoco
        who = "MuJoCo" if on_mujoco else "solver (MuJoCo not run: the model does not export yet)"
        count = {"solver_evaluations": res["nfev"]} if "nfev" in res else {"gauss_newton_iterations": res["iterations"]}
        rep = {"method": method, "moves_mm": res["moves_mm"], "at_bound": sorted(at_bound), **count,
               "status": res["status"], "pin_residual_mm": res.get("pin_residual_mm"), "measured_on": who,
               "targets": checks, "camber_curve_change_max_abs_deg": dcam, "target_met_on_mujoco": ok,
               "verdict": "PASS" if ok else "FAIL", "table": names[0] if ok else names[1],
               "provenance": provenance(args.task)}
        if jit is not None:
            rep["jitter"] = jit.record()
        if not ok:
            _mark_failed(oset.path, _why_failed(checks, code, on_mujoco), names)
        atomic_write_text(oset.path / "tune.json", json.dumps(rep, indent=2) + "\n")  # provenance: of the task
        _tune_figure_and_report(oset.path, task, base, new, checks, rep, who)
        oset.info["verdict"] = rep["verdict"]
    _print(args, method, res, moves, checks, who, on_mujoco, lo, hi, dcam, at_bound, ok, rep["table"])
    return 0 if ok else 1


def _tune_figure_and_report(folder: Path, task, base: dict, new: dict, checks: list, rep: dict, who: str) -> None:
    """``tune.png`` (before / after / target bands) and ``report.html`` (the targets first)."""
    from .plots_tune import before_after
    from .report_html import write_tune

    name = task.base.name
    before_after(folder / "tune.png", f"{name}: before and after tune", base, new, checks,
                 after_label=f"tuned ({who.split(' ')[0]})")
    write_tune(folder, name, rep)


def _print(args, method, res, moves, checks, who, on_mujoco, lo, hi, dcam, at_bound, ok, table) -> None:
    print(f"method {method}: {res['status']}")
    print(f"moves: {moves}")
    for c in checks:
        verdict = "MET" if c["met"] else "NOT MET"
        if not on_mujoco:
            verdict += " on the solver (NOT VERIFIED in MuJoCo)"
        where = f"{who} sweep, target[{c['target']}] ({c['stations']} stations, {c['travel_mm'][0]:g}.." \
                f"{c['travel_mm'][1]:g} mm)"
        if c["max_abs_error"] is None:
            print(f"{where}: NOT CHECKED: no station of the {args.steps}-station analysis over {lo:g}..{hi:g} mm "
                  f"lies in its travel (more --steps, or a wider travel_mm): {verdict}")
            continue
        print(f"{where}: {c['metric']} within {c['max_abs_error']:.4g} of {c['value']:g} "
              f"(tolerance {c['tolerance']:g}): {verdict}")
    print(f"camber curve changed by at most {dcam:.4g} deg over {lo:g}..{hi:g} mm"
          + (f"; at its bound: {', '.join(sorted(at_bound))}" if at_bound else ""))
    print(f"wrote {Path(args.out) / table}" + ("" if ok else " (marked FAILED)"))
    print(f"RESULT: {'PASS' if ok else 'FAIL'}")


def register(sub) -> None:
    from .jitter import add_jitter_option

    t = sub.add_parser("tune", help="suspension hardpoint synthesis for metric targets, verified in MuJoCo")
    t.add_argument("task", help="tune task (.toml: the table, the variables, the targets; docs/hardpoints.md)")
    t.add_argument("--out", required=True, help="output folder (the tuned table, its analysis, tune.json)")
    t.add_argument("--steps", type=int, default=81, help="stations of the MuJoCo analysis (default 81)")
    t.add_argument("--method", choices=("auto", "motion", "trf"), default="auto",
                   help="motion: the motion strategy (poses on each design's own motion, implicit "
                        "derivatives); trf: scipy least squares over continuous sweeps (finite differences); "
                        "auto: motion where the task allows it")
    add_jitter_option(t)
    t.set_defaults(func=cmd_tune)
