"""The vectorised tracker on the five-point path family (synth.homotopy.tracker, .families).

    python -m benchmarks.homotopy_tracker [--repeat 8] [--out benchmarks/homotopy_tracker.json]

1. Example 1 certified: ``homotopy_solutions`` (auto: the family's stored start set, two γ, the
   endpoints sorted, polished and classified as every homotopy run) — wall time, counts, and the
   same without the classification (``classify=False``) to show where the time goes.
2. A new instance of the family (other pivots and points, ``FourbarPath5.random_instance``): the
   stored set tracked to it on two γ, wall time and whether the two agree.
3. Paths per second: the stored set tracked to ``--repeat`` instances (that one and random others),
   in this process (numpy, one thread), and on ``dask.distributed.LocalCluster(processes=True,
   threads_per_worker=1)`` with 1 and 2 workers (batches of ``--batch`` paths per task; cluster
   start-up and a warm-up task per worker — its imports — excluded and reported apart).
4. The independent check of the stored set: a second seed's monodromy set tracked to the stored
   set's parameter point must give the stored set (``--no-check`` skips it: ~1 min).

The load average (os.getloadavg) is recorded before and after every row: on a shared 2-core
machine it decides the times.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def example1() -> list[dict]:
    from natsynth.synth.homotopy import homotopy_solutions
    from natsynth.synth.synthesis import load_spec

    rows = []
    model = load_spec(ROOT / "examples/fourbar_path.toml")
    for classify in (True, False):
        l0, t0 = _load(), time.perf_counter()
        rep = homotopy_solutions(model, classify=classify)
        rows.append({"what": "Example 1 certified (homotopy_solutions auto)", "classify": classify,
                     "seconds": round(time.perf_counter() - t0, 2), "finite": rep.finite, "real": len(rep.real),
                     "failed": rep.failed, "complete": rep.complete, "note": rep.note,
                     "load_before": l0, "load_after": _load()})
    return rows


def new_instance(seed: int = 11) -> tuple[dict, np.ndarray]:
    from natsynth.synth.homotopy.certified import solve_family
    from natsynth.synth.homotopy.families import FAMILIES
    from natsynth.synth.homotopy.tracker import relative_residual

    fam = FAMILIES["fourbar-path5-fixed-pivots-v1"]
    p = fam.random_instance(np.random.default_rng(seed)).astype(complex)
    l0, t0 = _load(), time.perf_counter()
    run = solve_family(fam, p, gamma_seed=seed)
    real = int(sum(np.abs(y.imag).max() <= 1e-8 * max(1.0, np.abs(y).max()) for y in run.y))
    return {"what": "new instance from the stored set (two γ)", "parameters": np.real(p).round(6).tolist(),
            "seconds": round(time.perf_counter() - t0, 2), "finite": len(run.y), "real": real,
            "failed": run.failed, "from_bertini": run.from_bertini, "note": run.note,
            "max_relative_residual": float(relative_residual(fam.F, run.y, p).max()) if len(run.y) else None,
            "load_before": l0, "load_after": _load()}, p


def throughput(p: np.ndarray, repeat: int, batch: int) -> list[dict]:
    from dask.distributed import Client, LocalCluster
    from natsynth.synth.homotopy import startstore
    from natsynth.synth.homotopy.families import FAMILIES
    from natsynth.synth.homotopy.tracker import track_parameter, track_parameter_dask

    fam = FAMILIES["fourbar-path5-fixed-pivots-v1"]
    s, _ = startstore.get(fam)
    # distinct paths: the stored set to ``repeat`` different instances (copies of one path to one
    # target would end together, and the tracker calls shared endpoints singular)
    rng = np.random.default_rng(5)
    targets = np.array([p.real] + [fam.random_instance(rng) for _ in range(repeat - 1)]).astype(complex)
    x0, p = np.tile(s.x, (repeat, 1)), np.repeat(targets, len(s.x), axis=0)
    rows = []
    l0, t0 = _load(), time.perf_counter()
    r = track_parameter(fam.F, x0, s.p, p, seed=1)
    dt = time.perf_counter() - t0
    rows.append({"mode": "this process (numpy, no Dask)", "workers": 1, "paths": len(x0), "ok": int(r.ok.sum()),
                 "seconds": round(dt, 2), "paths_per_second": round(len(x0) / dt, 1),
                 "load_before": l0, "load_after": _load()})
    for workers in (1, 2):
        t_up = time.perf_counter()
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0") as cl, \
                Client(cl) as c:
            track_parameter_dask(c, fam.F, x0[:2 * workers], s.p, p[:2 * workers], batch=2, seed=1)
            up = time.perf_counter() - t_up   # start-up: the cluster, and each worker's imports (a warm-up task)
            l0, t0 = _load(), time.perf_counter()
            r = track_parameter_dask(c, fam.F, x0, s.p, p, batch=batch, seed=1)
            dt = time.perf_counter() - t0
        rows.append({"mode": "dask LocalCluster, processes", "workers": workers, "batch": batch, "paths": len(x0),
                     "ok": int(r.ok.sum()), "seconds": round(dt, 2), "paths_per_second": round(len(x0) / dt, 1),
                     "cluster_startup_s": round(up, 2), "load_before": l0, "load_after": _load()})
    return rows


def independent_check() -> dict:
    from natsynth.synth.homotopy import startstore
    from natsynth.synth.homotopy.certified import _same
    from natsynth.synth.homotopy.families import FAMILIES
    from natsynth.synth.homotopy.tracker import dedupe, track_parameter

    fam = FAMILIES["fourbar-path5-fixed-pivots-v1"]
    s0, _ = startstore.get(fam)
    l0, t0 = _load(), time.perf_counter()
    s1 = startstore.compute(fam, seed=1)
    r = track_parameter(fam.F, s1.x, s1.p, s0.p, seed=5)
    a, b = _same(dedupe(r.x[r.ok]), s0.x)
    return {"what": "seed-1 monodromy set tracked to the stored set's point", "seed1_solutions": len(s1.x),
            "seed1_loops": s1.stats["loops"], "seed1_paths": s1.stats["paths"],
            "only_seed1": a, "only_stored": b, "seconds": round(time.perf_counter() - t0, 1),
            "load_before": l0, "load_after": _load()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=8, help="copies of the 36 stored paths in the paths/s rows")
    ap.add_argument("--batch", type=int, default=72, help="paths per Dask task")
    ap.add_argument("--no-check", action="store_true", help="skip the second-seed monodromy check")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/homotopy_tracker.json"))
    a = ap.parse_args(argv)
    doc: dict = {"cores": os.cpu_count()}
    doc["example1"] = example1()
    doc["new_instance"], p = new_instance()
    doc["throughput"] = throughput(p, a.repeat, a.batch)
    if not a.no_check:
        doc["independent_check"] = independent_check()
    Path(a.out).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    print(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
