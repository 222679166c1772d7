"""Do two single-threaded processes that share nothing slow each other on this machine? (issue 28)

    python3 benchmarks/explore_contention.py [--work 1.0] [--rounds 5] [--json out.json]

explore's 2-worker speed-up is capped by how much each worker's CPU per start grows when both
run. This measures the same thing with no natsynth, no Dask, no Python in the loop: a compiled
(numba) loop in one process alone, then in two processes started at once (a barrier), each
timed by its own CPU clock (``time.process_time``: time on a core, not time waiting for one),
interleaved rounds, medians. Two loops:

* ``alu``: a scalar recurrence in registers (no memory traffic): what a shared core's frequency
  or a sibling hyperthread on the host does;
* ``l2``: sweeps of a 512 KiB array (half the L2 of one of this VM's cores): a private cache's
  share, if the host's cores are not the VM's;
* ``mem``: sweeps of a 64 MiB array (twice the shared L3): what shared memory bandwidth adds;
* ``explore``: explore's own solve (``work.solve_batch``, the kernel, Example 1's first 64 Sobol
  starts per unit) in plain processes, no Dask: natsynth's inflation without the cluster.

The inflation is CPU per unit of work with two running over one alone (1.00: no contention);
explore's workers can reach at most 2 / inflation with two. The load (os.getloadavg) is stated:
neighbours on the 2 cores inflate "alone" too. Nothing asserts on time.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import statistics
import time
from pathlib import Path

LOOPS = ("alu", "l2", "mem", "explore")


def _kernels():
    import numba
    import numpy as np

    @numba.njit(cache=False)
    def alu(n):
        x = 1.0
        for _ in range(n):
            x = x * 1.0000001 + 1e-9
            x = x - 1e-9 * x
        return x

    @numba.njit(cache=False)
    def l2(a, sweeps):
        s = 0.0
        for _ in range(sweeps):
            for i in range(a.size):
                a[i] = a[i] * 0.5 + 1.0
                s += a[i]
        return s

    buf, big = np.ones(512 * 1024 // 8), np.ones(64 * 1024 * 1024 // 8)
    alu(10)
    l2(buf, 1)
    return {"alu": lambda k: alu(k * 30_000_000), "l2": lambda k: l2(buf, k * 1600),
            "mem": lambda k: l2(big, k * 12)}


def _explore():
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from natsynth.synth.solvers import compiled

    from benchmarks.explore import setup
    from natsynth.explore import work
    from natsynth.explore.starts import sobol_starts

    compiled.ready(wait=True)
    model, box = setup()
    rows = sobol_starts(box, 64, 0)
    work.solve_batch(model, box, rows[:4], 0, kernel="compiled")
    return {"explore": lambda k: [work.solve_batch(model, box, rows, 0, kernel="compiled") for _ in range(k)]}


def _worker(kind: str, units: int, barrier, out) -> None:
    for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[v] = "1"
    run = (_explore() if kind == "explore" else _kernels())[kind]
    barrier.wait()
    c0 = time.process_time()
    run(units)
    out.put(time.process_time() - c0)


def timed(kind: str, units: int, procs: int) -> list[float]:
    """CPU seconds of each of ``procs`` processes running ``units`` of loop ``kind`` at once."""
    ctx = mp.get_context("spawn")
    barrier, out = ctx.Barrier(procs), ctx.Queue()
    ps = [ctx.Process(target=_worker, args=(kind, units, barrier, out)) for _ in range(procs)]
    for p in ps:
        p.start()
    res = [out.get() for _ in ps]
    for p in ps:
        p.join()
    return res


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--units", type=int, default=4, help="work per process (1 unit ~0.1 s)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json")
    a = ap.parse_args()
    rec: dict = {"date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "cores": os.cpu_count(),
                 "load_before": os.getloadavg(), "units": a.units, "rounds": a.rounds}
    for kind in LOOPS:
        one, two, ratios = [], [], []
        for r in range(a.rounds):
            order = (1, 2) if r % 2 else (2, 1)  # the load's drift falls on both
            got = {k: timed(kind, a.units, k) for k in order}
            one.append(got[1][0])
            two.append(statistics.mean(got[2]))
            ratios.append(two[-1] / one[-1])
        rec[kind] = {"alone_cpu_s": one, "both_cpu_s_mean": two, "inflation": ratios,
                     "inflation_median": statistics.median(ratios),
                     "speedup_cap": 2 / statistics.median(ratios)}
        print(f"{kind}: CPU alone {statistics.median(one):.3f} s, each of two {statistics.median(two):.3f} s; "
              f"inflation median {statistics.median(ratios):.3f} (rounds {', '.join(f'{x:.2f}' for x in ratios)}) "
              f"-> 2 workers at most {2 / statistics.median(ratios):.2f}x one")
    rec["load_after"] = os.getloadavg()
    print(f"load (1, 5, 15 min) before {tuple(round(x, 2) for x in rec['load_before'])}, "
          f"after {tuple(round(x, 2) for x in rec['load_after'])}")
    if a.json:
        Path(a.json).write_text(json.dumps(rec, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
