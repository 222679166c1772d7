"""Multi-start throughput on Dask: starts per second with 1 and 2 workers, Dask overhead per task.

    python3 benchmarks/explore.py [--starts 96] [--batch 8] [--json out.json]

Rows (Example 1, examples/fourbar_path.toml, Sobol starts as `natsynth explore` draws them):

* bare: ``solve_batch`` in this process, no Dask (the reference s/start);
* dask K workers: a LocalCluster of K single-threaded processes, started and warmed up (one task
  per worker) before the clock starts; the same starts in batches of ``--batch``;
* overhead per task: 400 empty tasks on one worker (submit → result), and (1 start per task) −
  (bare s/start).

The machine load (``os.getloadavg``) is printed before and after: on a shared 2-core machine a
speed-up below 2 often says more about the neighbours than about Dask. Nothing asserts on time.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


from natsynth.synth.synthesis import load_spec  # noqa: E402

from natsynth.explore import work  # noqa: E402
from natsynth.explore.starts import sobol_starts, start_box  # noqa: E402


def _noop(x: int) -> int:
    return x


def dask_rate(model, box, rows, workers: int, batch: int) -> dict:
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=50) as cl, Client(cl) as c:
        c.gather([c.submit(work.solve_batch, model, box, rows[:1], 0, pure=False) for _ in range(workers)])
        t0 = time.perf_counter()
        futs = [c.submit(work.solve_batch, model, box, rows[i:i + batch], i, pure=False)
                for i in range(0, len(rows), batch)]
        res = c.gather(futs)
        dt = time.perf_counter() - t0
        out = {"workers": workers, "batch": batch, "starts": len(rows), "seconds": dt,
               "starts_per_s": len(rows) / dt, "solved": sum(r["exact"] for p in res for r in p)}
        if workers == 1:
            c.gather([c.submit(_noop, i, pure=False) for i in range(50)])
            t0 = time.perf_counter()
            c.gather([c.submit(_noop, i, pure=False) for i in range(400)])
            out["empty_task_ms"] = (time.perf_counter() - t0) / 400 * 1e3
            t0 = time.perf_counter()
            n1 = min(len(rows), 32)
            c.gather([c.submit(work.solve_batch, model, box, rows[i:i + 1], i, pure=False) for i in range(n1)])
            out["one_start_per_task_s"] = (time.perf_counter() - t0) / n1
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=96)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--json")
    a = ap.parse_args()
    model = load_spec(ROOT / "examples" / "fourbar_path.toml")
    box = start_box(model)
    rows = sobol_starts(box, a.starts, 0)
    load0 = os.getloadavg()
    date = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    work.solve_batch(model, box, rows[:2], 0)  # warm-up (imports, caches)
    t0 = time.perf_counter()
    n_bare = min(a.starts, 32)
    work.solve_batch(model, box, rows[:n_bare], 0)
    bare = (time.perf_counter() - t0) / n_bare
    one = dask_rate(model, box, rows, 1, a.batch)
    two = dask_rate(model, box, rows, 2, a.batch)
    load1 = os.getloadavg()
    speedup = two["starts_per_s"] / one["starts_per_s"]
    print(f"machine load (1, 5, 15 min) before {tuple(round(x, 2) for x in load0)}, after "
          f"{tuple(round(x, 2) for x in load1)}; {os.cpu_count()} cores")
    print(f"bare solve (no Dask): {bare * 1e3:.1f} ms/start ({1 / bare:.2f} starts/s)")
    for r in (one, two):
        print(f"dask {r['workers']} worker(s), batch {r['batch']}: {r['starts_per_s']:.2f} starts/s "
              f"({r['starts']} starts in {r['seconds']:.1f} s)")
    print(f"speed-up 2 vs 1 workers: {speedup:.2f}x (aim >= 1.7x)  {'PASS' if speedup >= 1.7 else 'MISS'}")
    print(f"Dask overhead per task: empty task {one['empty_task_ms']:.2f} ms; one start per task "
          f"{one['one_start_per_task_s'] * 1e3:.1f} ms vs bare {bare * 1e3:.1f} ms "
          f"(+{(one['one_start_per_task_s'] - bare) * 1e3:.1f} ms per task)")
    print(f"batched ({a.batch} starts per task) on 1 worker: {1e3 / one['starts_per_s']:.1f} ms/start "
          f"vs bare {bare * 1e3:.1f} ms ({100 * (1 / one['starts_per_s'] / bare - 1):+.1f} %)")
    if a.json:
        rec = {"date_utc": date, "command": " ".join(["benchmarks/explore.py", *sys.argv[1:]]),
               "cores": os.cpu_count(), "load_before": load0, "load_after": load1,
               "bare_s_per_start": bare, "one": one, "two": two, "speedup": speedup}
        Path(a.json).write_text(json.dumps(rec, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
