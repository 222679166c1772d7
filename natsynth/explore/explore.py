"""``natsynth explore``: a multi-start atlas of a spec's exact solutions, on Dask.

Starts (scrambled Sobol, :mod:`.starts`) are cut into batches, one Dask task each; every start is
solved by the spec's own strategy (:func:`synth.synthesis.synthesize`; every start on one
Gauss-Newton kernel, the compiled one when numba's cache of it is warm unless
``NATSYNTH_KERNEL=numpy``: :func:`run_kernel`), each start bound to the model's compiled problem in its worker
(:func:`.work.start_problem`); exact solutions are merged
(:mod:`.atlas`), each distinct one classified on a worker (:func:`.work.classify`), the best
``prove`` of them exported and traced in MuJoCo (:func:`.work.prove`). Every output file is
written into one output set (natsynth.outputset): ``--out`` shows the previous complete atlas or
the new one, never a mix.
"""

from __future__ import annotations

import functools
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from natsynth.output_files import write_json
from natsynth.synth.core.model import Model

from ..outputset import OutputSet
from ..provenance import provenance
from . import atlas, cluster, plots, work
from .starts import sobol_starts, start_box

#: Dask's cost per task, seconds: the intercept of the one-worker time per task over the batch
#: size (6.7 ms at load 0.6–1, benchmarks/explore_kernel.json "fit" "per_task_s"; an empty task's
#: round trip alone was 4.0 ms in the same run, "dask_one" "empty_task_ms")
TASK_OVERHEAD_S = 0.007
#: one start of Example 1 with the compiled kernel, seconds of CPU (7.0-8.0 ms measured at load
#: 11-15 in benchmarks/explore.py, "in_process" "kernel"; an idle machine is faster)
START_S = 0.007
#: the share of a task's time its overhead may take
OVERHEAD_SHARE = 0.05


def default_batch(n: int, workers: int) -> int:
    """Starts per task: at least enough that the task overhead is ≤ :data:`OVERHEAD_SHARE` of the
    task (TASK_OVERHEAD_S / (OVERHEAD_SHARE · START_S), 20 starts) unless that would leave a
    worker without a task; else ~8 tasks per worker (load balance, a lost worker's retry cheap),
    at most 64 starts (the progress bar moves, an interrupt loses little)."""
    w = max(workers, 1)
    least = math.ceil(TASK_OVERHEAD_S / (OVERHEAD_SHARE * START_S))
    balanced = min(64, math.ceil(n / (8 * w)))
    return max(1, balanced, min(least, math.ceil(n / w)))


def task_bounds(n: int, workers: int, batch: int | None = None) -> list[tuple[int, int]]:
    """``(first, stop)`` of every task's starts, in start order. ``batch`` given (``--batch``):
    tasks of exactly that many (the last holds the rest). Else :func:`default_batch` sets the
    size and the starts are split evenly (sizes differ by at most one) over a number of tasks that
    is a multiple of ``workers``: 256 starts in batches of 20 over 2 workers were 13 tasks, 7
    against 6 on the two workers, the last task alone capping the speed-up at 13/7 = 1.86 before
    any overhead; 14 tasks of 18-19 give each worker 7. At most ``workers`` − 1 tasks more than
    the default size makes: there, batches of 13/14 of it, the task overhead 8 % above
    OVERHEAD_SHARE's, where the lone last task cost a whole batch of the run's time."""
    if n <= 0:
        return []
    if batch:
        return [(i, min(i + batch, n)) for i in range(0, n, batch)]
    w = max(workers, 1)
    tasks = math.ceil(n / default_batch(n, w))
    tasks = min(n, w * math.ceil(tasks / w))
    return [(n * k // tasks, n * (k + 1) // tasks) for k in range(tasks)]


def run_kernel(kernel: str | None = None) -> str:
    """The Gauss-Newton kernel every start of this run uses, decided once, here, by the one rule
    (synth.solvers.compiled.wanted): ``kernel``, else ``NATSYNTH_KERNEL``, else ``auto`` —
    explore solves thousands of starts, the process the kernel is for (compiled.bulk's meaning
    of unset, without changing this process's environment). ``auto``: the kernel when numba's
    cache of it is warm (loaded here, before any worker starts, so no worker compiles), else
    numpy for this run and one background build for the next — a first-ever run pays no
    compile; ``compiled``: wait for it, compiling if need be; numba absent: numpy. The workers
    are told the answer, so every start of a run, on any worker, runs the same kernel and the
    atlas does not depend on timing."""
    from natsynth.synth.solvers import compiled

    choice = compiled.selected(kernel or os.environ.get("NATSYNTH_KERNEL") or "auto")
    return "compiled" if choice != "numpy" and compiled.wanted(choice) else "numpy"


def explore(model: Model, spec: str, out: str, starts: int, seed: int = 0, workers: int | None = None,
            scheduler: str | None = None, batch: int | None = None, prove: int = 3, spread: float = 1.0,
            merge_tol: float = 1e-6, poses: str = "shared", log=print) -> dict[str, Any]:
    """Run the atlas and write ``out`` (see the module docstring). Returns the summary dict."""
    box = start_box(model, spread, poses)
    rows = sobol_starts(box, starts, seed)
    out_p = Path(os.path.abspath(out))  # not resolve(): --out is a link to its current set
    t0 = time.perf_counter()
    kernel = run_kernel()
    solve = functools.partial(work.solve_batch, kernel=kernel)
    with cluster.client(workers, scheduler) as c:
        n_workers = len(c.scheduler_info()["workers"])
        t_up = time.perf_counter() - t0  # the kernel's load here and the cluster's start
        bounds = task_bounds(starts, n_workers, batch)
        b = max((j - i for i, j in bounds), default=0)      # the largest task's starts
        chunks = [(rows[i:j], i) for i, j in bounds]
        # the baseline: the spec solved from its own start, alongside the multi-start tasks
        base_fut = c.submit(solve, model, _identity_box(), np.zeros((1, 0)), -1, pure=False)
        res = cluster.run_tasks(c, solve, chunks, "explore: starts", [len(ch[0]) for ch in chunks],
                                shared={"model": model, "box": box})
        records = [r for part in res for r in part]
        base = base_fut.result()[0]
        t_solve = time.perf_counter() - t0
        sols, which = atlas.merge(records, merge_tol)
        flags = cluster.run_tasks(c, work.classify, [(s.design, s.coordinates) for s in sols],
                                  "explore: classify", shared={"model": model}) if sols else []
        for s, f in zip(sols, flags):
            s.flags = f
        in_start_order = list(sols)
        sols = atlas.order(sols, model)
        atlas.name_mirrors(sols, model, merge_tol)
        best = [s for s in sols if _provable(model)][:prove]
        # every file goes into one output set (natsynth.outputset): --out shows the previous
        # complete atlas or this one, whatever stops the run
        with OutputSet(out_p, info={"spec": str(Path(spec).resolve()), "command": "explore"}) as oset:
            stage = oset.path
            prov = provenance(spec)
            proofs = cluster.run_tasks(c, work.prove, [(s.design, s.coordinates, str(stage), prov) for s in best],
                                       "explore: MuJoCo proofs", shared={"model": model}) if best else []
            for sol, p in zip(best, proofs):
                sol.proof = p["proof"]
                d = stage / "proofs" / f"solution_{sol.id}"
                d.mkdir(parents=True)
                (d / "model.xml").write_text(p["xml"], encoding="utf-8")
                write_json(d / "proof.json", {"solution": sol.id, "design": sol.design, "provenance": prov,
                                              **p["proof"]})
            summary = _write(stage, model, spec, records, sols, in_start_order, which, base, seed, starts, b,
                             n_workers, time.perf_counter() - t0, t_solve, poses, {"kernel": kernel, "startup_s": t_up})
            from ..report_html import write_explore

            write_explore(stage, model.name, summary)
    _print(summary, sols, log)
    return summary


def _identity_box():
    from .starts import StartBox

    return StartBox(np.zeros(0), np.zeros(0), [], 1.0)


def _provable(model: Model) -> bool:
    return model.meta.get("drive", {}).get("kind") == "crank" and bool(model.meta.get("body"))


def _write(stage: Path, model, spec, records, sols, in_start_order, which, base, seed, starts, batch,
           n_workers, elapsed, t_solve, poses, facts) -> dict[str, Any]:
    baseline = base["design"] if base.get("accepted") else None
    from natsynth.validate.tables import write_table_text

    prov = provenance(spec)
    write_table_text(stage / "solutions.csv", atlas.solutions_csv(sols, model, baseline), provenance=prov,
                     about=f"natsynth explore of {model.name}: one row per distinct solution")
    disc = atlas.discovery(which, in_start_order)
    write_table_text(stage / "discovery.csv", atlas.discovery_csv(disc), provenance=prov,
                     about=f"natsynth explore of {model.name}: distinct solutions after every start")
    plots.atlas_png(sols, model, str(stage / "atlas.png"))
    n_acc = sum(r["accepted"] for r in records)
    errors = [r for r in records if r["status"] == "error"]
    base_row = next((s.id for s in sols if baseline and atlas.baseline_distance(s, baseline) <= 1e-6), None)
    summary = {
        "spec": str(Path(spec).resolve()), "provenance": prov, "seed": seed, "starts": starts, "poses": poses,
        "accepted": n_acc, "exact": sum(r["exact"] for r in records),
        "least_squares_minima": n_acc - sum(r["exact"] for r in records),
        "errors": len(errors), "error_messages": sorted({r["message"] for r in errors})[:10],
        "distinct_solutions": len(sols), "defect_free": sum(s.defect_free for s in sols),
        "baseline": {"solution": base_row, "accepted": bool(base.get("accepted")),
                     "exact": bool(base.get("exact")), "design": baseline},
        "discovery": [list(r) for r in disc if r[0] in _checkpoints(starts)],
        "proofs": {s.id: s.proof["ok"] for s in sols if s.proof is not None},
    }
    # run facts that legitimately differ between runs go to run.json, not into the atlas itself
    (stage / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    write_json(stage / "run.json", {"workers": n_workers, "batch": batch, "elapsed_s": elapsed, "solve_s": t_solve,
                                    "starts_per_s": starts / max(t_solve, 1e-9), **facts,
                                    # the rate once the workers are up (solve_s less the start-up)
                                    "starts_per_s_running": starts / max(t_solve - facts["startup_s"], 1e-9),
                                    "kernels_ran": sorted({str(r.get("kernel")) for r in records
                                                           if r["status"] != "error"})})
    summary["_elapsed"], summary["_workers"] = elapsed, n_workers
    return summary


def _checkpoints(n: int) -> set[int]:
    pts = {n}
    k = 1
    while k < n:
        pts.add(k)
        k *= 2
    return pts


def _print(summary: dict[str, Any], sols, log) -> None:
    log(f"natsynth explore: {summary['starts']} starts (seed {summary['seed']}, {summary['_workers']} workers, "
        f"{summary['_elapsed']:.1f} s): {summary['accepted']} accepted, {summary['exact']} exact, "
        f"{summary['errors']} raised")
    log(f"  distinct exact solutions: {summary['distinct_solutions']}; defect-free for the declared input: "
        f"{summary['defect_free']}")
    b = summary["baseline"]
    log("  baseline (the spec's own start): " + (
        f"solution #{b['solution']}" if b["solution"] else
        "exact, but no start found it" if b["exact"] else
        "accepted, not exact" if b["accepted"] else "not accepted"))
    log("  discovery (starts: distinct): " + ", ".join(f"{a}: {d}" for a, d, _ in summary["discovery"]))
    for s in sols:
        d0 = (s.flags.get("drives") or [{}])[0]
        other = "; ".join(f"{d['drive']} {'+'.join(d['defects']) or 'ok'}" for d in s.flags.get("drives", [])[1:])
        proof = "" if s.proof is None else f"  MuJoCo {'PASS' if s.proof['ok'] else 'FAIL'}"
        log(f"  #{s.id:<3} ×{s.count:<5} {'+'.join(d0.get('defects', [])) or 'defect-free':<22} "
            f"{s.flags.get('grashof', 'n/a'):<28} μmin {s.flags.get('min_transmission_deg', math.nan):6.2f}°  "
            f"other input: {other or 'n/a'}{proof}" + (f"  (mirror of #{s.mirror_of})" if s.mirror_of else ""))
    log(f"DEFECT-FREE: {summary['defect_free']} of {summary['distinct_solutions']} distinct exact solutions")
    log(f"  method multistart (poses {summary['poses']}): the list is what the starts found, not certified "
        f"complete (a spec of a known family: --method homotopy lists every isolated solution)")
