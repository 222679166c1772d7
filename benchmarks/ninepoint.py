"""The nine-point four-bar path problem (Wampler, Morgan and Sommese 1992), solved completely.

    python -m benchmarks.ninepoint monodromy [--seed 0] [--loops 3] [--store]
    python -m benchmarks.ninepoint instance [--workers 2]
    python -m benchmarks.ninepoint plain [--seed 0]

``monodromy``: the generic fibre by monodromy on orbit representatives
(synth/homotopy/ninepoint_solve.py), from one start pair made by choosing x first; records
loops, paths, seconds and the load to ``benchmarks/ninepoint_monodromy.json``; ``--store``
writes the set to the package (synth/homotopy/data/ninepoint_generic.npz).

``plain``: the same count without the orbit trick (synth.homotopy.tracker.monodromy: every
known solution round every new random loop, until ``expected`` = 8652 or 5 quiet loops); the
record ``benchmarks/ninepoint_plain.json`` is rewritten after every loop, so a run stopped by the
clock still says how far it got.

``instance``: examples/fourbar_path_nine_points.toml from the stored set by parameter homotopy on
a ``dask.distributed.LocalCluster`` of ``--workers`` single-threaded processes; every endpoint's
relative residual after polishing, the cognate triples, the real solutions classified; records to
``benchmarks/ninepoint_instance.json``. The load average is recorded with the times: on a shared
two-core machine it decides them.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _env() -> dict:
    return {"date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "cores": os.cpu_count(),
            "load_before": os.getloadavg()}


def monodromy(seed: int, loops: int, store: bool, out: Path) -> dict:
    from natsynth.synth.homotopy import ninepoint_solve as ns

    rec = _env()
    g = ns.monodromy_orbits(seed=seed, loops=loops, log=print)
    rec.update(load_after=os.getloadavg(), orbits=len(g.x), solutions=g.count,
               published_solutions=ns.nine.GENERIC_COUNT, published_orbits=ns.ORBITS,
               method="closure of the orbit representatives under fixed loops (orbit trick: each new "
                      "endpoint brings its 6-orbit)", **{k: v for k, v in g.stats.items() if k != "orbits"},
               history_orbits=g.history)
    if store:
        ns.DATA.parent.mkdir(exist_ok=True)
        g.save(ns.DATA)
        rec["stored"] = str(ns.DATA.relative_to(ROOT))
        rec["stored_bytes"] = ns.DATA.stat().st_size
    out.write_text(json.dumps(rec, indent=2) + "\n")
    return rec


def plain(seed: int, out: Path) -> dict:
    from natsynth.synth.homotopy import ninepoint as nine
    from natsynth.synth.homotopy import tracker as tr

    rec = _env()
    rec.update(method="tracker.monodromy on all solutions (no orbit trick)", seed=seed, history=[],
               published_solutions=nine.GENERIC_COUNT)
    t0 = time.perf_counter()
    x0, p0 = nine.start_pair(np.random.default_rng([seed, 26]))

    def progress(loops: int, known: int) -> None:
        rec["history"].append([loops, known, round(time.perf_counter() - t0, 1)])
        rec["load_now"] = os.getloadavg()
        out.write_text(json.dumps(rec, indent=2) + "\n")
        print(f"  loop {loops}: {known} solutions, {time.perf_counter() - t0:.0f} s", flush=True)
    S, st = tr.monodromy(nine.F, x0[None], p0, seed=seed, expected=nine.GENERIC_COUNT, progress=progress)
    rec.update(load_after=os.getloadavg(), solutions=len(S), loops=st["loops"], paths=st["paths"],
               seconds=st["seconds"], finished=True)
    out.write_text(json.dumps(rec, indent=2) + "\n")
    return rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks.ninepoint")
    ap.add_argument("case", choices=["monodromy", "instance", "plain"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--loops", type=int, default=3)
    ap.add_argument("--store", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    ap.add_argument("--budget", type=float, default=1500.0, help="instance: seconds for the classification")
    a = ap.parse_args(argv)
    np.seterr(all="ignore")
    if a.case == "monodromy":
        rec = monodromy(a.seed, a.loops, a.store, Path(a.out or ROOT / "benchmarks/ninepoint_monodromy.json"))
    elif a.case == "plain":
        rec = plain(a.seed, Path(a.out or ROOT / "benchmarks/ninepoint_plain.json"))
    else:
        from .ninepoint_instance import instance

        rec = instance(a.workers, Path(a.out or ROOT / "benchmarks/ninepoint_instance.json"), a.budget)
    print(json.dumps({k: v for k, v in rec.items() if not isinstance(v, list)}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
