# ruff: noqa: B023  (the timed closures are called at once inside measure(), in the loop body)
"""natsynth benchmarks: one command, a table on stdout and a JSON file.

    python3 benchmarks/run.py [--quick] [--json out.json] [--repeats K] [--only GROUP ...]

Every speed figure is a ratio against a baseline measured in the same run, from the median of
several repeats after a warm-up run (``time.perf_counter``); the spread printed is
(max − min) / median over the repeats. Nothing here asserts on time: targets are printed as
PASS/MISS next to the measurements. See benchmarks/README.md for what each row means.

``--src DIR`` measures the ``synth`` found in DIR instead of this checkout's (e.g. an export of an
older commit, to get before/after figures); groups that need code DIR lacks say so.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
SRC = ROOT  # where synth is imported from (--src)


# --- timing ----------------------------------------------------------------------------------------
def measure(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> tuple[dict[str, float], Any]:
    """Median, min, max and relative spread of ``repeats`` timed calls after ``warmup`` calls."""
    out = None
    for _ in range(warmup):
        out = fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    ts.sort()
    med = ts[len(ts) // 2] if len(ts) % 2 else 0.5 * (ts[len(ts) // 2 - 1] + ts[len(ts) // 2])
    return {"median_s": med, "min_s": ts[0], "max_s": ts[-1], "repeats": len(ts),
            "spread": (ts[-1] - ts[0]) / med if med > 0 else 0.0}, out


class Table:
    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []
        self.targets: list[dict[str, Any]] = []

    def row(self, group: str, case: str, **kw: Any) -> dict[str, Any]:
        r = {"group": group, "case": case, **kw}
        self.rows.append(r)
        print(_fmt_row(r), flush=True)
        return r

    def target(self, name: str, measured: float | None, limit: float, unit: str,
               better: str = "lower", note: str = "") -> None:
        if measured is None or not math.isfinite(measured):
            verdict = "N/A"
        elif better == "lower":
            verdict = "PASS" if measured <= limit else "MISS"
        else:
            verdict = "PASS" if measured >= limit else "MISS"
        self.targets.append({"target": name, "measured": measured, "limit": limit, "unit": unit,
                             "better": better, "verdict": verdict, "note": note})


def _t(s: float | None) -> str:
    if s is None or not math.isfinite(s):
        return "-"
    if s < 1e-3:
        return f"{s * 1e6:.0f} µs"
    if s < 1.0:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.3f} s"


def _fmt_row(r: dict[str, Any]) -> str:
    t = r.get("time")
    b = r.get("baseline_time")
    s = f"  {r['group']:<9} {r['case']:<52}"
    if r.get("status") == "not available":
        return s + f" not available yet ({r.get('note', '')})"
    if r.get("status") == "error":
        return s + f" ERROR: {r.get('note', '')}"
    s += f" {_t(t['median_s']) if t else '-':>10}"
    s += f" ±{t['spread'] * 100:3.0f}%" if t else "      "
    if b:
        s += f"  base {_t(b['median_s']):>10}  ×{b['median_s'] / t['median_s']:.1f}"
    if "extra" in r:
        s += f"  {r['extra']}"
    return s


# --- hand-written models (plain Python over a flat vector; no natsynth objects) ---------------------
def fourbar_flat():
    """Example 1 as a user would write it for scipy: x = [x1 y1 x2 y2 at P1..P5, L1A, L12, L2B,
    L13, L23, W], 30 residuals (paper eqs 1-3, 34)."""
    import numpy as np

    P = np.array([[4.0, 8.0], [4.5, 10.0], [5.0, 11.5], [5.5, 11.0], [6.0, 10.0]])
    A, B = np.array([0.0, 0.0]), np.array([10.0, 0.0])
    x0 = np.concatenate([np.tile([3.0, 10.0, 8.0, 12.0], 5),
                         [10.44, 5.39, 12.17, 2.24, 5.66, -12.0]])

    def residual(x):
        L1A, L12, L2B, L13, L23, W = x[20:]
        out = []
        for i in range(5):
            r1, r2, r3 = x[4 * i:4 * i + 2], x[4 * i + 2:4 * i + 4], P[i]
            out += [(r1 - A) @ (r1 - A) - L1A ** 2, (r2 - r1) @ (r2 - r1) - L12 ** 2,
                    (B - r2) @ (B - r2) - L2B ** 2, (r3 - r1) @ (r3 - r1) - L13 ** 2,
                    (r3 - r2) @ (r3 - r2) - L23 ** 2,
                    (r2[0] - r1[0]) * (r3[1] - r1[1]) - (r2[1] - r1[1]) * (r3[0] - r1[0]) - W]
        return np.array(out)

    return x0, residual, ["L1A", "L12", "L2B", "L13", "L23", "W"]


def fd_baseline(residual, x0, method: str):
    """scipy least_squares with a dense 2-point finite-difference Jacobian."""
    from scipy.optimize import least_squares

    tol = 1e-12
    return least_squares(residual, x0, jac="2-point", method=method, ftol=tol, xtol=tol,
                         gtol=tol, max_nfev=20000)


# --- groups ------------------------------------------------------------------------------------------
def _path() -> str:
    """Which Gauss-Newton path the synthesis rows time: NATSYNTH_KERNEL as this run has it (unset:
    numpy, the default of a one-shot solve; benchmarks/kernel.py times the compiled kernel)."""
    k = os.environ.get("NATSYNTH_KERNEL")
    return "numpy path" if k in (None, "", "numpy") else f"NATSYNTH_KERNEL={k}"


def group_synthesis(tab: Table, reps: int, quick: bool) -> None:
    """natsynth against every scipy baseline of :mod:`benchmarks.baselines`, same compiled
    problem, same run; the headline ratios use the best *converged* baseline only."""

    from natsynth.synth import load_spec, synthesize
    from natsynth.synth.core.problem import Problem
    from natsynth.synth.solvers.front import solve
    from natsynth.synth.spec.load import solver_options

    if str(ROOT) not in sys.path:
        sys.path.append(str(ROOT))
    from benchmarks.baselines import best, interleaved, rerun, run_baselines

    cases = [("Example 1 four-bar", "fourbar_path.toml"),
             ("Example 2 wiper stage 1", "wiper_linkage1.toml"),
             ("Example 2 wiper stage 2", "wiper_linkage2.toml"),
             ("five-link, paper formulation", "five_link.toml")]
    for label, fname in cases:
        spec = EXAMPLES / fname
        if not spec.exists():
            tab.row("synthesis", label, status="not available", note=f"{fname} missing")
            continue
        model = load_spec(spec)
        opts = solver_options(model)
        opts = {k: v for k, v in opts.items() if k != "method"}
        problem = Problem.from_model(model)
        label = f"{label} ({problem.m} eq, {problem.nx} unk)"
        t_syn, _ = measure(lambda: synthesize(model, **opts), reps)
        # what a user calls on a compiled problem: synthesize() (solved in characteristic units,
        # synth/solvers/scaling.py; the scaled problem is compiled once and kept on the problem)
        t, r = measure(lambda: synthesize(problem, **opts), reps)
        t_raw, r_raw = measure(lambda: solve(problem, **opts), reps)
        tab.row("synthesis", f"{label} natsynth synthesize (compiled)", time=t, iterations=r.iterations,
                objective=r.objective_final, status_natsynth=r.status_name,
                synthesize_time=t_syn,
                extra=f"it {r.iterations}, ΦᵀΦ {r.objective_final:.1e}; synthesize(model) incl. "
                      f"compile {_t(t_syn['median_s'])}; unscaled solve(problem) "
                      f"{_t(t_raw['median_s'])}, it {r_raw.iterations}")
        # the same solve with every kind on its own numpy code (no fused kernel): what the
        # fused evaluation of synth/core/fused.py buys, in the same run
        from natsynth.synth.core.problem import Problem

        plain = Problem.from_model(model, fuse=False)
        t_plain, r_plain = measure(lambda: synthesize(plain, **opts), reps)
        tab.row("synthesis", f"{label} natsynth solve, kinds unfused", time=t_plain,
                iterations=r_plain.iterations, objective=r_plain.objective_final,
                extra=f"it {r_plain.iterations}, ΦᵀΦ {r_plain.objective_final:.1e}; fused ×"
                      f"{t_plain['median_s'] / t['median_s']:.2f} faster")
        design = r.x[problem.layout.n_q:]  # the free design variables, natsynth's order
        rows = run_baselines(problem, design, measure, max(1, min(reps, 3)))
        for b in rows:
            case = f"  vs {b['method']} {b['jac']}"
            if "error" in b:
                tab.row("synthesis", case, status="error", note=b["error"])
                continue
            # a non-converged baseline is printed without a ratio
            tab.row("synthesis", case, time=b["time"],
                    extra=f"{b['label']}, nfev {b['nfev']}, ΦᵀΦ {b['objective']:.1e}, |Δdesign| "
                          f"{b['design_max_abs_diff']:.1e}"
                          + (f", natsynth ×{b['time']['median_s'] / t['median_s']:.2f} faster"
                             if b["converged"] else ""),
                    baseline=b)
        top, top_an, lm_an = best(rows), best(rows, analytic_only=True), \
            best(rows, analytic_only=True, method="lm")
        tab.row("synthesis", f"{label} headline", time=t,
                baseline_time=top["time"] if top else None,
                best_converged=top and f"{top['method']} {top['jac']}",
                best_converged_analytic=top_an and f"{top_an['method']} {top_an['jac']}",
                extra=("best converged baseline: " + (f"{top['method']} {top['jac']}" if top else
                                                      "none converged"))
                + (f"; best analytic {top_an['method']} {top_an['jac']} "
                   f"×{top_an['time']['median_s'] / t['median_s']:.2f}" if top_an else ""))
        # the ratios of the targets from interleaved pairs (natsynth, baseline, natsynth, …)
        ref = top_an if "paper formulation" in label else lm_an
        pair = interleaved(lambda: synthesize(problem, **opts), rerun(problem, ref), max(reps, 5)) \
            if ref else None
        if pair:
            tab.row("synthesis", f"{label} interleaved vs {ref['method']} {ref['jac']}",
                    interleaved=pair,
                    extra=f"natsynth {_t(pair['a_median_s'])} / baseline {_t(pair['b_median_s'])}: "
                          f"ratio {pair['ratio_median']:.2f} ({pair['ratio_min']:.2f}-"
                          f"{pair['ratio_max']:.2f}, {pair['pairs']} pairs)", time=None)
        if "paper formulation" in label:
            tab.target(f"five-link paper formulation median time (synthesize, {_path()})",
                       (pair["a_median_s"] if pair else t["median_s"]) * 1e3, 2.5, "ms")
            tab.target(f"five-link ≥ 3× faster than best converged analytic-Jacobian baseline ({_path()})",
                       pair["ratio_median"] if pair else None, 3.0, "×",
                       "higher", note=top_an and f"{top_an['method']} {top_an['jac']}")
        else:
            tab.target(f"{label.split(' (')[0]} faster than scipy lm with analytic Jacobian ({_path()})",
                       pair["ratio_median"] if pair else None, 1.0, "×",
                       "higher", note="" if lm_an else "lm analytic did not converge")


def group_motion(tab: Table, reps: int, quick: bool) -> None:
    from natsynth.synth.core.problem import Problem
    try:
        from natsynth.synth.strategies.motion import synthesize_on_motion
        from natsynth.synth.synthesis import motion_check
    except ImportError as e:
        tab.row("motion", "five-link motion-valid", status="not available", note=str(e))
        tab.target("motion-valid five-link ≤ 0.15 s (issue 12)", None, 0.15, "s")
        return
    from natsynth.synth import load_spec

    first = True
    for name in ("five_link_motion.toml", "five_link_curve.toml"):
        spec = EXAMPLES / name
        if not spec.exists():
            tab.row("motion", name, status="not available", note="spec missing")
            continue
        model = load_spec(spec)
        n = max(2, reps // 2) if name.endswith("curve.toml") else reps
        try:
            t, r = measure(lambda: synthesize_on_motion(model, motion_check=motion_check), n)
        except Exception as e:  # a colleague's module in progress
            tab.row("motion", name, status="error", note=f"{type(e).__name__}: {e}")
            continue
        # baseline: the plain synthesis of the same spec (one solve, spec poses, no check)
        from natsynth.synth.solvers.front import solve

        tb, rb = measure(lambda: solve(Problem.from_model(model), method="gn"), n)
        st = r.strategy
        ok = st.ok
        tab.row("motion", f"{name} motion strategy", time=t, baseline_time=tb,
                accepted=bool(r.accepted), motion_ok=ok,
                time_synthesis=st.time_synthesis, time_check=st.time_check,
                stages=len(st.stages), iterations=r.iterations,
                extra=f"stages {len(st.stages)}, accepted {r.accepted}, motion ok {ok}; "
                      f"base = one plain solve (×<1: the extra work)")
        if first:
            tab.target("motion-valid five-link (five_link_motion.toml) ≤ 0.15 s warm (issue 12)", t["median_s"],
                       0.15, "s")
            first = False


def _scaled_problem(N: int, poses):
    """The N-point five-link as benchmarks/fivelink.py builds it, with one minimum-change row per
    design variable (``at`` one precision point; without it a design-only row repeats at every
    point), weight 1e-3·√N so the balance between the N target poses and the design change is
    the same at every N (= weight 1e-3 repeated at each precision point): (model, problem,
    build s, compile s, build CPU s, compile CPU s)."""
    from natsynth.synth.core.problem import Problem

    from benchmarks import fivelink

    t0, c0 = time.perf_counter(), time.process_time()
    model = fivelink.scaled_model(N, poses)
    for k in list(model.design):
        model.add("anchor", design=k, weight=1e-3 * math.sqrt(N), at=[model.precision_points[0]])
    t1, c1 = time.perf_counter(), time.process_time()
    problem = Problem.from_model(model)
    t2, c2 = time.perf_counter(), time.process_time()
    return model, problem, t1 - t0, t2 - t1, c1 - c0, c2 - c1


def _scaled_solve(problem, kernel: str):
    """``solve(problem)`` under ``kernel`` and, when the result's rank report was skipped for size
    (``rank_report``'s ``max_block``), the block rank report at this size too — the verdict the
    acceptance line counts: (result, rank report)."""
    from natsynth.synth import solve
    from natsynth.synth.solvers.result import rank_report

    was = os.environ.get("NATSYNTH_KERNEL")
    os.environ["NATSYNTH_KERNEL"] = kernel
    try:
        r = solve(problem, method="gn")
    finally:
        if was is None:
            os.environ.pop("NATSYNTH_KERNEL", None)
        else:
            os.environ["NATSYNTH_KERNEL"] = was
    rank = r.rank if r.rank.rank is not None else rank_report(problem, r.x, max_block=10**12)
    return r, rank


def _kernels_for_scaling() -> list[str]:
    """numpy, and the compiled kernels when numba is there (loaded here, untimed: numba's import
    and cache load are a once-per-process cost, measured by benchmarks/kernel.py)."""
    from natsynth.synth.solvers import blocks, compiled

    ok = blocks.kernel("compiled") is not None and compiled.ready(wait=True)
    return ["numpy", "compiled"] if ok else ["numpy"]


def _mib(b: float | None) -> str:
    return "-" if b is None else f"{b / 2**20:.0f}"


def _job_memory(N: int, poses, kernel: str, quick: bool) -> tuple[int, dict]:
    """The whole job's memory at N (benchmarks/jobmem.py): tracemalloc's peak over build +
    compile + solve + rank in one run here, and a subprocess's peak RSS above its post-import
    baseline; (0, {}) for the small sizes of a quick run."""
    from benchmarks import jobmem

    if quick and N <= 1000:
        return 0, {}
    traced = jobmem.traced_peak(lambda: _scaled_solve(_scaled_problem(N, poses)[1], kernel))
    return traced, jobmem.rss_peak(N, kernel, SRC)


def scaling_repeats(N: int, reps: int) -> int:
    """How many times group_scaling times size N: ``reps`` up to 300 points, fewer above, 3 at the
    largest (fewer only when ``--repeats`` asks for fewer) — the acceptance reads medians, and a single
    N = 10,000 run on this shared VM read 1.93 s and 2.65 s in two records ten minutes apart (the
    same code, load 0.7-1.0)."""
    if N <= 300:
        return reps
    return max(min(reps, 3), reps // 2) if N <= 1000 else min(reps, 3)


def group_scaling(tab: Table, reps: int, quick: bool, sizes: list[int]) -> None:
    """The five-link with N precision points: build + compile + solve (+ the rank report at the
    sizes where solve() skips it), numpy and the compiled block kernel interleaved, wall and CPU
    time, the whole job's peak memory (benchmarks/jobmem.py: traced and RSS), the load."""
    import numpy as np

    if str(ROOT) not in sys.path:
        sys.path.append(str(ROOT))
    from benchmarks import fivelink

    kernels = _kernels_for_scaling()
    per_n: dict[tuple[str, int], float] = {}
    for N in sizes:
        poses = fivelink.travel_poses(np.linspace(-0.1, 0.1, N))  # the targets' data, not timed
        load0 = os.getloadavg()[0]
        n_rep = scaling_repeats(N, reps)
        # build and compile as the solve is timed: the median of n_rep fresh ones (the first in
        # the process also pays once-per-process costs — the kinds' traced templates, first
        # calls — which a single timing charged to whichever N ran first; it is kept in the row)
        _, problem, *first = _scaled_problem(N, poses)
        bc = [first] + [_scaled_problem(N, poses)[2:] for _ in range(n_rep - 1)]
        build_s, compile_s, build_cpu, compile_cpu = (sorted(col)[len(col) // 2] for col in zip(*bc))
        for k in kernels:  # warm-up (numba's cache load, the structure's one-time set-up)
            if N <= 1000:
                _scaled_solve(problem, k)
        times: dict[str, list[tuple[float, float]]] = {k: [] for k in kernels}
        out = {}
        for _ in range(n_rep):  # interleaved: numpy, kernel, numpy, ...
            for k in kernels:
                t, c = time.perf_counter(), time.process_time()
                out[k] = _scaled_solve(problem, k)
                times[k].append((time.perf_counter() - t, time.process_time() - c))
        for k in kernels:
            ts = sorted(w for w, _ in times[k])
            cs = sorted(c for _, c in times[k])
            med, cpu = ts[len(ts) // 2], cs[len(cs) // 2]
            t = {"median_s": med, "min_s": ts[0], "max_s": ts[-1], "repeats": len(ts),
                 "spread": (ts[-1] - ts[0]) / med if med > 0 else 0.0}
            r, rank = out[k]
            mem_traced, rss = _job_memory(N, poses, k, quick)
            mem = max(mem_traced, rss.get("rss_peak_bytes", 0))
            total, total_cpu = build_s + compile_s + med, build_cpu + compile_cpu + cpu
            per_n[(k, N)] = total / N
            tab.row("scaling", f"five-link N={N} {k} ({problem.m} eq, {problem.nx} unk)", time=t,
                    N=N, kernel=k, m=problem.m, nx=problem.nx, iterations=r.iterations,
                    status_natsynth=r.status_name, objective=r.objective_final, accepted=bool(r.accepted),
                    peak_memory_bytes=mem, traced_job_peak_bytes=mem_traced, rss_job=rss,
                    time_per_N_s=total / N, rank=rank.rank,
                    rank_in_solve=r.rank.rank is not None, build_s=build_s, compile_s=compile_s,
                    build_first_s=first[0], compile_first_s=first[1], build_repeats=len(bc),
                    solve_s=med, total_s=total, build_cpu_s=build_cpu, compile_cpu_s=compile_cpu,
                    solve_cpu_s=cpu, total_cpu_s=total_cpu, load=[load0, os.getloadavg()[0]],
                    extra=f"build {_t(build_s)}, compile {_t(compile_s)}, total {_t(total)} (CPU "
                          f"{_t(total_cpu)}), it {r.iterations}, rank {rank.rank}"
                          f"{'' if r.rank.rank is not None else ' (+rank)'}, {mem / 2**20:.0f} MiB (traced "
                          f"{mem_traced / 2**20:.0f}, RSS {_mib(rss.get('rss_peak_bytes'))}), "
                          f"{total / N * 1e3:.3f} ms/N, load {load0:.1f}")
    best = kernels[-1]
    if (best, 10000) in per_n:
        tab.target(f"scaling N=10000 build + compile + solve + rank ≤ 3 s ({best})",
                   per_n[(best, 10000)] * 10000, 3.0, "s")
        row = [x for x in tab.rows if x.get("N") == 10000 and x.get("kernel") == best][-1]
        tab.target(f"scaling N=10000 whole-job peak memory ≤ 300 MiB ({best})",
                   row["peak_memory_bytes"] / 2**20, 300.0, "MiB",
                   note="the larger of traced and RSS above the imports, one whole job: benchmarks/jobmem.py")
    flat = [per_n[(best, N)] for N in sizes if 100 <= N <= 10000]
    if len(flat) >= 2:
        tab.target(f"scaling (build+compile+solve)/N flat within 1.5× (N=100..10000, {best})",
                   max(flat) / min(flat), 1.5, "× (max/min of time/N)")


def group_sweeps(tab: Table, reps: int, quick: bool) -> None:
    import numpy as np
    from scipy.optimize import least_squares

    if str(ROOT) not in sys.path:
        sys.path.append(str(ROOT))
    from natsynth.synth import Analysis, Drive, load_spec, synthesize
    from natsynth.synth.spec.load import solver_options

    from benchmarks import fivelink

    cases = []
    an5 = fivelink.original_analysis()
    q5, _ = an5.solve(0.0, an5.q0)
    cases.append(("five-link original, travel ±0.1 m", an5, q5, 0.0, (-0.1, 0.1)))
    m1 = load_spec(EXAMPLES / "fourbar_path.toml")
    r1 = synthesize(m1, **solver_options(m1))
    pose = r1.coordinates["1"]
    an4 = Analysis(m1, r1.design, pose, Drive.from_meta(m1.meta["drive"]))
    v4 = an4.drive.value(pose)
    # Example 1's design meets a limit position just below precision point 1's crank angle
    cases.append(("four-bar Example 1 crank, P1 + 0..15°", an4, an4.q0.copy(), v4,
                  (v4, v4 + math.radians(15))))
    for label, an, q0, v0, (lo, hi) in cases:
        for K in (41, 1001):
            if quick and K == 1001 and "four-bar" in label:
                continue
            vals = np.linspace(lo, hi, K)
            up, down = vals[vals >= v0], vals[vals < v0][::-1]

            def run():
                a = an.sweep(up, q_start=q0, value_start=v0)
                b = an.sweep(down, q_start=q0, value_start=v0) if down.size else None
                return a, b

            t, (a, b) = measure(run, reps if K == 41 else max(3, reps // 2))
            complete = a.complete and (b is None or b.complete)
            p = an.problem

            def run_base():  # warm-started scipy least_squares per point, FD Jacobian
                qs = []
                for seq in (up, down):
                    q = q0.copy()
                    for v in seq:
                        an.set_drive(v)
                        q = least_squares(p.residual, q, jac="2-point", method="lm",
                                          xtol=1e-12, ftol=1e-12, gtol=1e-12).x
                        qs.append(q)
                an.set_drive(v0)
                return qs

            tb, qb = measure(run_base, max(1, (reps if K == 41 else 1)))
            qn = np.concatenate([a.q[a.ok]] + ([b.q[b.ok]] if b is not None else []))
            # the same sweep with the batched corrector off (synth.analysis.kinematics.BATCH_MIN): the
            # sequential continuation of round 1, for the speed-up and the agreement
            import natsynth.synth.analysis.kinematics as kin

            batch_min, kin.BATCH_MIN = kin.BATCH_MIN, 10**9
            try:
                ts, (sa, sb) = measure(run, max(1, (reps if K == 41 else 1)))
            finally:
                kin.BATCH_MIN = batch_min
            qs_seq = np.concatenate([sa.q[sa.ok]] + ([sb.q[sb.ok]] if sb is not None else []))
            dseq = float(np.max(np.abs(qn - qs_seq))) if len(qn) == len(qs_seq) else math.nan
            diff = float(np.max(np.abs(qn - np.array(qb)))) if len(qn) == len(qb) else math.nan
            tab.row("sweep", f"{label}, {K} values", time=t, baseline_time=tb, points=K,
                    complete=complete, max_abs_diff_vs_baseline=diff,
                    points_per_s=K / t["median_s"], sequential_time=ts,
                    max_abs_diff_vs_sequential=dseq,
                    extra=f"{K / t['median_s']:.0f} pts/s, complete {complete}, "
                          f"|Δq| vs base {diff:.1e}; sequential {_t(ts['median_s'])} "
                          f"(×{ts['median_s'] / t['median_s']:.1f}), |Δq| vs sequential {dseq:.1e}")
            if K == 1001 and "five-link" in label:
                tab.target("solver sweep of the five-link ≥ 20,000 points/s (1001 values)",
                           K / t["median_s"], 20000, "points/s", "higher")
            _sweep_kernel_row(tab, label, K, an, up, down, q0, v0, reps if K == 41 else max(5, reps), tb)


def _interleaved(fns: dict[str, Callable[[], Any]], repeats: int) -> dict[str, dict[str, float]]:
    """Wall and CPU time (time.process_time) of each of ``fns``, called in turn ``repeats`` times
    after one warm-up each (so a change of load falls on all alike): median, min, max, spread."""
    for f in fns.values():
        f()
    wall: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            t, c = time.perf_counter(), time.process_time()
            f()
            cpu[k].append(time.process_time() - c)
            wall[k].append(time.perf_counter() - t)
    out = {}
    for k in fns:
        ts = sorted(wall[k])
        med = ts[len(ts) // 2]
        out[k] = {"median_s": med, "min_s": ts[0], "max_s": ts[-1], "repeats": len(ts),
                  "spread": (ts[-1] - ts[0]) / med if med > 0 else 0.0,
                  "cpu_median_s": sorted(cpu[k])[len(ts) // 2]}
    return out


def _numba_user_sweep(an, up, down, q0, v0):
    """(the run, largest |Δq| against the natsynth sweep) of benchmarks/sweep_baseline.py on this
    analysis (square only: its chord steps with J⁻¹), or None when it does not import."""
    import numpy as np

    try:
        from benchmarks import sweep_baseline as sb
    except ImportError:
        return None
    from natsynth.synth.solvers.compiled import arrays

    p = an.problem
    K, c, tol = arrays(p.kernel), p.consts.copy(), an.tol * an.scale**2
    parts = [np.ascontiguousarray(x, float) for x in (up, down) if len(x)]

    def run():
        return [sb.sweep(x, q0, float(v0), c, K, an._slot, tol) for x in parts]
    got = run()
    ref = [an.sweep(x, q_start=q0, value_start=v0, kernel="numpy").q for x in parts]
    return run, max(float(np.max(np.abs(g - r))) for g, r in zip(got, ref))


def _sweep_kernel_row(tab: Table, label: str, K: int, an, up, down, q0, v0, reps: int,
                      scipy_time: dict[str, float]) -> None:
    """The compiled sweep (synth.solvers._sweep_kernels) against the numpy sweep, interleaved in
    this run: points/s of both, the largest |Δq| between them, the load; and against the
    per-point scipy baseline of the numpy row (measured just before, same run)."""
    import numpy as np
    from natsynth.synth.solvers import batched_newton, compiled

    if batched_newton.sweep_kernel(an.problem, "compiled") is None:
        tab.row("sweep", f"{label}, {K} values, compiled", status="not available",
                note=compiled.load_error() or batched_newton._sweep["error"] or "not eligible")
        return

    def run(kernel):
        return lambda: (an.sweep(up, q_start=q0, value_start=v0, kernel=kernel),
                        an.sweep(down, q_start=q0, value_start=v0, kernel=kernel) if down.size else None)
    fns = {"numpy": run("numpy"), "compiled": run("compiled")}
    user = _numba_user_sweep(an, up, down, q0, v0) if an.problem.m == an.problem.nx else None
    if user is not None:
        fns["numba user loop"] = user[0]
    load0 = os.getloadavg()
    t = _interleaved(fns, reps)
    load = (load0, os.getloadavg())
    a, b = run("numpy")(), run("compiled")()
    same = all((x is None and y is None) or (x.message == y.message and list(x.ok) == list(y.ok))
               for x, y in zip(a, b))
    dq = max(float(np.max(np.abs(x.q[x.ok] - y.q[y.ok]), initial=0.0)) for x, y in zip(a, b) if x is not None)
    pps = K / t["compiled"]["median_s"]
    if user is not None:
        tu = t["numba user loop"]
        tab.row("sweep", f"{label}, {K} values, numba user loop", time=t["compiled"], baseline_time=tu,
                points=K, points_per_s_user=K / tu["median_s"], max_abs_diff_user=user[1], load=load,
                extra=f"base = benchmarks/sweep_baseline.py (quadratic predictor + chord, no branch "
                      f"test): {K / tu['median_s']:,.0f} pts/s, |Δq| vs natsynth {user[1]:.1e}")
    tab.row("sweep", f"{label}, {K} values, compiled", time=t["compiled"], baseline_time=t["numpy"],
            points=K, points_per_s=pps, points_per_s_numpy=K / t["numpy"]["median_s"],
            points_per_cpu_s=K / t["compiled"]["cpu_median_s"], same_verdicts=same,
            max_abs_diff_vs_numpy=dq, load=load, scipy_time=scipy_time,
            extra=f"{pps:,.0f} pts/s (CPU {K / t['compiled']['cpu_median_s']:,.0f}); numpy "
                  f"{K / t['numpy']['median_s']:,.0f} pts/s (base), same verdicts {same}, |Δq| {dq:.1e}, "
                  f"scipy ×{scipy_time['median_s'] / t['compiled']['median_s']:.0f}, "
                  f"load {load[0][0]:.1f}→{load[1][0]:.1f}")
    if K == 1001 and "five-link" in label:
        tab.target("compiled sweep of the five-link ≥ 200,000 points/s (1001 values)", pps, 200000,
                   "points/s", "higher", note=f"load {load[0][0]:.1f}→{load[1][0]:.1f}")


def group_mujoco(tab: Table, reps: int, quick: bool) -> None:
    from natsynth.synth.core.problem import Problem
    try:
        import mujoco  # noqa: F401
        from natsynth.mjcf_export import export_mjcf
        from natsynth.validate import Sweeper
    except ImportError as e:
        tab.row("mujoco", "validation throughput", status="not available", note=str(e))
        tab.target("MuJoCo validation ≥ 20,000 points/s", None, 20000, "points/s", "higher")
        return
    import numpy as np
    from natsynth.synth import load_spec

    spec = EXAMPLES / "five_link.toml"
    model = load_spec(spec)
    problem = Problem.from_model(model)
    design = problem.design_values(problem.x0)
    if str(ROOT) not in sys.path:
        sys.path.append(str(ROOT))
    from benchmarks import fivelink

    # the original suspension (a sound mechanism over the whole travel) at equilibrium
    an = fivelink.original_analysis()
    q, _ = an.solve(0.0, an.q0)
    pose = an.coordinates(q)
    design = {k: v for k, v in fivelink.original_design().items() if k in model.design}
    with tempfile.TemporaryDirectory() as d:
        xml = export_mjcf(model, design, pose, drive_range=(-0.1, 0.1))
        path = Path(d) / "five_link.xml"
        path.write_text(xml)
        sw = Sweeper(str(path))
        best = None
        for K in (41, 1001):
            vals = np.linspace(-0.1, 0.1, K)
            t, meas = measure(lambda: sw.run(vals, warn=False), reps if K == 41 else max(3, reps // 2))
            # baseline: the solver's own kinematic sweep of the same points
            up, down = vals[vals >= 0], vals[vals < 0][::-1]
            tb, _ = measure(lambda: (an.sweep(up, q_start=q, value_start=0.0),
                                     an.sweep(down, q_start=q, value_start=0.0)),
                            max(1, reps // 2))
            pps = K / t["median_s"]
            best = pps if best is None else max(best, pps)
            tab.row("mujoco", f"five-link MuJoCo sweep, {K} values", time=t, baseline_time=tb,
                    points=K, points_per_s=pps, ok=bool(meas.ok),
                    extra=f"{pps:,.0f} pts/s, ok {meas.ok}; base = synth.analysis.kinematics sweep")
        tab.target("MuJoCo validation ≥ 20,000 points/s (1001-point sweep)", pps, 20000,
                   "points/s", "higher")


def group_end_to_end(tab: Table, reps: int, quick: bool) -> None:
    spec = EXAMPLES / "five_link.toml"
    has_run = (ROOT / "natsynth" / "pipeline.py").exists()
    if not has_run or not spec.exists():
        tab.row("e2e", "natsynth run examples/five_link.toml", status="not available",
                note="natsynth run or the spec is missing")
        tab.target("end-to-end natsynth run ≤ 2 s", None, 2.0, "s")
        return
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys([str(SRC), str(ROOT)])) + os.pathsep \
        + env.get("PYTHONPATH", "")
    env["MPLBACKEND"] = "Agg"
    # bytecode cached (in a temporary prefix; the checkout is left alone), as an installed package
    # runs: with PYTHONDONTWRITEBYTECODE (the dev sessions set it) every start compiled synth,
    # validate and natsynth from source, ~1 s of the imports-only baseline
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    pycache = tempfile.mkdtemp(prefix="natsynth-pyc-")
    env["PYTHONPYCACHEPREFIX"] = pycache
    codes = []

    with tempfile.TemporaryDirectory() as d:
        def run():
            p = subprocess.run([sys.executable, "-m", "natsynth.cli", "run", str(spec), "--out",
                                str(Path(d) / "out")], cwd=ROOT, env=env,
                               capture_output=True, text=True)
            codes.append(p.returncode)
            return p

        n = max(3, reps // 2)
        t, p = measure(run, n)
        tb, _ = measure(lambda: subprocess.run(
            [sys.executable, "-c", "import numpy, mujoco, matplotlib.pyplot, synth, natsynth.pipeline"],
            cwd=ROOT, env=env,
            capture_output=True), n)
    tab.row("e2e", "natsynth run examples/five_link.toml", time=t, baseline_time=tb,
            exit_codes=sorted(set(codes)),
            extra=f"exit {sorted(set(codes))} (1 = a check failed: the paper's design; timed "
                  f"anyway); base = imports only (×<1)")
    tab.target("end-to-end natsynth run five_link.toml ≤ 2 s", t["median_s"], 2.0, "s")
    # `natsynth synthesize` of Example 1: the wall time and where it goes (interpreter + numpy,
    # importing synth, the rest = spec, solve, JSON), each a subprocess of its own
    with tempfile.TemporaryDirectory() as d:
        def synth_cli():
            return subprocess.run([sys.executable, "-m", "natsynth.cli", "synthesize",
                                   str(EXAMPLES / "fourbar_path.toml"), "-o", str(Path(d) / "r.json")],
                                  cwd=ROOT, env=env, capture_output=True, text=True)

        n = max(5, reps)
        ts, ps = measure(synth_cli, n)
        t_np, _ = measure(lambda: subprocess.run([sys.executable, "-c", "import numpy"], cwd=ROOT,
                                                 env=env, capture_output=True), n)
        t_imp, _ = measure(lambda: subprocess.run([sys.executable, "-c", "import synth, natsynth.cli"],
                                                  cwd=ROOT, env=env, capture_output=True), n)
        heavy = subprocess.run([sys.executable, "-c", "import sys, natsynth.cli, synth; "
                                "print(sorted(m for m in ('mujoco', 'matplotlib', 'scipy.optimize', "
                                "'scipy.linalg') if m in sys.modules))"],
                               cwd=ROOT, env=env, capture_output=True, text=True).stdout.strip()
    tab.row("e2e", "natsynth synthesize examples/fourbar_path.toml", time=ts, baseline_time=t_imp,
            exit_codes=[ps.returncode], numpy_import_s=t_np["median_s"],
            imports_s=t_imp["median_s"], heavy_modules_at_start=heavy,
            extra=f"exit {ps.returncode}; python+numpy {_t(t_np['median_s'])}, + synth & CLI "
                  f"imports {_t(t_imp['median_s'])}, the rest (spec, solve, JSON) "
                  f"{_t(ts['median_s'] - t_imp['median_s'])}; heavy modules at start: {heavy}")
    tab.target("natsynth synthesize fourbar_path.toml ≤ 0.25 s wall", ts["median_s"], 0.25, "s")
    shutil.rmtree(pycache, ignore_errors=True)


def group_startup(tab: Table, reps: int, quick: bool) -> None:
    """Where a short command's wall time goes (benchmarks/startup.py): import profiles and walls
    with bytecode cached, as an installed package runs, plus the environment's own setting."""
    if str(ROOT) not in sys.path:
        sys.path.append(str(ROOT))
    from benchmarks.startup import startup_rows

    for r in startup_rows(max(5, reps), with_run=not quick):
        target = r.pop("target_s", None)
        row = tab.row(**r)
        if target is not None:
            tab.target(f"{row['case'].removeprefix('wall: ')} ≤ {target:g} s wall (bytecode cached)",
                       row["time"]["median_s"] if row.get("time") else None, target, "s")


GROUPS = ["synthesis", "motion", "scaling", "sweep", "mujoco", "e2e", "startup"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, N up to 300")
    ap.add_argument("--json", help="write results here")
    ap.add_argument("--repeats", type=int, help="timed repeats per row (default 7, quick 3)")
    ap.add_argument("--only", nargs="+", choices=GROUPS)
    ap.add_argument("--sizes", nargs="+", type=int, help="N for the scaling group")
    ap.add_argument("--src", help="import synth from this folder instead (before/after runs)")
    ap.add_argument("--blas-threads", type=int, default=1,
                    help="OPENBLAS_NUM_THREADS for this run and its subprocesses unless already "
                         "set (default 1; 0 = leave OpenBLAS's default)")
    a = ap.parse_args(argv)
    if a.blas_threads > 0 and "OPENBLAS_NUM_THREADS" not in os.environ:
        if "numpy" in sys.modules:
            print("warning: numpy already imported; --blas-threads has no effect", file=sys.stderr)
        os.environ["OPENBLAS_NUM_THREADS"] = str(a.blas_threads)
    global SRC
    if a.src:
        SRC = Path(a.src).resolve()
        sys.path.insert(0, str(SRC))
    else:
        sys.path.insert(0, str(ROOT))
    import numpy as np
    import scipy

    from natsynth import synth

    reps = a.repeats or (3 if a.quick else 7)
    sizes = a.sizes or ([3, 10, 30, 100, 300] if a.quick else [3, 10, 30, 100, 300, 1000])
    tab = Table()
    machine = {"python": platform.python_version(), "numpy": np.__version__,
               "scipy": scipy.__version__, "platform": platform.platform(),
               "cpus": os.cpu_count(), "synth": str(Path(synth.__file__).parent),
               "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
               "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
               "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    print(f"natsynth benchmarks — {machine['platform']}, {machine['cpus']} CPUs, Python "
          f"{machine['python']}, numpy {machine['numpy']}, scipy {machine['scipy']}; "
          f"{reps} repeats (median, ±spread = (max−min)/median); OPENBLAS_NUM_THREADS="
          f"{machine['OPENBLAS_NUM_THREADS']}; synth from {machine['synth']}")
    print("  group      case                                              time   spread   "
          "baseline   ratio(base/natsynth)")
    t0 = time.perf_counter()
    for g in a.only or GROUPS:
        try:
            if g == "synthesis":
                group_synthesis(tab, reps, a.quick)
            elif g == "motion":
                group_motion(tab, reps, a.quick)
            elif g == "scaling":
                group_scaling(tab, reps, a.quick, sizes)
            elif g == "sweep":
                group_sweeps(tab, reps, a.quick)
            elif g == "mujoco":
                group_mujoco(tab, reps, a.quick)
            elif g == "e2e":
                group_end_to_end(tab, reps, a.quick)
            elif g == "startup":
                group_startup(tab, reps, a.quick)
        except Exception as e:  # report and go on: one broken group must not hide the others
            tab.row(g, "(group failed)", status="error", note=f"{type(e).__name__}: {e}")
    print(f"\nload average at the end {os.getloadavg()} (start {machine['load_average']})")
    print("\ntargets")
    for t in tab.targets:
        m = "-" if t["measured"] is None else f"{t['measured']:.4g}"
        op = "≤" if t["better"] == "lower" else "≥"
        print(f"  [{t['verdict']:<4}] {t['target']:<68} {m} {t['unit']} (target {op} "
              f"{t['limit']:g})")
    total = time.perf_counter() - t0
    print(f"\nbenchmark wall time {total:.1f} s")
    if a.json:
        machine["load_average_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
        doc = {"machine": machine, "argv": argv if argv is not None else sys.argv[1:], "repeats": reps,
               "quick": a.quick, "rows": tab.rows,
               "targets": tab.targets, "wall_time_s": total}
        Path(a.json).write_text(json.dumps(doc, indent=2, default=_json_default) + "\n")
        print(f"wrote {a.json}")
    return 0


def _json_default(o):
    import numpy as np

    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (set, tuple)):
        return list(o)
    return str(o)


if __name__ == "__main__":
    sys.exit(main())
