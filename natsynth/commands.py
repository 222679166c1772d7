"""``natsynth export``, ``natsynth validate`` and ``natsynth regress``.

Every expected failure is a ``CLIError``: one line naming the file and the field, exit 2 for bad
input, 1 for a verdict (not solved, sweep not OK, regression FAIL). Output paths are checked
before any work (not an input, not a directory, a writable folder) and written atomically.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from natsynth.errors import CLIError
from natsynth.output_files import atomic_write_text, check_distinct_outputs, check_output_path, same_file, write_json

from .result_file import MAX_RESULT_BYTES, check_regular_file, load_result_file

MAX_POINTS = 100_000   # the same bound as validate.sweep.MAX_SWEEP_POINTS (kept literal: no import at parse time)


def _one_line(e: object) -> str:
    return "; ".join(ln.strip() for ln in str(e).splitlines() if ln.strip()) or type(e).__name__


def write_output(path: str, text: str, option: str) -> None:
    """``atomic_write_text`` with any OS failure as one line (exit 2); the old file stays whole."""
    try:
        atomic_write_text(path, text)
    except OSError as e:
        raise CLIError(f"{path}: {option}: cannot write: {e.strerror or _one_line(e)}") from None


# ---- export ------------------------------------------------------------------------------------

def _from_spec(path: str, allow_unsolved: bool):
    """Synthesise a spec now: (model, design, coordinates, notes)."""
    from natsynth.synth.synthesis import load_spec, synthesize

    check_regular_file(path, MAX_RESULT_BYTES, path)
    model = load_spec(path)
    r = synthesize(model)
    notes = []
    if not r.accepted:
        if not allow_unsolved:
            raise CLIError(f"{path}: synthesis not solved ({r.message}); nothing exported "
                           "(--allow-unsolved exports it anyway)", 1)
        notes.append(f"WARNING: exporting an UNSOLVED design ({r.message}) (--allow-unsolved)")
    return model, r.design, r.coordinates, notes


def cmd_export(args) -> int:
    from natsynth.mjcf_export import ExportError

    from .export_pose import export_assembled

    check_output_path(args.output, inputs=[args.source], option="-o")
    from .provenance import provenance

    perturbation = None
    if Path(args.source).suffix == ".json":
        res = load_result_file(args.source, allow_unsolved=args.allow_unsolved)
        model, design, coords, notes, perturbation = (res.model, res.design, res.coordinates, res.notes,
                                                      res.perturbation)
        check_output_path(args.output, inputs=[str(res.spec)], option="-o")
        prov = provenance(res.spec)
    else:
        model, design, coords, notes = _from_spec(args.source, args.allow_unsolved)
        prov = provenance(args.source)
    pp = args.precision_point or str(model.meta.get("analysis", {}).get("reference",
                                                                     model.precision_points[0]))
    if pp not in coords:
        raise CLIError(f"{args.source}: --precision-point: unknown precision point {pp!r} "
                       f"(the result has {', '.join(coords)})")
    try:
        xml = export_assembled(model, design, coords[pp], provenance=prov)
    except ExportError as e:
        raise CLIError(f"{args.source}: export: {_one_line(e.reason)}") from None   # no Python-only advice
    for n in notes:
        print(f"natsynth export: {n}", file=sys.stderr if n.startswith("WARNING") else sys.stdout)
    write_output(args.output, xml, "-o")
    what = ""
    if perturbation is not None:
        shown = ", ".join(f"{k}{v:+.6g}" for k, v in perturbation.items())
        what = f" of a PERTURBED design ({shown}), not the synthesised one"
    print(f"natsynth export: wrote {args.output}{what} (pose of precision point {pp})")
    return 0


# ---- validate ----------------------------------------------------------------------------------

def _drive_values(args):
    import numpy as np

    if args.points is not None and not 1 <= args.points <= MAX_POINTS:
        raise CLIError(f"{args.model}: --points {args.points}: expected 1 to {MAX_POINTS}")
    if not args.range:
        if args.degrees:
            raise CLIError(f"{args.model}: --degrees: only applies to --range LOW HIGH")
        return None
    lo, hi = args.range
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise CLIError(f"{args.model}: --range {lo:g} {hi:g}: the bounds must be finite numbers")
    if args.degrees:
        lo, hi = math.radians(lo), math.radians(hi)
    if abs(hi - lo) > 1e4:
        # rad or m: far beyond any mechanism (1e4 rad is 1,600 turns); MuJoCo would flood with warnings
        raise CLIError(f"{args.model}: --range {args.range[0]:g} {args.range[1]:g}: wider than 1e4 drive units")
    return np.linspace(lo, hi, args.points or 41)


def _warn_notices(notices: list[str], model: str) -> None:
    """The loud ones (``WARNING: ...``) also go to stderr, where a script or CI log shows them;
    plain notes stay in the report on stdout."""
    for n in notices:
        if n.startswith("WARNING"):
            print(f"natsynth: {model}: {n}", file=sys.stderr)


def cmd_validate(args) -> int:
    from natsynth import validate

    for p, o in ((args.output, "-o"), (args.csv, "--csv")):
        if p:
            check_output_path(p, inputs=[args.model], option=o)
    check_distinct_outputs({"-o": args.output, "--csv": args.csv})
    values = _drive_values(args)
    wheel = validate.WheelSpec(*args.wheel) if args.wheel else None
    try:
        meas = validate.sweep(args.model, drive=args.drive, values=values, sites=args.sites,
                              wheel=wheel, points=args.points, warn=False,
                              allow_unrepresented=args.allow_unrepresented)
    except (KeyError, ValueError, RuntimeError) as e:
        raise CLIError(f"{args.model}: {_one_line(e)}") from None
    from .provenance import file_sha256, provenance

    print(meas.summary())
    _warn_notices(meas.notices, args.model)
    # no spec here: the MJCF is the input, named by its SHA-256
    prov = provenance(None, input_sha256=file_sha256(args.model))
    if args.output:
        try:
            write_json(args.output, {"provenance": prov, **meas.to_dict()})
        except OSError as e:
            raise CLIError(f"{args.output}: -o: cannot write: {e.strerror or _one_line(e)}") from None
        print(f"  wrote {args.output}")
    if args.csv and meas.ok:
        try:
            meas.to_csv(args.csv, provenance=prov)
        except OSError as e:
            raise CLIError(f"{args.csv}: --csv: cannot write: {e.strerror or _one_line(e)}") from None
        print(f"  wrote {args.csv}")
    elif args.csv:
        # a curve file of a failed sweep would read like a golden one: leave any old file as it was
        print(f"  {args.csv} not written: the sweep is not OK")
    if not meas.ok:
        first = meas.messages[0] if meas.messages else "not ok"
        more = f" (+{len(meas.messages) - 1} more, see above)" if len(meas.messages) > 1 else ""
        print(f"natsynth: {args.model}: validate FAILED: {first}{more}", file=sys.stderr)
        return 1
    return 0


# ---- regress -----------------------------------------------------------------------------------

def parse_assignments(items: list[str] | None, option: str) -> dict[str, float]:
    """``["a=1", "b=-2e-3"]`` → ``{"a": 1.0, "b": -0.002}``; anything else is a CLIError."""
    out = {}
    for item in items or []:
        k, eq, v = item.partition("=")
        k = k.strip()
        if not eq or not k:
            raise CLIError(f"{option} {item!r}: expected NAME=NUMBER")
        if k in out:
            raise CLIError(f"{option} {item!r}: {k} given twice")
        try:
            out[k] = float(v)
        except ValueError:
            raise CLIError(f"{option} {item!r}: expected NAME=NUMBER") from None
    return out


def parse_tolerances(items: list[str] | None) -> dict[str, float]:
    """``--tol`` values: finite and >= 0 (a NaN tolerance would pass any curve)."""
    tol = parse_assignments(items, "--tol")
    for k, v in tol.items():
        if not math.isfinite(v) or v < 0:
            raise CLIError(f"--tol {k}={v:g}: a tolerance must be a finite number >= 0")
    return tol


def cmd_regress(args) -> int:
    from natsynth import validate

    tol = parse_tolerances(args.tol)
    if same_file(args.model, args.golden):
        raise CLIError(f"{args.golden}: the golden file is the model file")
    try:
        rep = validate.regress(args.model, args.golden, tolerances=tol or None,
                               allow_unrepresented=args.allow_unrepresented)
    except validate.ModelError as e:
        raise CLIError(f"{args.model}: {_one_line(e)}") from None
    except validate.ToleranceError as e:
        raise CLIError(f"--tol: {_one_line(e)}") from None
    except (KeyError, ValueError, RuntimeError) as e:      # CurveFileError names the golden file itself
        raise CLIError(_one_line(e)) from None
    print(rep.text())
    _warn_notices(rep.notices, args.model)
    if not rep.ok:
        failed = rep.failed()
        said = [f"{q.name} {q.problem}" for q in failed if q.problem]  # a column with nothing to compare
        over = len(failed) - len(said)
        first = rep.problems[0] if rep.problems else "; ".join(
            ([f"{over} quantity(ies) over tolerance"] if over else []) + said)
        print(f"natsynth: {args.golden}: regression FAILED: {first}", file=sys.stderr)
        return 1
    return 0


def register(sub) -> None:
    e = sub.add_parser("export", help="write MJCF from a result JSON or a spec")
    e.add_argument("source", help="result.json (from synthesize/run) or a spec .toml")
    e.add_argument("-o", "--output", required=True, help="the MJCF file to write")
    e.add_argument("--precision-point", help="pose to write (default: the reference one)")
    e.add_argument("--allow-unsolved", action="store_true",
                   help="export a design that is not solved (outcome not_solved), with a warning")
    e.set_defaults(func=cmd_export)

    v = sub.add_parser("validate", help="sweep an MJCF in MuJoCo and measure it")
    v.add_argument("model", help="MJCF file (natsynth's or any with a drive and sites)")
    v.add_argument("--drive", help="joint equality or joint of the input (default: 'drive')")
    v.add_argument("--sites", nargs="+", help="sites to record (default: natsynth:points)")
    v.add_argument("--range", nargs=2, type=float, metavar=("LOW", "HIGH"),
                   help="drive values to sweep (rad or m; deg with --degrees; default: the model's range)")
    v.add_argument("--degrees", action="store_true", help="--range is in degrees (hinge drive)")
    v.add_argument("--points", type=int, help="stations over the range (default 41)")
    v.add_argument("--wheel", nargs=3, metavar=("CENTRE", "AXIS_POINT", "SIDE"),
                   help="measure camber and toe of the wheel whose spin axis runs AXIS_POINT -> CENTRE (sites), "
                        "SIDE left or right")
    v.add_argument("-o", "--output", help="report JSON")
    v.add_argument("--csv", help="curves CSV")
    v.add_argument("--allow-unrepresented", action="store_true",
                   help="measure a model whose natsynth:unrepresented constraints MuJoCo does not enforce "
                        "(a loud warning instead of a failure)")
    v.set_defaults(func=cmd_validate)

    g = sub.add_parser("regress", help="re-measure an MJCF and compare with a golden curve file")
    g.add_argument("model", help="MJCF file to re-measure")
    g.add_argument("golden", help="golden curve CSV (written by run: golden_*.csv)")
    g.add_argument("--tol", nargs="+", metavar="QUANTITY=VALUE",
                   help="tolerance per column, in its unit (e.g. camber_deg=1e-6)")
    g.add_argument("--allow-unrepresented", action="store_true",
                   help="as for validate: unrepresented constraints warn instead of failing")
    g.set_defaults(func=cmd_regress)
