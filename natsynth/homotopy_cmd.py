"""``natsynth homotopy SPEC --out DIR``: every isolated solution by homotopy continuation.

Writes ``DIR/solutions.csv`` (one row per finite solution that satisfies the full system: one
column per design variable as named in the spec, then the flags), ``DIR/homotopy.json`` (the
counts) and, for monodromy runs, ``DIR/start_set.npz`` (reusable with ``--start``). Bertini 2
is an optional extra; without it the command says how to install it (exit 2).
"""

from __future__ import annotations

import json
from pathlib import Path

from natsynth.errors import CLIError
from natsynth.output_files import atomic_write_text
from natsynth.synth.core.errors import SpecError

FLAG_COLUMNS = ["real", "singular", "polished", "full_residual", "max_imag", "defects", "defect_free",
                "grashof", "transmission_min_deg"]


def solutions_csv(report) -> str:
    """The solutions table (real and complex finite solutions; complex ones by real part)."""
    from natsynth.validate.tables import rows_text

    rows = []
    dix = {n: report.names.index(n) for n in report.design_names if n in report.names}
    sols = sorted((s for s in report.solutions if s.satisfies_full), key=lambda s: (not s.real, s.full_residual))
    for k, s in enumerate(sols):
        design = s.design if s.design is not None else {n: s.x[i].real for n, i in dix.items()}
        f = s.flags
        rows.append([k, *(f"{design.get(n, float('nan')):.12g}" for n in report.design_names),
                    int(s.real), int(s.singular), int(s.polished), f"{s.full_residual:.3g}",
                    f"{float(abs(s.x.imag).max()):.3g}",
                    "" if f.get("defects") is None else " ".join(f["defects"]) or "none",
                    "" if f.get("defect_free") is None else int(f["defect_free"]),
                    f.get("grashof") or "",
                    "" if f.get("transmission_min_deg") is None else f"{f['transmission_min_deg']:.2f}"])
    return rows_text(["solution", *report.design_names, *FLAG_COLUMNS], rows)


def completeness(rep) -> str:
    """Whether the list is complete: a family run that accounted for every stored path and agreed
    on two γ is certified; otherwise what is known."""
    complete = getattr(rep, "complete", None)   # a report of an older run has no such field
    if getattr(rep, "certificate", None):       # a family that accounts for its paths itself (nine-point)
        return rep.certificate
    if complete and "DISAGREE" not in rep.note:
        return (f"certified: all {rep.finite} isolated solutions ({len(rep.real)} real), "
                f"the same on two random γ from the stored start set")
    if complete is False:
        return f"NOT certified complete: {rep.failed} paths lost ({rep.finite} solutions found)"
    return (f"{rep.finite} isolated solutions by {rep.method}; completeness not certified "
            f"(see the note: a second route's agreement is the evidence)")


def check_limits(args) -> int | None:
    """The option checks of the limits (one line, exit 2, before the spec is read): ``--workers``
    up to what this machine can start, ``--max-paths`` at least 1, ``--max-memory`` positive;
    returns the memory limit in bytes (None: the default share of the available memory)."""
    from natsynth.synth.homotopy import bounds

    try:
        bounds.check_workers(args.workers)
        bounds.check_whole(args.seed, "seed", 0, 2**32 - 1)
        # above the cap is refused after the root counts are known, so the line can name them
        bounds.check_max_paths(args.max_paths)
    except bounds.HomotopyLimit as e:
        raise CLIError(f"--{e.field.replace('_', '-')}: {e.problem}") from None
    gbytes = getattr(args, "max_memory", None)
    if gbytes is None:
        return None
    if not 0 < gbytes < float("inf") or gbytes * 1e9 > 1e15:
        raise CLIError(f"--max-memory {gbytes}: expected a size in GB above 0 and at most 1e6")
    return int(gbytes * 1e9)


def cmd_homotopy(args) -> int:
    from natsynth.synth.homotopy import INSTALL_HINT, available, bounds, homotopy_solutions
    from natsynth.synth.synthesis import load_spec

    from .outputset import OutputSet, check_out
    from .progress import Stage

    max_memory = check_limits(args)
    from natsynth.synth.homotopy.families import family_of

    model = load_spec(args.spec)   # a bad spec is reported before a missing extra
    fam = family_of(model) if args.start is None and args.start_system in ("auto", "family") else None
    if fam is None and not available():   # a known family is solved without Bertini
        raise CLIError(INSTALL_HINT)
    out = check_out(args.out, inputs=[args.spec, args.start])
    print(f"natsynth homotopy: {model.name}")
    try:
        with Stage("homotopy: path tracking", unit="paths", every=2.0) as st:
            def progress(done: int, total: int) -> None:
                st.total, st.done = total, done
                if done >= total:   # the paths are done: what follows is the sorting and classification
                    st.what, st.total, st.unit = "homotopy: polish and classify the endpoints", None, ""
            rep = homotopy_solutions(model, gamma_seed=args.seed, start_system=args.start_system,
                                     workers=args.workers, max_paths=args.max_paths, start=args.start,
                                     log=print, max_memory=max_memory, progress=progress)
    except bounds.HomotopyLimit as e:  # named as the option that sets the limit
        raise CLIError(f"{args.spec}: homotopy: --{e.field.replace('_', '-')}: {e.problem}") from None
    except SpecError:  # a bad --start names its file and field itself
        raise
    except (ValueError, RuntimeError) as e:
        raise CLIError(f"{args.spec}: homotopy: {e}") from None
    for line in rep.summary():
        print(line)
    print("  " + completeness(rep))
    # one output set (natsynth.outputset): --out shows the previous complete set or this one
    with OutputSet(out, info={"spec": str(Path(args.spec).resolve()), "command": "homotopy"}) as oset:
        from natsynth.validate.tables import write_table_text

        from .provenance import provenance

        prov = provenance(args.spec)
        write_table_text(oset.path / "solutions.csv", solutions_csv(rep), provenance=prov,
                         about=f"natsynth homotopy of {model.name}: the finite solutions, real ones first")
        real = rep.real
        summary = {"spec": str(Path(args.spec).resolve()), "provenance": prov, "method": rep.method, "seed": rep.seed,
                   "total_degree": rep.total_degree, "multihomogeneous": rep.mhom_count,
                   "paths": rep.n_paths, "finite": rep.finite, "real": len(real), "singular": rep.singular,
                   "at_infinity": rep.at_infinity, "failed": rep.failed, "square_down_artefacts": rep.extraneous,
                   "seconds": rep.seconds, "paths_per_second": rep.paths_per_second,
                   "defect_free": sum(bool(s.flags.get("defect_free")) for s in real), "note": rep.note,
                   "complete": getattr(rep, "complete", None), "completeness": completeness(rep)}
        atomic_write_text(oset.path / "homotopy.json", json.dumps(summary, indent=2) + "\n")
        if rep.start is not None:
            rep.start.save(oset.path / "start_set.npz")
        if getattr(rep, "atlas_panels", 0):   # a family that asks for the figure (its classification costs)
            from .explore.homotopy_atlas import draw

            draw(model, rep, oset.path / "atlas.png", rep.atlas_panels)
    for k, s in enumerate(sorted(real, key=lambda s: s.full_residual)):
        d = ", ".join(f"{n} {v:.6g}" for n, v in (s.design or {}).items())
        print(f"  real {k}: {d}  [{'polished' if s.polished else 'NOT polished'}; "
              f"defects: {' '.join(s.flags.get('defects') or []) or 'none' if s.flags else 'not checked'}]")
    print(f"  wrote {out / 'solutions.csv'}")
    return 0


def register(sub) -> None:
    from natsynth.synth.homotopy import METHODS

    h = sub.add_parser("homotopy", help="all isolated solutions by homotopy continuation (Bertini 2, optional)")
    h.add_argument("spec", help="spec file (.toml) with a polynomial form (docs/homotopy.md)")
    h.add_argument("--out", required=True, help="output directory (solutions.csv, homotopy.json)")
    h.add_argument("--start-system", choices=METHODS, default="auto",
                   help="start system (default auto: the smaller ab-initio one within --max-paths, else monodromy)")
    h.add_argument("--seed", type=int, default=0, help="random γ / square-down / monodromy seed")
    h.add_argument("--workers", type=int, default=None,
                   help="tracking threads (default: all cores; at most 4 per core, 256)")
    h.add_argument("--max-paths", type=int, default=20_000,
                   help="largest ab-initio start system to track (auto: monodromy beyond; "
                        "at most 100,000,000)")
    h.add_argument("--max-memory", type=float, default=None, metavar="GB",
                   help="path state an ab-initio run may need (default: half the memory available)")
    h.add_argument("--start", help="a start_set.npz of an earlier monodromy run: track from it")
    h.set_defaults(func=cmd_homotopy)
