"""Parameter homotopy on Dask: Example 1's stored start set followed to moving pivots.

    python -m benchmarks.homotopy_dask [--targets 4] [--workers 1 2] [--out benchmarks/homotopy_dask.json]

The stored start set (``benchmarks/homotopy_example1_start.npz``, 36 solutions at a random
complex p*, written by ``benchmarks.homotopy_certify``) is tracked to ``--targets`` real targets
where the ground pivot B moves step by step from the paper's (10, 0) toward (12, 1): 36 paths per
target, every (target, start) an independent path. Timed serially (one Bertini thread, no Dask)
and on ``dask.distributed.LocalCluster(processes=True, threads_per_worker=1)`` with each worker
count (cluster start-up excluded, reported apart). The load average is recorded with the times:
on a shared machine it decides them.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from natsynth.synth.core.problem import Problem

ROOT = Path(__file__).resolve().parents[1]


def setup(n_targets: int):
    from natsynth.synth.homotopy.parameter import StartSet, param_values, parametric_system
    from natsynth.synth.solvers.front import solve
    from natsynth.synth.synthesis import load_spec

    model = load_spec(ROOT / "examples/fourbar_path.toml")
    pr = Problem.from_model(model)
    ps = parametric_system(pr, solve(pr, method="gn").x, seed=5)
    start = StartSet.load(ROOT / "benchmarks/homotopy_example1_start.npz")
    p0 = param_values(ps)
    bx, by = (ps.params.index(int(s)) for s in pr.layout.entity_index["B"][0])
    targets = []
    for k in range(1, n_targets + 1):
        p = p0.copy()
        p[bx] += 2.0 * k / n_targets
        p[by] += 1.0 * k / n_targets
        targets.append(p)
    return pr, ps, start, targets


def counts(pr, ps, ends) -> list[dict]:
    out = []
    for e in ends:
        xs = [ps.from_poly_x(y) for y in e.x]
        real = sum(float(np.abs(x.imag).max()) <= 1e-8 * max(1.0, float(np.abs(x).max())) for x in xs)
        out.append({"finite": len(e.x), "real": int(real), "at_infinity": e.at_infinity, "failed": e.failed})
    return out


def main(argv: list[str] | None = None) -> int:
    from natsynth.synth.homotopy.distributed import track_targets

    ap = argparse.ArgumentParser(prog="benchmarks.homotopy_dask")
    ap.add_argument("--targets", type=int, default=4)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-serial", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/homotopy_dask.json"))
    a = ap.parse_args(argv)
    np.seterr(all="ignore")
    pr, ps, start, targets = setup(a.targets)
    n_paths = len(start.x) * len(targets)
    rows = []
    if not a.no_serial:
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        ends = track_targets(ps, start.x, start.p, targets)
        dt = time.perf_counter() - t0
        rows.append({"mode": "serial (no Dask, 1 Bertini thread)", "workers": 1, "paths": n_paths,
                     "seconds": round(dt, 1), "paths_per_second": round(n_paths / dt, 2),
                     "load_before": round(load0, 1), "load_after": round(os.getloadavg()[0], 1),
                     "targets": counts(pr, ps, ends)})
        print(json.dumps(rows[-1]), flush=True)
    from dask.distributed import Client, LocalCluster

    for w in a.workers:
        t_up = time.perf_counter()
        with LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
                Client(cl) as client:
            up = time.perf_counter() - t_up
            load0 = os.getloadavg()[0]
            t0 = time.perf_counter()
            ends = track_targets(ps, start.x, start.p, targets, client=client)
            dt = time.perf_counter() - t0
        rows.append({"mode": "dask LocalCluster, processes", "workers": w, "paths": n_paths,
                     "seconds": round(dt, 1), "paths_per_second": round(n_paths / dt, 2),
                     "cluster_start_s": round(up, 1), "load_before": round(load0, 1),
                     "load_after": round(os.getloadavg()[0], 1), "targets": counts(pr, ps, ends)})
        print(json.dumps(rows[-1]), flush=True)
    Path(a.out).write_text(json.dumps({"cores": os.cpu_count(), "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
