"""``natsynth export``, ``natsynth validate`` and ``natsynth regress``."""

from __future__ import annotations

import json
import math
from pathlib import Path

from synth.cli import CLIError
from synth.io import atomic_write_text, check_distinct_outputs, check_output_path, write_json


def _load_result(path: str):
    """A result JSON (with its ``spec``) or a spec, synthesised now: (model, design, coordinates)."""
    from synth.solve import synthesize
    from synth.spec import load_spec

    p = Path(path)
    if p.suffix == ".json":
        try:
            d = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise CLIError(f"{path}: cannot read result JSON: {e}") from None
        for k in ("spec", "design", "coordinates"):
            if k not in d:
                raise CLIError(f"{path}: {k}: missing (not a natsynth result file)")
        if not d.get("accepted", False):
            raise CLIError(f"{path}: outcome {d.get('outcome', 'unknown')}: refusing to export a design "
                           "that was not solved")
        model = load_spec(d["spec"])
        return model, d["design"], d["coordinates"]
    model = load_spec(p)
    r = synthesize(model)
    if not r.accepted:
        raise CLIError(f"{path}: synthesis did not converge ({r.message}); nothing exported", 1)
    return model, r.design, r.coordinates


def cmd_export(args) -> int:
    from mjcf_export import export_mjcf

    check_output_path(args.output, inputs=[args.source], option="-o")
    model, design, coords = _load_result(args.source)
    pp = args.precision_point or str(model.meta.get("analysis", {}).get("reference",
                                                                     model.precision_points[0]))
    if pp not in coords:
        raise CLIError(f"{args.source}: --precision-point: unknown precision point {pp!r}")
    xml = export_mjcf(model, design, coords[pp])
    atomic_write_text(args.output, xml)
    print(f"natsynth export: wrote {args.output} (pose of precision point {pp})")
    return 0


def cmd_validate(args) -> int:
    import numpy as np

    import validate

    for opt, out in (("-o", args.output), ("--csv", args.csv)):
        if out:
            check_output_path(out, inputs=[args.model], option=opt)
    check_distinct_outputs({"-o": args.output, "--csv": args.csv})
    wheel = None
    if args.wheel:
        wheel = validate.WheelSpec(*args.wheel)
    values = None
    if args.range:
        lo, hi = args.range
        if args.degrees:
            lo, hi = math.radians(lo), math.radians(hi)
        values = np.linspace(lo, hi, args.points or 41)
    if not Path(args.model).exists():
        raise CLIError(f"{args.model}: file not found")
    try:
        meas = validate.sweep(args.model, drive=args.drive, values=values, sites=args.sites,
                              wheel=wheel, points=args.points, warn=False)
    except (KeyError, ValueError) as e:
        raise CLIError(f"{args.model}: {e}") from None
    print(meas.summary())
    if args.output:
        write_json(args.output, meas.to_dict())
        print(f"  wrote {args.output}")
    if args.csv:
        meas.to_csv(args.csv)
        print(f"  wrote {args.csv}")
    return 0 if meas.ok else 1


def parse_assignments(items: list[str] | None, option: str) -> dict[str, float]:
    """``["a=1", "b=-2e-3"]`` → ``{"a": 1.0, "b": -0.002}``; anything else is a CLIError."""
    out = {}
    for item in items or []:
        k, _, v = item.partition("=")
        try:
            out[k] = float(v)
        except ValueError:
            raise CLIError(f"{option} {item!r}: expected NAME=NUMBER") from None
    return out


def cmd_regress(args) -> int:
    import validate

    tol = parse_assignments(args.tol, "--tol")
    rep = validate.regress(args.model, args.golden, tolerances=tol or None)
    print(rep.text())
    return 0 if rep.ok else 1


def register(sub) -> None:
    e = sub.add_parser("export", help="write MJCF from a result JSON or a spec")
    e.add_argument("source", help="result.json (from synthesize/run) or a spec .toml")
    e.add_argument("-o", "--output", required=True)
    e.add_argument("--precision-point", help="pose to write (default: the reference one)")
    e.set_defaults(func=cmd_export)

    v = sub.add_parser("validate", help="sweep an MJCF in MuJoCo and measure it")
    v.add_argument("model")
    v.add_argument("--drive", help="joint equality or joint of the input (default: 'drive')")
    v.add_argument("--sites", nargs="+", help="sites to record (default: natsynth:points)")
    v.add_argument("--range", nargs=2, type=float, metavar=("LOW", "HIGH"))
    v.add_argument("--degrees", action="store_true", help="--range is in degrees (hinge drive)")
    v.add_argument("--points", type=int)
    v.add_argument("--wheel", nargs=3, metavar=("CENTRE", "AXIS_POINT", "SIDE"))
    v.add_argument("-o", "--output", help="report JSON")
    v.add_argument("--csv", help="curves CSV")
    v.set_defaults(func=cmd_validate)

    g = sub.add_parser("regress", help="re-measure an MJCF and compare with a golden curve file")
    g.add_argument("model")
    g.add_argument("golden")
    g.add_argument("--tol", nargs="+", metavar="QUANTITY=VALUE")
    g.set_defaults(func=cmd_regress)
