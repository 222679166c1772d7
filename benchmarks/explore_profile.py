"""Where a start of ``natsynth explore`` on Example 1 spends its CPU (issue 28), in one process.

    python3 benchmarks/explore_profile.py [--starts 256] [--rounds 3] [--json out.json]

Every start of explore's Sobol set (seed 0, default poses), solved as a worker solves them
(``work.solve_batch``, the kernel, the reused problem), timed by the thread's CPU clock around
each stage (``time.thread_time``; a wrapper per call, ~1 µs each):

* ``gn_loop``: the compiled Gauss-Newton iteration itself (the solve);
* ``scale_compile``: the start model in characteristic units and its compiled problem
  (synth.solvers.scaling._scaled_problem: every start has its own characteristic length);
* ``finish``: the verdict, rank report and result on the model as written (finish_compiled);
* ``synthesize_rest``: the rest of ``synthesize`` (option checks, the run's set-up);
* ``explore_own``: solve_batch outside ``synthesize`` (the start's model and problem, the record);
* ``gc``: the cyclic garbage collector's passes (gc.callbacks), by generation, inside the above;
  ``--freeze``: with the heap frozen first, as a worker freezes it (cluster._freeze_heap).

And the starts by stop (solved, stationary, the iteration cap): how many, their mean CPU. The
Dask rows of benchmarks/explore.py add the task's own cost on top of these. Nothing asserts.
"""

from __future__ import annotations

import argparse
import collections
import gc
import json
import os
import statistics
import sys
import time
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.explore import setup  # noqa: E402
from natsynth.explore import work  # noqa: E402
from natsynth.explore.starts import sobol_starts  # noqa: E402


def _timed(acc: dict, mod, name: str, label: str) -> None:
    f = getattr(mod, name)

    def g(*a, **k):
        c0 = time.thread_time()
        try:
            return f(*a, **k)
        finally:
            acc[label] += time.thread_time() - c0

    setattr(mod, name, g)


def profile(starts: int, rounds: int, freeze: bool = False) -> dict:
    import natsynth.synth.solvers.scaling as scaling
    import natsynth.synth.synthesis as synthesis
    from natsynth.synth.solvers import compiled

    model, box = setup()
    rows = sobol_starts(box, starts, 0)
    compiled.ready(wait=True)
    work.solve_batch(model, box, rows[:4], 0, kernel="compiled")  # imports, caches, the base problem
    acc: dict[str, float] = collections.defaultdict(float)
    kernels = compiled._state["module"]
    loop = kernels.gn_loop

    class _Counted:  # the module's gn_loop timed, everything else as it is
        def __getattr__(self, name):
            return getattr(kernels, name)

        def gn_loop(self, *a):
            c0 = time.thread_time()
            try:
                return loop(*a)
            finally:
                acc["gn_loop"] += time.thread_time() - c0

    compiled._state["module"] = _Counted()
    _timed(acc, scaling, "_scaled_problem", "scale_compile")
    _timed(acc, scaling, "finish_compiled", "finish")
    _timed(acc, synthesis, "synthesize", "synthesize")
    gcs = {"s": 0.0, "t": [0.0, 0.0, 0.0], "n": [0, 0, 0], "collected": 0}

    def on_gc(phase, info):
        if phase == "start":
            gcs["s"] = time.thread_time()
        else:
            g = info["generation"]
            gcs["t"][g] += time.thread_time() - gcs["s"]
            gcs["n"][g] += 1
            gcs["collected"] += info["collected"]

    gc.callbacks.append(on_gc)
    if freeze:  # as a worker's first task does (natsynth.explore.cluster._freeze_heap)
        gc.freeze()
    totals, recs = [], []
    try:
        for _ in range(rounds):
            c0 = time.thread_time()
            recs = work.solve_batch(model, box, rows, 0, kernel="compiled")
            totals.append(time.thread_time() - c0)
    finally:
        gc.callbacks.remove(on_gc)
        gc.unfreeze()
        compiled._state["module"] = kernels
    n = starts * rounds
    ms = {k: v / n * 1e3 for k, v in acc.items()}
    total = sum(totals) / n * 1e3
    split = {"gn_loop": ms["gn_loop"], "scale_compile": ms["scale_compile"], "finish": ms["finish"],
             "synthesize_rest": ms["synthesize"] - ms["gn_loop"] - ms["scale_compile"] - ms["finish"],
             "explore_own": total - ms["synthesize"]}
    by = collections.defaultdict(list)
    for r in recs:
        by[r["status"]].append(r["time_s"] * 1e3)
    return {"starts": starts, "rounds": rounds, "load_1min": os.getloadavg()[0], "cpu_ms_per_start": total,
            "round_cpu_ms_per_start": [t / starts * 1e3 for t in totals], "split_ms_per_start": split,
            "gc": {"ms_per_start_by_generation": [t / n * 1e3 for t in gcs["t"]], "collections": gcs["n"],
                   "objects_collected_per_start": gcs["collected"] / n, "objects_tracked": len(gc.get_objects())},
            "by_stop": {k: {"starts": len(v), "mean_wall_ms": statistics.mean(v)} for k, v in sorted(by.items())}}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=256)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--freeze", action="store_true", help="gc.freeze() first, as explore's workers do")
    ap.add_argument("--json")
    a = ap.parse_args()
    load0 = os.getloadavg()
    rec = profile(a.starts, a.rounds, a.freeze)
    rec["frozen"] = a.freeze
    rec["load_before"] = load0
    print(f"Example 1, {a.starts} starts x {a.rounds} rounds{', heap frozen' if a.freeze else ''}, "
          f"load before {load0[0]:.2f}: "
          f"{rec['cpu_ms_per_start']:.2f} ms CPU per start")
    for k, v in rec["split_ms_per_start"].items():
        print(f"  {k:<16} {v:6.3f} ms  {100 * v / rec['cpu_ms_per_start']:5.1f} %")
    g = rec["gc"]
    print(f"  gc (inside the above): {', '.join(f'{x:.3f}' for x in g['ms_per_start_by_generation'])} ms by "
          f"generation, collections {g['collections']}, {g['objects_collected_per_start']:.0f} objects "
          f"collected per start, {g['objects_tracked']} tracked")
    for k, v in rec["by_stop"].items():
        print(f"  stop {k:<15} {v['starts']:4d} starts, {v['mean_wall_ms']:.2f} ms wall each")
    if a.json:
        Path(a.json).write_text(json.dumps(rec, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
