"""Multi-start throughput of ``natsynth explore``: starts per second, 1 and 2 workers, Dask's cost per task.

    python3 benchmarks/explore.py [--starts 256] [--batches 1,4,16,64] [--json out.json]

Example 1 (examples/fourbar_path.toml), Sobol starts as `natsynth explore` draws them (its default
poses, seed 0). Rows, all in one run, each timed as wall and CPU (``time.process_time``):

* in process, no Dask: ``work.solve_batch`` as before issue 28 (numpy, every start compiled:
  ``reuse=False``), numpy with the reused problem, the kernel as before (``reuse=False``) and the
  kernel with the reused problem (what explore runs); interleaved rounds, medians;
* the baseline of issue 28: a ProcessPool of K processes, scipy's ``lm`` (``max_nfev`` 200) on
  natsynth's own residual and analytic Jacobian per start, K = 1 and 2;
* Dask: a LocalCluster of K single-threaded processes (K = 1, 2) started and warmed (imports, the
  kernel, the compiled problem: ``Client.run`` on every worker) before any clock starts, each
  batch size of ``--batches``; the workers' CPU seconds;
* Dask's cost per task: 400 empty tasks (pipelined submit → result), tasks that ship the model,
  the box and 64 rows and do nothing (as objects, as explore's bytes, as scattered futures), and
  the fit of the 1-worker time per task over the batch size (its intercept is the overhead; the
  break-even batch keeps it ≤ 5 % of a task);
* worker start-up: the cluster's start, then the first ``Client.run`` (numba's import and its
  cached kernels, no compile: the cache is built in this process first);
* the line's judgement (``speedup_rounds``, the record's ``defaults``): a 1-worker and a 2-worker
  cluster up and warm at once, then ``--speedup-rounds`` interleaved rounds of every start at
  explore's own split (``task_bounds``: the task count a multiple of the workers), the 2-worker
  run also with the fixed-size tasks of before (the A/B of the split); per run the workers' CPU
  and the client's and schedulers' own CPU per start and the load; the median of the rounds'
  ratios; each round also every start once in this process (no Dask, the same rows, the
  thread's CPU), what a worker's CPU per start is measured against. ``--speedup-only``: these
  rounds and the in-process rows alone.

The machine load (``os.getloadavg``) is recorded before and after: on a shared 2-core machine a
2-worker speed-up below 2 says as much about the neighbours as about Dask; CPU time does not.
Nothing asserts on time.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cloudpickle  # noqa: E402
import numpy as np  # noqa: E402
from natsynth.synth.synthesis import load_spec  # noqa: E402

from natsynth.explore import work  # noqa: E402
from natsynth.explore.cluster import _call  # noqa: E402
from natsynth.explore.explore import default_batch, task_bounds  # noqa: E402
from natsynth.explore.starts import default_poses, sobol_starts, start_box, start_model  # noqa: E402

SPEC = ROOT / "examples" / "fourbar_path.toml"
MODES = {"numpy_before": ("numpy", False), "numpy": ("numpy", True), "kernel_before": ("compiled", False),
         "kernel": ("compiled", True)}


def _noop(*a) -> int:
    return len(a)


def _warm(model, box, rows) -> dict:
    """On a worker: imports, the kernel (numba from its cache), the model's compiled problem."""
    t0 = time.perf_counter()
    from natsynth.synth.solvers import compiled

    ok = compiled.ready(wait=True)
    t_kernel = time.perf_counter() - t0
    work.solve_batch(model, box, rows, 0, kernel="compiled")
    return {"kernel_load_s": t_kernel, "warm_s": time.perf_counter() - t0, "kernel": ok, "pid": os.getpid()}


def _cpu() -> float:
    return time.process_time()


def setup():
    model = load_spec(SPEC)
    box = start_box(model, 1.0, default_poses(model))
    return model, box


def in_process(model, box, rows, rounds: int) -> dict:
    """Seconds per start of every mode, interleaved rounds over the same rows, medians."""
    per: dict[str, dict[str, list[float]]] = {k: {"wall": [], "cpu": []} for k in MODES}
    exact: dict[str, int] = {}
    for _ in range(rounds):
        for name, (kernel, reuse) in MODES.items():
            n = len(rows) if kernel == "compiled" else max(4, len(rows) // 4)
            t0, c0 = time.perf_counter(), time.process_time()
            recs = work.solve_batch(model, box, rows[:n], 0, kernel=kernel, reuse=reuse)
            per[name]["wall"].append((time.perf_counter() - t0) / n)
            per[name]["cpu"].append((time.process_time() - c0) / n)
            exact[name] = sum(r["exact"] for r in recs)
    return {k: {"wall_s": statistics.median(v["wall"]), "cpu_s": statistics.median(v["cpu"]),
                "exact_of_first": exact[k]} for k, v in per.items()}


def _lm_batch(model, box, rows) -> list[bool]:
    """The baseline a user would write: each start compiled, scipy lm on natsynth's own residual and
    analytic Jacobian, max_nfev 200; solved = every residual ≤ 1e-9 size² (explore's ``exact``)."""
    from natsynth.synth.core.problem import Problem
    from scipy.optimize import least_squares

    out = []
    for row in rows:
        p = Problem.from_model(start_model(model, box, row))
        with np.errstate(all="ignore"):
            try:
                r = least_squares(p.residual, p.x0, jac=p.jacobian_dense, method="lm", max_nfev=200)
                size = work.size_of(p.coordinates(r.x)[model.precision_points[0]])
                out.append(bool(np.all(np.isfinite(r.fun)) and np.abs(r.fun).max() <= 1e-9 * size**2))
            except Exception:
                out.append(False)
    return out


def lm_pool(model, box, rows, procs: int, batch: int) -> dict:
    with ProcessPoolExecutor(procs) as ex:
        list(ex.map(_lm_batch, [model] * procs, [box] * procs, [rows[:1]] * procs))  # imports
        t0 = time.perf_counter()
        parts = list(ex.map(_lm_batch, [model] * len(rows[::batch]), [box] * len(rows[::batch]),
                            [rows[i:i + batch] for i in range(0, len(rows), batch)]))
        dt = time.perf_counter() - t0
    return {"procs": procs, "batch": batch, "seconds": dt, "starts_per_s": len(rows) / dt,
            "solved": sum(sum(p) for p in parts)}


#: --dask-defaults: clusters with Dask's own tick and system monitor (the A/B of cluster.LEAN)
_DASK_DEFAULTS = False


def _start_cluster(workers: int):
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    import dask

    from natsynth.explore.cluster import LEAN

    # as explore starts its cluster (cluster.LEAN); --dask-defaults: Dask's own periodic work but
    # the profiler (explore's settings before LEAN), the A/B of LEAN
    lean = {k: v for k, v in LEAN.items() if not _DASK_DEFAULTS or k == "distributed.worker.profile.enabled"}
    with dask.config.set(lean):
        cl = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                          silence_logs=50, env={v: "1" for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")})
    c = Client(cl)
    t_start = time.perf_counter() - t0
    return cl, c, t_start


def dask_rates(model, box, rows, workers: int, batches: list[int]) -> dict:
    """starts/s per batch size on a warm cluster of ``workers``; on 1 worker also the task costs."""
    cl, c, t_start = _start_cluster(workers)
    try:
        t0 = time.perf_counter()
        warm = c.run(_warm, model, box, rows[:2])
        out: dict = {"workers": workers, "cluster_start_s": t_start, "first_run_s": time.perf_counter() - t0,
                     "worker_kernel_load_s": [w["kernel_load_s"] for w in warm.values()], "by_batch": {}}
        # as explore submits them (cluster.run_tasks): model and box pickled once, as bytes
        blob = cloudpickle.dumps([model, box], protocol=5)
        solve = functools.partial(work.solve_batch, kernel="compiled")
        for b in batches:
            cpu0 = sum(c.run(_cpu).values())
            t0 = time.perf_counter()
            futs = [c.submit(_call, solve, blob, rows[i:i + b], i, pure=False) for i in range(0, len(rows), b)]
            res = c.gather(futs)
            dt = time.perf_counter() - t0
            cpu = sum(c.run(_cpu).values()) - cpu0
            out["by_batch"][b] = {"seconds": dt, "starts_per_s": len(rows) / dt, "tasks": len(futs),
                                  "worker_cpu_s_per_start": cpu / len(rows),
                                  "exact": sum(r["exact"] for p in res for r in p)}
        if workers == 1:
            out.update(_task_costs(c, model, box, rows))
    finally:
        c.close()
        cl.close()
    return out


def speedup_rounds(model, box, rows, rounds: int) -> dict:
    """The line's judgement (2 workers against 1 at explore's own split, :func:`task_bounds`):
    both clusters started and warmed before any clock (``_warm`` on every worker, then one untimed
    round of each run), then ``rounds`` rounds of every start, each run once a round, the order
    reversed every other round so a drift of the machine's load falls on all of them; per run the
    wall time, the workers' CPU, this process's CPU (the client and both schedulers: they share
    the 2 cores with the workers) and the load before it. The speed-up is the median of the
    rounds' ratios. ``w2_fixed``: 2 workers with fixed-size tasks of default_batch (the split
    before task_bounds: 13 tasks of 20 for 256 starts), the A/B of the split in the same rounds."""
    n = len(rows)
    runs = {"w1": (1, task_bounds(n, 1)), "w2": (2, task_bounds(n, 2)),
            "w2_fixed": (2, task_bounds(n, 2, default_batch(n, 2)))}
    clusters = {k: _start_cluster(k) for k in (1, 2)}
    blob = cloudpickle.dumps([model, box], protocol=5)      # as explore ships them (cluster.run_tasks)
    solve = functools.partial(work.solve_batch, kernel="compiled")
    per: dict[str, list[dict]] = {name: [] for name in runs}
    bare: list[float] = []
    try:
        for _, c, _ in clusters.values():
            c.run(_warm, model, box, rows[:2])
        for r in range(rounds + 1):                         # r = 0: the untimed round
            for name in (list(runs) if r % 2 else list(runs)[::-1]):
                k, bounds = runs[name]
                c = clusters[k][1]
                load = os.getloadavg()[0]
                cpu0, own0 = sum(c.run(_cpu).values()), time.process_time()
                t0 = time.perf_counter()
                res = c.gather([c.submit(_call, solve, blob, rows[i:j], i, pure=False) for i, j in bounds])
                dt = time.perf_counter() - t0
                own = time.process_time() - own0
                cpu = sum(c.run(_cpu).values()) - cpu0
                if r:
                    per[name].append({"seconds": dt, "starts_per_s": n / dt, "load_1min": load,
                                      "worker_cpu_ms_per_start": cpu / n * 1e3,
                                      "client_cpu_ms_per_start": own / n * 1e3,
                                      "exact": sum(x["exact"] for p in res for x in p)})
            if r:  # the same starts in this process, no Dask: what a worker's CPU per start is against
                c0 = time.thread_time()
                solve(model, box, rows, 0)
                bare.append((time.thread_time() - c0) / n * 1e3)
    finally:
        for cl, c, _ in clusters.values():
            c.close()
            cl.close()
    ratio = lambda a, b: [y["starts_per_s"] / x["starts_per_s"] for x, y in zip(per[a], per[b])]  # noqa: E731
    med = lambda name, key: statistics.median(x[key] for x in per[name])  # noqa: E731
    out = {"rounds": rounds, "ratios": ratio("w1", "w2"), "ratios_fixed_split": ratio("w1", "w2_fixed")}
    out["speedup_median"] = statistics.median(out["ratios"])
    out["speedup_median_fixed_split"] = statistics.median(out["ratios_fixed_split"])
    out["in_process_cpu_ms_per_start"] = statistics.median(bare)
    out["in_process_runs"] = bare
    for name, (k, bounds) in runs.items():
        out[name] = {"workers": k, "tasks": len(bounds), "largest_batch": max(j - i for i, j in bounds),
                     **{key: med(name, key) for key in per[name][0] if key != "exact"}, "runs": per[name]}
    return out


def _task_costs(c, model, box, rows) -> dict:
    c.gather([c.submit(_noop, i, pure=False) for i in range(50)])
    t0 = time.perf_counter()
    c.gather([c.submit(_noop, i, pure=False) for i in range(400)])
    empty = (time.perf_counter() - t0) / 400
    blob = cloudpickle.dumps([model, box], protocol=5)
    fm, fb = c.scatter(model, broadcast=True), c.scatter(box, broadcast=True)
    shipped = {}
    for name, args in (("objects", (model, box)), ("bytes", (blob,)), ("scattered", (fm, fb))):
        t0 = time.perf_counter()
        c.gather([c.submit(_noop, *args, rows[:64], i, pure=False) for i in range(200)])
        shipped[name] = (time.perf_counter() - t0) / 200 * 1e3
    # the bytes are what explore ships (cluster.run_tasks)
    return {"empty_task_ms": empty * 1e3, "shipping_task_ms": shipped["bytes"], "shipping_ms": shipped}


def fit_overhead(one: dict, bare: dict) -> dict:
    """Time per task = overhead + batch × per-start, least squares over the 1-worker batch sizes;
    and the break-even batch from the two direct measurements of the same run (an empty task's
    round trip with the shared bytes, the kernel's in-process wall time per start): the smallest
    batch whose overhead is ≤ 5 % of its solving. On a loaded machine the fit's intercept drowns
    in the noise (then 0); the direct one does not."""
    bs = sorted(one["by_batch"])
    t = [one["by_batch"][b]["seconds"] / one["by_batch"][b]["tasks"] for b in bs]
    n = [one["starts"] / one["by_batch"][b]["tasks"] for b in bs]
    slope, icpt = np.polyfit(n, t, 1)
    task_s, start_s = one["shipping_task_ms"] / 1e3, bare["kernel"]["wall_s"]
    return {"per_task_s": float(max(icpt, 0.0)), "per_start_s": float(slope),
            "break_even_batch": int(np.ceil(max(icpt, 0.0) / (0.05 * slope))) if slope > 0 else None,
            "direct": {"per_task_s": task_s, "per_start_s": start_s,
                       "break_even_batch": int(np.ceil(task_s / (0.05 * start_s)))}}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--starts", type=int, default=256)
    ap.add_argument("--batches", default="1,4,16,64")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--speedup-rounds", type=int, default=5, metavar="R",
                    help="interleaved 1-/2-worker rounds at explore's own split: the line's judgement")
    ap.add_argument("--speedup-only", action="store_true", help="only those rounds (and the in-process rows)")
    ap.add_argument("--dask-defaults", action="store_true",
                    help="clusters with Dask's own tick and system monitor, the profiler still off (LEAN's A/B)")
    ap.add_argument("--json")
    a = ap.parse_args()
    global _DASK_DEFAULTS
    _DASK_DEFAULTS = a.dask_defaults
    model, box = setup()
    rows = sobol_starts(box, a.starts, 0)
    # the batch `natsynth explore --workers K` picks for this many starts is always measured: the
    # 2-against-1 speed-up a user gets is the one at those defaults
    defaults = {k: default_batch(len(rows), k) for k in (1, 2)}
    batches = sorted({int(b) for b in a.batches.split(",")} | set(defaults.values()))
    load0, date = os.getloadavg(), time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    from natsynth.synth.solvers import compiled

    compiled.ready(wait=True)  # numba's cache built here, before any worker starts
    for kernel, reuse in MODES.values():
        work.solve_batch(model, box, rows[:2], 0, kernel=kernel, reuse=reuse)  # imports, caches
    bare = in_process(model, box, rows[:64], a.rounds)
    rounds = speedup_rounds(model, box, rows, a.speedup_rounds)
    rec = {"date_utc": date, "command": " ".join(["benchmarks/explore.py", *sys.argv[1:]]), "cores": os.cpu_count(),
           "load_before": load0, "starts": len(rows), "in_process": bare, "speedup_rounds": rounds,
           "dask_settings": "Dask's tick and system monitor (profiler off)" if a.dask_defaults else "cluster.LEAN"}
    # the line's verdict: the interleaved rounds at explore's own split (the batch sweep below
    # times one run per batch size, fixed-size tasks as --batch gives them)
    rec["defaults"] = {"batch_one": rounds["w1"]["largest_batch"], "batch_two": rounds["w2"]["largest_batch"],
                       "tasks_one": rounds["w1"]["tasks"], "tasks_two": rounds["w2"]["tasks"],
                       "one_starts_per_s": rounds["w1"]["starts_per_s"],
                       "two_starts_per_s": rounds["w2"]["starts_per_s"], "speedup": rounds["speedup_median"],
                       "from": "speedup_rounds: median of the rounds' ratios"}
    if not a.speedup_only:
        lm = [lm_pool(model, box, rows, k, 16) for k in (1, 2)]
        one = dask_rates(model, box, rows, 1, batches)
        two = dask_rates(model, box, rows, 2, batches)
        one["starts"] = two["starts"] = len(rows)
        rec.update({"lm_pool": lm, "dask_one": one, "dask_two": two, "fit": fit_overhead(one, bare)})
        rec.update(_legacy(rec, batches))
        r1, r2 = one["by_batch"][defaults[1]], two["by_batch"][defaults[2]]
        rec["batch_sweep_at_default_sizes"] = {"batch_one": defaults[1], "batch_two": defaults[2],
                                               "speedup": r2["starts_per_s"] / r1["starts_per_s"]}
    rec["load_after"] = os.getloadavg()
    _print(rec, batches)
    if a.json:
        Path(a.json).write_text(json.dumps(rec, indent=2, default=float) + "\n")
    return 0


def _legacy(rec: dict, batches: list[int]) -> dict:
    """The fields docs/explore.md's generator reads (benchmarks/docs.py gen_throughput): the largest
    batch's rates, the kernel's in-process s/start, one start per task (the smallest batch)."""
    b, b1 = max(batches), min(batches)
    one, two = rec["dask_one"], rec["dask_two"]
    r1 = {"workers": 1, "batch": b, **one["by_batch"][b], "empty_task_ms": one["empty_task_ms"],
          "one_start_per_task_s": one["by_batch"][b1]["seconds"] / rec["starts"] * b1}
    r2 = {"workers": 2, "batch": b, **two["by_batch"][b]}
    return {"bare_s_per_start": rec["in_process"]["kernel"]["wall_s"], "one": r1, "two": r2,
            "speedup": r2["starts_per_s"] / r1["starts_per_s"]}


def _print(rec: dict, batches: list[int]) -> None:
    f = lambda x: tuple(round(v, 2) for v in x)  # noqa: E731
    print(f"{rec['date_utc']}, {rec['cores']} cores, load (1, 5, 15 min) before {f(rec['load_before'])}, "
          f"after {f(rec['load_after'])}; Example 1, {rec['starts']} starts")
    for k, v in rec["in_process"].items():
        print(f"  in process {k:<14} {v['wall_s'] * 1e3:6.2f} ms/start wall ({1 / v['wall_s']:6.1f} starts/s), "
              f"{v['cpu_s'] * 1e3:6.2f} ms CPU ({1 / v['cpu_s']:6.1f} starts/s per core)")
    sr = rec["speedup_rounds"]
    for name in ("w1", "w2", "w2_fixed"):
        w = sr[name]
        print(f"  rounds, {name:<8} {w['tasks']:>2} tasks of <= {w['largest_batch']}: median "
              f"{w['starts_per_s']:6.1f} starts/s; CPU per start: workers {w['worker_cpu_ms_per_start']:.2f} ms, "
              f"client + schedulers {w['client_cpu_ms_per_start']:.2f} ms; load "
              f"{min(x['load_1min'] for x in w['runs']):.2f}-{max(x['load_1min'] for x in w['runs']):.2f}")
    print(f"  speed-up 2 vs 1 workers at explore's own split, {sr['rounds']} interleaved rounds: median "
          f"{sr['speedup_median']:.2f}x (rounds: {', '.join(f'{r:.2f}' for r in sr['ratios'])}; "
          f"aim >= 1.7x on an idle machine); with the fixed-size split before it: "
          f"{sr['speedup_median_fixed_split']:.2f}x")
    bare = sr["in_process_cpu_ms_per_start"]
    print(f"  the same starts in this process (no Dask), once a round: {bare:.2f} ms CPU per start; a worker's "
          f"CPU per start over it: 1 worker x{sr['w1']['worker_cpu_ms_per_start'] / bare:.2f}, "
          f"2 workers x{sr['w2']['worker_cpu_ms_per_start'] / bare:.2f}")
    if "dask_one" not in rec:
        return
    for r in rec["lm_pool"]:
        print(f"  ProcessPool {r['procs']} + scipy lm: {r['starts_per_s']:6.1f} starts/s, solved {r['solved']}")
    for d in (rec["dask_one"], rec["dask_two"]):
        print(f"  dask {d['workers']} worker(s): cluster start {d['cluster_start_s']:.2f} s, first run "
              f"{d['first_run_s']:.2f} s (kernel load {', '.join(f'{x:.2f}' for x in d['worker_kernel_load_s'])} s)")
        for b in batches:
            r = d["by_batch"][b]
            cpu = r["worker_cpu_s_per_start"] * 1e3
            print(f"    batch {b:>3}: {r['starts_per_s']:6.1f} starts/s, worker CPU {cpu:5.2f} ms/start, "
                  f"exact {r['exact']}")
    for b in batches:
        s = rec["dask_two"]["by_batch"][b]["starts_per_s"] / rec["dask_one"]["by_batch"][b]["starts_per_s"]
        print(f"  batch sweep (one run each, fixed-size tasks): speed-up at batch {b}: {s:.2f}x")
    o, fit = rec["dask_one"], rec["fit"]
    ship = ", ".join(f"{k} {v:.2f}" for k, v in o["shipping_ms"].items())
    print(f"  Dask per task: empty {o['empty_task_ms']:.2f} ms; model, box and 64 rows as {ship} ms; "
          f"fit over batches: {fit['per_task_s'] * 1e3:.2f} ms per task + {fit['per_start_s'] * 1e3:.2f} ms per start "
          f"-> break-even batch (overhead <= 5 %) {fit['break_even_batch']}; directly (task with the bytes "
          f"{fit['direct']['per_task_s'] * 1e3:.2f} ms / 5 % of {fit['direct']['per_start_s'] * 1e3:.2f} ms per start "
          f"in process): {fit['direct']['break_even_batch']}")


if __name__ == "__main__":
    sys.exit(main())


def refit(path: str) -> None:
    """Recompute a record's ``fit`` (after a change of :func:`fit_overhead`) from its own data."""
    rec = json.loads(Path(path).read_text())
    rec["fit"] = fit_overhead(rec["dask_one"], rec["in_process"])
    Path(path).write_text(json.dumps(rec, indent=2, default=float) + "\n")
