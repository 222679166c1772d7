"""Homotopy benchmarks: run time and paths per second (Bertini 2, optional extra).

    python -m benchmarks.homotopy burmester [--workers 1 2] [--json benchmarks/homotopy_burmester.json]
    python -m benchmarks.homotopy example1 --seed 11 [--out DIR] [--workers 1]

``burmester``: the five-pose dyad by total degree, linear product and monodromy (+ tracking to
the target), for each worker count. ``example1``: examples/fourbar_path.toml (paper pivots) by
monodromy and a parameter homotopy to the paper's precision points; writes the start set, the
solutions and a JSON summary to ``--out``. docs/homotopy.md's Burmester timing table is read from
the ``--json`` record of a ``burmester`` run (``python -m benchmarks.docs``, committed tier).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _row(rep, workers: int) -> dict:
    return {"method": rep.method, "workers": workers, "seed": rep.seed, "paths": rep.n_paths,
            "finite": rep.finite, "real": len(rep.real), "singular": rep.singular,
            "at_infinity": rep.at_infinity, "failed": rep.failed, "artefacts": rep.extraneous,
            "seconds": round(rep.seconds, 2), "paths_per_second": round(rep.paths_per_second, 2),
            "total_degree": rep.total_degree, "multihomogeneous": rep.mhom_count}


def burmester(workers: list[int]) -> list[dict]:
    from natsynth.synth.homotopy import homotopy_solutions
    from natsynth.synth.homotopy.burmester import burmester_model

    out = []
    for w in workers:
        for method in ("total_degree", "linear_product", "monodromy"):
            rep = homotopy_solutions(burmester_model(), gamma_seed=3, start_system=method, workers=w)
            row = _row(rep, w)
            if rep.start is not None:
                row["monodromy_fibre"] = int(len(rep.start.x))
            out.append(row)
            print(json.dumps(row), flush=True)
    return out


def example1(seed: int, out: Path, workers: int) -> dict:
    from natsynth.synth.homotopy import homotopy_solutions
    from natsynth.synth.synthesis import load_spec

    from natsynth.homotopy_cmd import solutions_csv

    model = load_spec(ROOT / "examples/fourbar_path.toml")
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    rep = homotopy_solutions(model, gamma_seed=seed, start_system="monodromy", workers=workers,
                             log=lambda s: print(f"{time.perf_counter() - t0:8.1f} s {s}", flush=True),
                             checkpoint=out / f"example1_partial_{seed}.npz")
    rep.start.save(out / f"example1_start_{seed}.npz")
    from natsynth.validate.tables import write_table_text

    from natsynth.provenance import provenance

    write_table_text(out / f"example1_solutions_{seed}.csv", solutions_csv(rep),
                     provenance=provenance(ROOT / "examples/fourbar_path.toml"), about="benchmarks/homotopy.py")
    row = _row(rep, workers)
    row["monodromy_fibre"] = int(len(rep.start.x))
    row["monodromy_history"] = rep.start.history
    row["real_designs"] = [{"design": s.design, "polished": s.polished, "flags": s.flags}
                           for s in rep.real]
    paper = {"L1A": 9.2251, "L12": 2.5017, "L2B": 8.8444, "L13": 3.3966, "L23": 3.7131, "W": 8.2576}
    row["contains_paper_design"] = any(
        all(abs(abs(s.design[k]) - v) < 5e-4 for k, v in paper.items()) for s in rep.real)
    (out / f"example1_{seed}.json").write_text(json.dumps(row, indent=2, default=float) + "\n")
    print(json.dumps({k: v for k, v in row.items() if k != "real_designs"}), flush=True)
    return row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks.homotopy")
    p.add_argument("case", choices=["burmester", "example1"])
    p.add_argument("--workers", type=int, nargs="+", default=[1])
    p.add_argument("--seed", type=int, default=11)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "homotopy_out"))
    p.add_argument("--json", help="burmester: write the rows, the date and the machine load here")
    a = p.parse_args(argv)
    np.seterr(all="ignore")
    if a.case == "burmester":
        date, load0 = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), os.getloadavg()
        rows = burmester(a.workers)
        if a.json:
            Path(a.json).write_text(json.dumps({"date_utc": date, "cores": os.cpu_count(), "load_before": load0,
                                                "load_after": os.getloadavg(), "rows": rows}, indent=2) + "\n")
    else:
        example1(a.seed, Path(a.out), a.workers[0])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
