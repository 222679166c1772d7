"""``natsynth synthesize``: the synthesis-only part of the CLI (``natsynth.cli`` adds the rest)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from natsynth.synth.core.errors import SpecError  # noqa: F401 — re-exported: callers import it from here

from .errors import CLIError


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def print_summary(model, result, out=sys.stdout) -> None:
    """The design table, the per-target misses (least-squares or unsolved), warnings and the
    verdict line ``status: SOLVED | LEAST-SQUARES MINIMUM | NOT SOLVED (...)``."""
    r = result
    a = r.assessment
    print(f"natsynth synthesize: {model.name}  (method {r.method}, goal {r.goal})", file=out)
    rk = r.rank
    rank = "not computed" if rk.rank is None else f"{rk.rank}"
    print(f"  equations {rk.n_equations}, unknowns {rk.n_unknowns}, rank of J {rank}"
          + ("" if rk.rank is None else f", redundant equations {rk.redundant_equations}"
             f", undetermined directions {rk.undetermined_directions}"), file=out)
    if rk.undetermined_design:
        print(f"  design variables not fixed by the equations: {', '.join(rk.undetermined_design)}",
              file=out)
    # the design as the spec writes it (a spec in mm: 420, not 0.42; SI inside, synth.spec.units)
    from natsynth.synth.spec.units import design_to_spec, design_unit

    w = max([len(k) for k in r.design] + [6])
    units = {k: design_unit(model, k) for k in r.design}
    uw = max([len(u) for u in units.values()] + [0])
    print(f"  {'design':<{w}}  {'initial':>12}  {'final':>12}" + (f"  {'unit':<{uw}}" if uw else ""), file=out)
    for k, v in r.design.items():
        mark = "" if k in r.design_initial and model.design[k].fixed is False else "  (held)"
        f = design_to_spec(model, k)
        unit = f"  {units[k]:<{uw}}" if uw else ""
        print(f"  {k:<{w}}  {_fmt(r.design_initial[k] * f):>12}  {_fmt(v * f):>12}{unit}{mark}".rstrip(), file=out)
    print(f"  objective ΦᵀΦ: {r.objective_initial:.6g} -> {r.objective_final:.6g}", file=out)
    print(f"  iterations: {r.iterations}", file=out)
    for c in r.checks:
        print(f"  target check {c['label']}: max |residual| {c['max_abs']:.3g}", file=out)
    for s in a.soft:
        print(f"  soft row {s['label']} ({s['kind']}, not required): max |residual| {s['max_abs']:.3g}",
              file=out)
    # lengths in the spec's unit too (the assessment's are internal SI)
    from natsynth.synth.spec.units import length_to_spec, spec_unit

    ls = length_to_spec(model)
    unit = f" {spec_unit(model) or a.unit}" if a.unit else ""
    if a.targets and r.outcome != "solved":
        # a compromise or a failure: every target row in its own unit, misses first
        rows = sorted(a.targets, key=lambda t: t["met"])
        for t in rows[:40]:
            print("  " + _target_line(t, unit, ls, r.outcome == "least_squares_minimum"), file=out)
        if len(rows) > 40:
            print(f"  ... {len(rows) - 40} more target rows in the result JSON", file=out)
    elif a.targets:
        print(f"  targets: {len(a.targets)} rows, all met", file=out)
    if a.worst_hard is not None and not a.hard_ok:
        h = a.worst_hard
        noun = "guard row" if h.get("role") == "guard" else "geometric row"
        print(f"  {noun} {h['label']} ({h['kind']}) at {h['row']}: |residual| "
              f"{abs(h['residual']):.3g} > tolerance {h['limit']:.3g}", file=out)
    for msg in a.warnings:
        print(f"  warning: {msg}", file=out)
    why = r.message if r.message.startswith(r.stop_reason) else f"{r.stop_reason}: {r.message}"
    tol = f"tol {a.tol:g} × size {a.size * ls:.4g}{unit} (to the row's length power)"
    if r.outcome == "solved":
        state = f"SOLVED (every hard equation within {tol}; stop reason {why})"
    elif r.outcome == "least_squares_minimum":
        state = f"LEAST-SQUARES MINIMUM ({_compromise(a.targets)}; stop reason {why})"
        if not a.acceptable:
            state = f"NOT ACCEPTED ({_compromise(a.targets)}; stop reason {why})"
    else:
        missed = a.missed()
        what = f"{len(missed)} of {len(a.targets)} target rows missed" if missed else \
            "a geometric equation does not hold" if not a.hard_ok else "targets met"
        state = f"NOT SOLVED (stop reason {why}; {what})"
    st = r.strategy
    if st is not None:  # the motion strategy: its stages, and its motion check (part of the verdict)
        for s in st.stages:
            print(f"  stage {'+'.join(s['precision_points'])}: ΦᵀΦ {s['objective_initial']:.4g} -> "
                  f"{s['objective_final']:.4g} in {s['iterations']} iterations ({s['status']})", file=out)
        print(f"  synthesis {st.time_synthesis:.3f} s, motion check {st.time_check:.3f} s", file=out)
        if st.motion is not None:
            verdict = "passed" if st.motion.ok else "FAILED: " + "; ".join(st.motion.problems)
            print(f"  motion check (a continuous sweep from the reference pose): {verdict}", file=out)
            if not st.motion.ok and r.outcome != "not_solved":
                state = f"NOT ACCEPTED (the equations: {state.split(' (')[0]}; the motion check failed)"
    print(f"  status: {state}", file=out)


def _compromise(targets: list[dict]) -> str:
    """What a least-squares minimum did with its targets: rows without a tolerance of their own are
    fitted (their residual is the compromise asked for, not a miss); rows with one are met or not."""
    judged = [t for t in targets if t["tolerance"] is not None]
    # rows without a tolerance that hold as hard rows (a function generator's exact inputs) are met
    fitted = sum(1 for t in targets if t["tolerance"] is None and not t["met"])
    parts = [f"{fitted} of {len(targets)} target rows fitted, without a tolerance of their own"] if fitted else []
    if judged:
        missed = sum(1 for t in judged if not t["met"])
        parts.append(f"{missed} of {len(judged)} target rows with a tolerance outside it")
    return "; ".join(parts) or "no target rows"


def _target_line(t: dict, unit: str, ls: float = 1.0, compromise: bool = False) -> str:
    """``P3: path point 3 off by 12.3 mm (0.12 % of size) — MISSED``; ``ls``: internal length to
    the spec's unit ``unit``. In a least-squares ``compromise`` a row without a tolerance of its
    own is ``fitted``: its residual is what the compromise left, not a miss."""
    off = t["off"]
    tf = 1.0
    if t["unit"] == "length":
        amount = f"{abs(off) * ls:.4g}{unit} ({100 * t['relative_to_size']:.3g} % of size)"
        tf = ls
    elif t["unit"] == "deg":
        amount = f"{off:+.4g} deg"
        if "radius_off" in t:
            amount += f" (radius off {t['radius_off'] * ls:+.3g}{unit})"
    else:
        amount = f"{off:.4g} ({'dimensionless' if t['unit'] == '1' else t['unit']})"
    tol = "" if t["tolerance"] is None else f", tolerance {t['tolerance'] * tf:g}"
    word = "met" if t["met"] else "fitted" if compromise and t["tolerance"] is None else "MISSED"
    return f"{t['row']}: {t['label']} off by {amount}{tol} — {word}"


def failed_path(output: str | Path) -> Path:
    """Where a run that was not accepted writes its result: ``result.json`` → ``result.failed.json``."""
    out = Path(output)
    return out.with_name(f"{out.stem}.failed{out.suffix or '.json'}")


def cmd_synthesize(args) -> int:
    """Exit 0 when the result is accepted (solved, or a least-squares minimum the spec asked
    for that meets every tolerance it gives), 1 otherwise (figures and missed targets printed;
    ``-o`` goes to ``<name>.failed.json`` so an existing good result is never replaced by a
    failed one), 2 bad spec (nothing written)."""
    import numpy as np

    from natsynth.synth.synthesis import load_spec, synthesize

    if args.output:  # natsynth.output_files (json, tempfile) only for a run that writes
        from .output_files import check_output_path, write_json

        check_output_path(args.output, inputs=[args.spec], option="-o")
        check_output_path(failed_path(args.output), inputs=[args.spec], option="-o (its .failed.json)")
    model = load_spec(args.spec)
    try:
        result = synthesize(model, method=args.method)
    except (np.linalg.LinAlgError, FloatingPointError) as e:
        raise CLIError(f"{args.spec}: solver: NOT SOLVED: {e}", code=1) from None
    print_summary(model, result, out=sys.stdout)  # the current stdout, not the one at import
    if args.output:
        from natsynth.synth.spec.units import result_to_spec_units

        d = result_to_spec_units(model, result.to_dict())  # design and coordinates as the spec writes them
        d["spec"] = str(Path(args.spec).resolve())
        if getattr(args, "provenance", None) is not None:  # the app's (natsynth.cli): versions, spec SHA-256
            d["provenance"] = args.provenance(args.spec)
        out = Path(args.output) if result.accepted else failed_path(args.output)
        write_json(out, d)
        if result.accepted:
            print(f"  wrote {out}")
        else:
            print(f"  NOT SOLVED: {args.output} left as it was; this run's result is in {out}")
    return 0 if result.accepted else 1


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line like every other error (a CLIError, exit 2)."""

    def error(self, message: str):
        raise CLIError(f"{self.prog}: {message} (see {self.prog} --help)")


#: what ``natsynth --help`` says first (the module docstring is for developers)
DESCRIPTION = ("Dimensional kinematic synthesis in natural coordinates, proved in MuJoCo: design a "
               "mechanism from a spec, export it as MJCF, sweep it in MuJoCo and check every target. "
               "Start with `natsynth examples` and docs/tutorial.md.")


def build_parser(extra=None) -> argparse.ArgumentParser:
    from ._version import __version__  # the one version source

    p = _Parser(prog="natsynth", description=DESCRIPTION)
    p.add_argument("--version", action="version", version=f"natsynth {__version__}")
    p.add_argument("--debug", action="store_true",
                   help="print the traceback of any error (also accepted after the command)")
    p.add_argument("--json", action="store_true",
                   help="print the command's summary as one JSON object (its report, exit status and "
                        "every JSON file it wrote); also accepted after the command")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("synthesize", help="solve a spec and print/write the design")
    s.add_argument("spec", help="spec file (.toml; docs/spec.md)")
    s.add_argument("-o", "--output", help="write the result JSON here")
    s.add_argument("--method", choices=["gn", "lm", "trf", "motion"],
                   help="solver method (default: the spec's [solver] method; motion: the motion strategy)")
    s.set_defaults(func=cmd_synthesize)
    if extra is not None:
        extra(sub)
    return p


def main(argv: list[str] | None = None, extra=None, provenance=None) -> int:
    """Run the CLI; ``extra(subparsers)`` adds commands (natsynth.cli adds export/validate/run);
    ``provenance(spec) -> dict`` is what ``synthesize -o`` writes under ``provenance`` (the app's
    natsynth.provenance: synth does not import the app).

    The one error path of every command: an expected failure is one line on stderr and exit 2 (bad
    input), 1 (a verdict), 130 / 143 (SIGINT / SIGTERM); a closed stdout ends quietly with 141; a bug
    is one ``internal error`` line and exit 3. ``--debug`` adds the traceback.
    """
    from . import errorpath

    in_process = argv is not None
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    old_handlers = errorpath.install_signal_handlers()
    args = None
    try:
        try:
            parser = build_parser(extra)
            args = parser.parse_args(argv)
            args.debug = debug
            args.provenance = provenance
            code = args.func(args)
        except SystemExit as e:  # --help: argparse's own exit
            code = e.code if isinstance(e.code, int) else 0
        errorpath.flush_stdout()  # a closed pipe shows up here, not at interpreter exit
        return code
    except BaseException as e:  # noqa: BLE001 — this IS the one place that turns errors into lines
        return errorpath.report(e, debug=debug, primary=errorpath.primary_input(args))
    finally:
        outputset = sys.modules.get("natsynth.outputset")  # loaded only by a command that writes a set
        if outputset is not None:
            outputset.discard_unfinished()
        if in_process:  # main([...]) from Python (tests) leaves the caller's handlers as they were
            errorpath.restore_signal_handlers(old_handlers)


if __name__ == "__main__":  # pragma: no cover
    # ``python -m natsynth.cli_synthesize``: run the imported module's main, so there is one CLIError class (this
    # file as __main__ would define a second one that the error path does not know)
    from natsynth.cli_synthesize import main as _main

    sys.exit(_main())
