"""``natsynth explore | sensitivity | montecarlo``: argument checks (one line, exit 2) and calls."""

from __future__ import annotations

from pathlib import Path

from natsynth.errors import CLIError

from .starts import MAX_STARTS, default_poses


def _spec(path: str):
    from natsynth.synth.synthesis import load_spec

    if not Path(path).is_file():
        raise CLIError(f"{path}: file not found")
    return load_spec(path)


def _count(v: int, option: str, hi: int) -> int:
    if not 1 <= v <= hi:
        raise CLIError(f"{option} {v}: expected a whole number from 1 to {hi}")
    return v


def checked_out(out: str | None, *inputs: str | None) -> Path | None:
    """``--out`` refused now (natsynth.outputset.check_out: one line, exit 2), before any work."""
    from ..outputset import check_out

    return None if out is None else check_out(out, inputs=inputs)


def _workers(v: int) -> int:
    """A worker count this machine can start (natsynth.synth.homotopy.bounds.max_threads)."""
    from natsynth.synth.homotopy.bounds import max_threads

    return _count(v, "--workers", max_threads())


def _cluster_args(args) -> None:
    if args.workers is not None and args.scheduler is not None:
        raise CLIError("--workers and --scheduler: give one (workers start a local cluster)")
    if args.workers is not None:
        _workers(args.workers)


def _auto_method(args, model) -> str:
    """``--method auto``: the certified homotopy when the spec is of a known family (its start set
    is stored, or found once by monodromy and cached: about a minute), unless a --scheduler asks
    for the Dask cluster; otherwise the multi-start atlas."""
    from natsynth.synth.homotopy.families import family_of

    fam = family_of(model) if args.scheduler is None else None
    if fam is not None:
        print(f"natsynth explore: method homotopy (certified; the spec is a {fam.describe}; "
              f"--method multistart for the multi-start atlas)")
        return "homotopy"
    print("natsynth explore: method multistart (no known polynomial family for this spec): "
          "the list is what the starts found, not certified complete")
    return "multistart"


def cmd_explore(args) -> int:
    from .explore import explore

    if args.nearest_defect_free:
        return _nearest(args)
    if args.starts is not None:   # checked whichever method runs: a typo is refused, not ignored
        _count(args.starts, "--starts", MAX_STARTS)
    model = None
    if args.method == "auto":
        _cluster_args(args)
        model = _spec(args.spec)
        args.method = _auto_method(args, model)
    if args.method == "homotopy":
        return _homotopy(args)
    model = model or _spec(args.spec)
    if args.starts is None:
        raise CLIError("--starts: required for --method multistart")
    _cluster_args(args)
    if args.batch is not None:
        _count(args.batch, "--batch", 100_000)
    if not 0 <= args.prove <= 100:
        raise CLIError(f"--prove {args.prove}: expected 0 to 100")
    if not 0 < args.spread <= 100:
        raise CLIError(f"--spread {args.spread}: expected a positive factor up to 100")
    if not 0 < args.merge_tol < 1:
        raise CLIError(f"--merge-tol {args.merge_tol}: expected a relative tolerance in (0, 1)")
    if not 0 <= args.seed < 2**63:
        raise CLIError(f"--seed {args.seed}: expected a non-negative whole number")
    checked_out(args.out, args.spec)
    explore(model, args.spec, args.out, args.starts, seed=args.seed, workers=args.workers,
            scheduler=args.scheduler, batch=args.batch, prove=args.prove, spread=args.spread,
            merge_tol=args.merge_tol, poses=args.poses or default_poses(model))
    return 0


def _nearest(args) -> int:
    """``explore --nearest-defect-free``: the defect-free exact designs nearest the spec's pivots
    (natsynth.explore.nearest); the option checks first, one line each."""
    from .nearest import family_check, parse_vary, run_nearest

    parse_vary(args.vary)
    if not 0 <= args.seed < 2**32:
        raise CLIError(f"--seed {args.seed}: expected a whole number from 0 to 2**32 - 1")
    if not 0 < args.radius <= 100:
        raise CLIError(f"--radius {args.radius}: expected a pivot distance above 0 and at most 100")
    _count(args.shells, "--shells", 20)
    if not 0 <= args.margin <= 10:
        raise CLIError(f"--margin {args.margin}: expected a pivot distance from 0 to 10")
    if args.rays is not None:
        _count(args.rays, "--rays", 1000)
    if args.scheduler is not None:
        raise CLIError("--scheduler: --nearest-defect-free classifies on local processes (--workers)")
    if args.workers is not None:
        _workers(args.workers)
    model = _spec(args.spec)
    family_check(model, args.spec)
    checked_out(args.out, args.spec)
    if args.spec_out is not None:
        checked_spec_out(args.spec_out, args.spec)
    return run_nearest(args, model)


def checked_spec_out(path: str, spec: str) -> None:
    """``--spec-out`` a .toml file in an existing folder, not the input spec."""
    p = Path(path)
    if p.suffix != ".toml" or not p.parent.is_dir():
        raise CLIError(f"--spec-out {path}: expected a .toml file in an existing folder")
    if p.exists() and p.resolve() == Path(spec).resolve():
        raise CLIError(f"--spec-out {path}: would overwrite the input spec")


def _homotopy(args) -> int:
    """``explore --method homotopy``: the same folder of solutions, from the complete solution set
    (natsynth.homotopy_cmd; without the extra it says in one line how to install it, exit 2)."""
    import argparse

    from ..homotopy_cmd import cmd_homotopy

    if args.scheduler is not None:
        raise CLIError("--scheduler: --method homotopy tracks its paths with Bertini's own threads")
    if args.workers is not None:
        _workers(args.workers)
    checked_out(args.out, args.spec)
    return cmd_homotopy(argparse.Namespace(spec=args.spec, out=args.out, start_system="auto",
                                           seed=args.seed, workers=args.workers, max_paths=20_000,
                                           start=None))


def _spec_travel(args) -> float:
    """A natural-coordinate spec's ``--travel MM`` (± MM around the reference; default 100)."""
    t = args.travel or [100.0]
    if len(t) != 1:
        raise CLIError(f"--travel: a natural-coordinate spec takes one value MM (± MM), got {len(t)}; "
                       "LO HI is for hardpoint tables")
    return t[0]


def _table_only(args) -> None:
    for opt, v in (("--point", getattr(args, "point", None)), ("--realign", args.realign)):
        if v is not None:
            raise CLIError(f"{opt}: only for a hardpoint table (a natural-coordinate spec has no table points)")


def cmd_sensitivity(args) -> int:
    from .table import is_table

    if is_table(args.spec):
        from .table import run_table_sensitivity

        checked_out(args.out, args.spec)
        return run_table_sensitivity(args.spec, args.out, args.travel, args.points is not None, args.point,
                                     args.realign)
    from .sensitivity import run_sensitivity

    _table_only(args)
    model = _spec(args.spec)
    checked_out(args.out, args.spec)
    return run_sensitivity(model, args.spec, args.out, travel_mm=_spec_travel(args),
                           points=21 if args.points is None else args.points)


def cmd_montecarlo(args) -> int:
    from .table import is_table

    _count(args.samples, "--samples", 1_000_000)
    _cluster_args(args)
    if is_table(args.spec):
        from .table_mc import run_table_montecarlo

        checked_out(args.out, args.spec, args.tolerance_file)
        run_table_montecarlo(args.spec, args.out, args.tolerance, args.tolerance_file, args.dist, args.samples,
                             args.seed, args.workers, args.scheduler, args.travel, args.points, args.realign)
        return 0
    from .montecarlo import parse_tolerances, run_montecarlo

    _table_only(args)
    model = _spec(args.spec)
    tol = parse_tolerances(model, args.tolerance, args.tolerance_file)
    checked_out(args.out, args.spec, args.tolerance_file)
    return run_montecarlo(model, args.spec, args.out, tol, args.dist, args.samples, seed=args.seed,
                          workers=args.workers, scheduler=args.scheduler,
                          points=21 if args.points is None else args.points, travel_mm=_spec_travel(args))


def _cluster_opts(p) -> None:
    p.add_argument("--seed", type=int, default=0, help="random seed of the starts or samples (default 0)")
    p.add_argument("--workers", type=int,
                   help="local Dask worker processes (default: the cores; at most 4 per core, 256)")
    p.add_argument("--scheduler", help="a running Dask scheduler, e.g. tcp://host:8786")


def register(sub) -> None:
    e = sub.add_parser("explore", help="multi-start atlas of a spec's exact solutions (Dask)")
    e.add_argument("spec", help="spec file (.toml) whose exact solutions to collect")
    e.add_argument("--method", choices=["auto", "multistart", "homotopy"], default="auto",
                   help="auto (default): the certified homotopy for a spec of a known family "
                        "(every isolated solution), else the Sobol multi-start on Dask; or either one")
    e.add_argument("--starts", type=int, help=f"number of Sobol starts (1..{MAX_STARTS}; multistart)")
    _cluster_opts(e)
    e.add_argument("--batch", type=int, help="starts per Dask task (default: enough that Dask's cost per task "
                        "stays ≤ 5 %% of it, ~8 tasks per worker, ≤ 64)")
    e.add_argument("--prove", type=int, default=3, help="MJCF + MuJoCo proof for the best K (default 3)")
    e.add_argument("--spread", type=float, default=1.0,
                   help="sample box beyond unbounded variables and the known points (default 1)")
    e.add_argument("--poses", choices=["shared", "independent", "rigid"], default=None,
                   help="multistart: moving points' starts carried rigidly with the one prescribed point "
                        "(rigid: the default where it applies, planar), one per precision point "
                        "(independent: the default otherwise), or one for all (shared, the paper's)")
    e.add_argument("--merge-tol", type=float, default=1e-6, help="duplicate tolerance, relative to size")
    e.add_argument("--out", required=True, help="output folder (replaced as a whole)")
    _nearest_opts(e)
    e.set_defaults(func=cmd_explore)

    s = sub.add_parser("sensitivity", help="d(camber, toe)/d(hardpoint coordinate): a spec or a hardpoint table")
    s.add_argument("spec", help="spec file (.toml) with a [wheel] section, or a hardpoint table (docs/hardpoints.md)")
    _travel_opts(s)
    s.add_argument("--point", nargs="+", metavar="POINT[.AXIS]",
                   help="hardpoint table: the coordinates to rank (default: every coordinate of every point)")
    s.add_argument("--out", help="folder for sensitivity.csv and the bar / tornado charts")
    s.set_defaults(func=cmd_sensitivity)

    m = sub.add_parser("montecarlo", help="hardpoint tolerances -> camber/toe/track band (Dask)")
    m.add_argument("spec", help="spec file (.toml) with a [wheel] section, or a hardpoint table")
    m.add_argument("--tolerance", nargs="+", metavar="POINT[.AXIS]=MM",
                   help="± tolerance per point or coordinate (a hardpoint table: any point, or all=MM)")
    m.add_argument("--tolerance-file", help="TOML with a [tolerance] table of POINT[.AXIS] = MM")
    m.add_argument("--dist", choices=["uniform", "normal"], default="uniform",
                   help="uniform in ±tol, or normal with σ = tol / 3 (default uniform)")
    m.add_argument("--samples", type=int, required=True, help="how many toleranced designs to sample")
    _travel_opts(m)
    _cluster_opts(m)
    m.add_argument("--out", help="folder for montecarlo.csv and montecarlo.png")
    m.set_defaults(func=cmd_montecarlo)


def _nearest_opts(e) -> None:
    e.add_argument("--nearest-defect-free", action="store_true",
                   help="the defect-free exact designs nearest the spec's pivots, ranked by Σ pivot shift² "
                        "(a five-point path four-bar; docs/explore.md)")
    e.add_argument("--vary", help="pivot coordinates that move, e.g. xA,yA,xB,yB (default all four)")
    e.add_argument("--radius", type=float, default=0.6, help="largest shell radius, pivot units (default 0.6)")
    e.add_argument("--shells", type=int, default=1, help="shells of samples up to --radius (default 1)")
    e.add_argument("--rays", type=int, help="directions per shell (default 2k, the ± axes of the k varied "
                                            "coordinates; more add the ± pair diagonals, then random ones)")
    e.add_argument("--margin", type=float, default=0.05,
                   help="the written design: this far (pivot units) beyond the defect boundary (default 0.05)")
    e.add_argument("--spec-out", help="also write the chosen design's spec here (.toml)")


def _travel_opts(p) -> None:
    p.add_argument("--travel", nargs="+", type=float, metavar="MM",
                   help="a spec: MM, full bump / rebound ± MM (default 100); a hardpoint table: LO HI, "
                        "mm from design (default -50 50)")
    p.add_argument("--points", type=int,
                   help="sweep stations over the travel (default 21; a table's sensitivity: LO, design, HI)")
    p.add_argument("--realign", choices=["toe", "camber", "toe+camber"],
                   help="hardpoint table: hold the design toe (track-rod length) and / or camber "
                        "(docs/explore.md) at the baseline's")
