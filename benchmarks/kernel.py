# ruff: noqa: B023  (the timed closures are called at once inside med(), in the loop body)
"""The compiled Gauss-Newton kernel (issue 28) against natsynth's numpy path and the baselines.

    python -m benchmarks.kernel [--reps 25] [--json benchmarks/kernel.json] [--no-startup]
    python -m benchmarks.kernel --readme      # only rewrite the README table from the JSON

Per case (Example 1, wiper stage 1 and 2, the paper five-link), in one run, interleaved round by
round so that every ratio compares neighbouring calls on this shared machine:

* natsynth ``synthesize(problem)`` with ``kernel="compiled"`` and with ``kernel="numpy"`` (the call
  a user makes: scaling, iteration and verdict), and the iteration alone (``gauss_newton`` on the
  scaled problem) both ways;
* scipy ``least_squares`` lm, trf and dogbox, each with natsynth's analytic Jacobian, dense
  (``tr_solver="exact"``) and sparse (``lsmr``; lm is dense only): the best *converged* one
  (:mod:`benchmarks.baselines`' rule) is the reference;
* a numba Gauss-Newton a strong user would write: Gauss-Newton steps ``x -= (JᵀJ)⁻¹Jᵀr`` with
  the paper's cap (‖Δx‖ ≤ 0.1 ‖x₀‖), no line search, in one ``@njit`` loop on the same compiled
  Φ and J (what hand-written numba residuals would compute), on the unscaled problem as scipy
  gets it, until ΦᵀΦ ≤ 1e-24 or 200 steps; converged by the same rule as scipy's.

Two regimes, medians, both in the same run: *cold*, ``--reps`` round-robin rounds of one call per
entry (each call comes after every other entry's, as a single solve among other work), and
*warm*, rounds of calls in a row per entry (a loop of solves: explore, an atlas's
classification), the rounds interleaving the entries and spread among the cold rounds (both
regimes in the same minutes of the machine's load). The acceptance needs both. The load
average (os.getloadavg) before and after is recorded.
Start-up (in subprocesses): numba's import (``python -X importtime``), the kernels' first-ever
compile (an empty ``NUMBA_CACHE_DIR``) and their load from that cache.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as natsynth's CLI sets it (before numpy loads BLAS)

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
JSON = ROOT / "benchmarks" / "kernel.json"
README = ROOT / "benchmarks" / "README.md"
CASES = [("Example 1 four-bar", "fourbar_path.toml"), ("wiper stage 1", "wiper_linkage1.toml"),
         ("wiper stage 2", "wiper_linkage2.toml"), ("paper five-link", "five_link.toml")]
#: acceptance of issue 28: natsynth (compiled) at least this many times faster than the best
#: converged scipy method with the analytic Jacobian; the five-link also at most 1.5 ms
FACTOR = {"fourbar_path.toml": 3.0, "wiper_linkage1.toml": 3.0, "wiper_linkage2.toml": 3.0,
          "five_link.toml": 5.0}
FIVE_LINK_MS = 1.5
#: a baseline slower than this per call (scipy trf on the five-link: 15-45 s at max_nfev 2000)
#: is timed only SLOW_REPS times: it is no candidate for the best, and 25 calls would take an hour
SLOW_S, SLOW_REPS = 0.2, 3
#: calls in a row per entry and round of the warm measurement (the first untimed)
BLOCK = 8


def _numba_gn():
    from natsynth.synth.solvers import _kernels as k
    from numba import njit

    @njit
    def gn(x, K, consts, nx, tol, max_iter):
        x = x.copy()
        cap = 0.1 * np.sqrt(x @ x)
        for it in range(max_iter + 1):
            z = np.concatenate((x, consts))
            r = k.residual(z, K)
            f = r @ r
            if f <= tol or it == max_iter or not np.isfinite(f):
                return x, it
            J = k.jacobian(z, K, nx)
            A = J.T @ J
            for i in range(nx):
                A[i, i] += 1e-12 * A[i, i] + 1e-300  # an unknown in no equation stays put
            dx = np.linalg.solve(A, J.T @ r)
            n = np.sqrt(dx @ dx)
            x -= dx * min(1.0, cap / n) if n > 0 else dx
        return x, max_iter
    return gn


def entries(fname: str) -> tuple[dict, object, dict]:
    """(the timed entries of a case in the round-robin's order, name → a call of no arguments;
    the compiled problem; the spec's solver options but its method), the numba GN compiled."""
    from natsynth.synth import load_spec, synthesize
    from natsynth.synth.core.problem import Problem
    from natsynth.synth.solvers import compiled
    from natsynth.synth.solvers.gauss_newton import gauss_newton
    from natsynth.synth.solvers.scaling import _scaled_problem
    from natsynth.synth.spec.load import solver_options
    from scipy.optimize import least_squares

    from benchmarks.baselines import TOL, variants

    model = load_spec(ROOT / "examples" / fname)
    opts = {k: v for k, v in solver_options(model).items() if k != "method"}
    p = Problem.from_model(model)
    ps = _scaled_problem(model, p)[1] or p
    runs = {
        "natsynth compiled": lambda: synthesize(p, kernel="compiled", **opts),
        "natsynth numpy": lambda: synthesize(p, kernel="numpy", **opts),
        "iteration compiled": lambda: gauss_newton(ps, ps.x0, kernel="compiled", **opts),
        "iteration numpy": lambda: gauss_newton(ps, ps.x0, kernel="numpy", **opts),
    }
    for method, jac, kw in variants(p):
        if jac != "2-point":
            runs[f"scipy {method} {jac}"] = (lambda method=method, kw=kw: least_squares(
                p.residual, p.x0.copy(), method=method, ftol=TOL, xtol=TOL, gtol=TOL, max_nfev=2000, **kw))
    gn, K = _numba_gn(), compiled.arrays(p.kernel)
    consts = np.ascontiguousarray(p.consts, float)
    runs["numba GN (user)"] = lambda: gn(p.x0.copy(), K, consts, p.nx, 1e-24, 200)
    runs["numba GN (user)"]()  # its compile, before a warm-up sorts out the slow entries
    return runs, p, opts


def baseline_numbers(p, x: np.ndarray, design: np.ndarray) -> dict:
    """A baseline's ΦᵀΦ at its answer ``x``, its largest |Δ design| from natsynth's ``design``
    (lengths as |L|) and whether it converged by :mod:`benchmarks.baselines`' rule."""
    from benchmarks.baselines import CONVERGED_COST, SAME_DESIGN

    r = p.residual(x)
    cost = float(r @ r)
    nq = p.layout.n_q
    dd = float(np.max(np.abs(np.abs(x[nq:]) - np.abs(design)))) if design.size else 0.0
    return {"objective": cost, "design_max_abs_diff": dd,
            "converged": bool(np.isfinite(cost) and cost <= CONVERGED_COST and (p.m < p.nx or dd <= SAME_DESIGN))}


def slow_entries(runs: dict) -> tuple[dict, set]:
    """(each entry's first answer, the entries slower than SLOW_S a call): one warm-up call each
    (and its compile), then one timed call; a slow first call is timed again in case it was the
    compile."""
    first, slow = {}, set()
    for name, fn in runs.items():  # warm-up (and compile), then one timed call to sort out the slow
        t = time.perf_counter()
        first[name] = fn()
        took = time.perf_counter() - t
        if took > SLOW_S and took < 10 * SLOW_S:  # maybe only the compile: time a warm call
            t = time.perf_counter()
            fn()
            took = time.perf_counter() - t
        if took > SLOW_S:
            slow.add(name)
    return first, slow


def _case(label: str, fname: str, reps: int) -> dict:
    runs, p, _ = entries(fname)
    first, slow = slow_entries(runs)
    nq = p.layout.n_q
    times: dict[str, list[float]] = {name: [] for name in runs}
    load0 = os.getloadavg()
    n_warm, warm = max(3, reps // 3), {name: [] for name in runs if name not in slow}
    done = 0
    for i in range(reps):  # round-robin: every entry of a round runs at the same load
        for name, fn in runs.items():
            if name in slow and i >= SLOW_REPS:
                continue
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
        # the warm rounds spread among the cold ones, so both regimes share the same minutes' load
        # (measured after them, the warm phase met another minute: the five-link's warm median was
        # above its cold one, while interleaved it is below)
        while done < n_warm * (i + 1) // reps:
            for name, ts in _warm_times(runs, slow, 1).items():
                warm[name] += ts
            done += 1  # (the last cold round brings done to n_warm)
    load1 = os.getloadavg()
    ref = first["natsynth compiled"]
    design = ref.x[nq:]
    out = {"case": label, "spec": fname, "m": p.m, "nx": p.nx, "load_before": load0, "load_after": load1,
           "reps": reps, "iterations": ref.iterations, "kernel": ref.kernel, "rows": {}}
    for name, ts in times.items():
        row = {"median_s": float(np.median(ts)), "min_s": float(min(ts)), "max_s": float(max(ts)),
               "reps": len(ts)}
        if warm.get(name):
            row.update(warm_median_s=float(np.median(warm[name])), warm_reps=len(warm[name]))
        res = first[name]
        if name.startswith("scipy") or name.startswith("numba"):
            row.update(baseline_numbers(p, res.x if name.startswith("scipy") else res[0], design))
            row["nfev" if name.startswith("scipy") else "iterations"] = \
                int(res.nfev) if name.startswith("scipy") else int(res[1])
        else:
            row.update(iterations=res.iterations, kernel=res.kernel)
        out["rows"][name] = row
    ok = [(n, r) for n, r in out["rows"].items() if n.startswith("scipy") and r["converged"]]
    out["ratio_numpy_over_compiled"] = (out["rows"]["natsynth numpy"]["median_s"]
                                        / out["rows"]["natsynth compiled"]["median_s"])
    user = out["rows"]["numba GN (user)"]
    out["ratio_vs_numba_user"] = (user["median_s"] / out["rows"]["natsynth compiled"]["median_s"]
                                  if user["converged"] else None)
    out["target_factor"] = FACTOR[fname]
    verdicts = []
    for tag, key in (("", "median_s"), ("_warm", "warm_median_s")):
        cands = [(n, r) for n, r in ok if key in r]
        best = min(cands, key=lambda nr: nr[1][key]) if cands else None
        nat = out["rows"]["natsynth compiled"].get(key)
        out["best_scipy" + tag] = best and best[0]
        out["ratio_vs_best_scipy" + tag] = best and nat and best[1][key] / nat
        met = best is not None and nat is not None and best[1][key] / nat >= FACTOR[fname]
        if fname == "five_link.toml":
            met = met and nat * 1e3 <= FIVE_LINK_MS
        verdicts.append(met)
    # both regimes must meet the line: a first call among other work (cold) and a loop of solves
    out["acceptance"] = ("PASS" if all(verdicts) else "MISS" if not any(verdicts)
                         else "PASS warm, MISS cold" if verdicts[1] else "PASS cold, MISS warm")
    return out


def _warm_times(runs: dict, slow: set, rounds: int, block: int = BLOCK) -> dict[str, list[float]]:
    """Warm times: per round every entry (slow ones left out) is called ``block`` times in a row,
    the first untimed, so each timed call finds its own code and data in the caches, as in a loop
    of solves; the rounds interleave the entries, so they share the machine's load. The
    round-robin above is the other regime: one call each, after the other entries' calls."""
    times: dict[str, list[float]] = {name: [] for name in runs if name not in slow}
    for _ in range(rounds):
        for name in times:
            fn = runs[name]
            fn()
            for _ in range(block - 1):
                t = time.perf_counter()
                fn()
                times[name].append(time.perf_counter() - t)
    return times


#: a fresh process's load of the kernels, piece by piece (numba's import; _kernels' import, which
#: binds BLAS/LAPACK — numpy's own OpenBLAS, else scipy.linalg's; the first call of each entry
#: point: numba's cache load), and whether scipy.linalg got imported on the way
_PARTS = """import sys, time
t0 = time.perf_counter()
import numpy as np
from natsynth.synth.solvers import compiled
t1 = time.perf_counter(); w = compiled.warm(); t2 = time.perf_counter()
import numba
t3 = time.perf_counter()
from natsynth.synth.solvers import _kernels as k
t4 = time.perf_counter()
K = compiled._tiny()
k.gn_loop(np.array([1.0]), K, np.zeros(0), np.full(1, -np.inf), np.full(1, np.inf), np.arange(1, 11) / 10.0,
          True, 1e-24, 3, 1e-12, 1e-12, 1.0, 1e-12)
t5 = time.perf_counter(); k.costs(np.ones((2, 1)), K, np.zeros(0)); t6 = time.perf_counter()
k.jacobian(np.ones(1), K, 1); t7 = time.perf_counter()
print(w, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6, "scipy.linalg" in sys.modules)
"""
_PART_KEYS = ("warm_check_s", "numba_import_s", "kernels_import_s", "gn_loop_load_s", "costs_load_s",
              "jacobian_load_s")


def _wall(cmd: list[str], env: dict) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return time.perf_counter() - t


def _one_shot(py: str, reps: int = 5) -> dict:
    """``natsynth synthesize`` of Example 1 (one eligible solve) as a user runs it, unset (numpy)
    against ``auto`` with the cache warm, interleaved: what loading numba costs a one-shot run."""
    cmd = [py, "-m", "natsynth", "synthesize", "examples/fourbar_path.toml"]
    base = {k: v for k, v in os.environ.items() if k not in ("NATSYNTH_KERNEL", "PYTHONDONTWRITEBYTECODE")}
    runs: dict[str, list[float]] = {"unset": [], "auto": []}
    for _ in range(reps):
        runs["unset"].append(_wall(cmd, base))
        runs["auto"].append(_wall(cmd, {**base, "NATSYNTH_KERNEL": "auto"}))
    return {f"synthesize_{k}_median_s": float(np.median(v)) for k, v in runs.items()}


def _first_use(py: str, cache: str) -> dict:
    """The first use after install under ``auto``: an empty numba cache, so this process runs
    numpy and starts the background build; how long that build takes; then the next process."""
    from natsynth.synth.solvers import compiled

    cmd = [py, "-m", "natsynth", "synthesize", "examples/fourbar_path.toml"]
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "NATSYNTH_KERNEL": "auto", "NATSYNTH_BACKGROUND_BUILD": "1"}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    lock = os.path.join(compiled._marker_dirs()[0], compiled._marker(cache) + ".lock")
    if os.path.exists(lock):
        return {"first_use": "skipped: a background build holds " + lock}
    out = {"first_use_auto_s": _wall(cmd, env)}
    t = time.perf_counter()
    while os.path.exists(lock) and time.perf_counter() - t < 900:
        time.sleep(0.5)
    out["background_build_s"] = time.perf_counter() - t  # from the first run's exit
    out["next_run_auto_s"] = _wall(cmd, env)
    return out


def _startup() -> dict:
    """numba import, first-ever compile and cached load of the kernels (fresh processes), the
    cached load's pieces, a one-shot run with and without the kernel, the first use under auto."""
    py = sys.executable
    imp = subprocess.run([py, "-X", "importtime", "-c", "import numba"], capture_output=True, text=True)
    cum = [int(line.split("|")[1]) for line in imp.stderr.splitlines() if line.rstrip().endswith("| numba")]
    out = {"numba_import_s": cum[-1] / 1e6 if cum else None, "load": os.getloadavg()}
    code = ("import time; t = time.perf_counter(); from natsynth.synth.solvers import compiled; "
            "ok = compiled.ready(wait=True); print(ok, time.perf_counter() - t)")
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "NUMBA_CACHE_DIR": d}
        for key in ("first_compile_s", "cached_load_s"):
            r = subprocess.run([py, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT)
            ok, s = r.stdout.split()
            out[key] = float(s) if ok == "True" else None
    r = subprocess.run([py, "-c", _PARTS], capture_output=True, text=True, cwd=ROOT).stdout.split()
    out["parts"] = dict(zip(_PART_KEYS, map(float, r[1:7]))) | {"warm": r[0] == "True",
                                                                  "imports_scipy_linalg": r[7] == "True"}
    out.update(_one_shot(py))
    with tempfile.TemporaryDirectory() as d:
        out.update(_first_use(py, d))
    out["load_after"] = os.getloadavg()
    return out


def _ms(s: float | None) -> str:
    return "—" if s is None else f"{s * 1e3:.3f}"


def _startup_text(s: dict) -> str:
    p = s.get("parts", {})
    text = (f"Start-up (fresh processes, load {s['load'][0]:.1f}–{s.get('load_after', s['load'])[0]:.1f}): numba "
            f"import {s['numba_import_s']:.2f} s, the kernels' first-ever compile {s['first_compile_s']:.1f} s, "
            f"loaded from numba's cache {s['cached_load_s']:.2f} s")
    if p:
        text += (f" (numba {p['numba_import_s']:.2f} s, the kernels' module {p['kernels_import_s']:.2f} s"
                 f"{' with scipy.linalg' if p['imports_scipy_linalg'] else ''}, gn_loop {p['gn_loop_load_s']:.2f} s, "
                 f"costs "
                 f"{p['costs_load_s']:.2f} s, jacobian {p['jacobian_load_s']:.2f} s; the warm-cache check "
                 f"{p['warm_check_s'] * 1e3:.2f} ms)")
    if "synthesize_unset_median_s" in s:
        text += (f". `natsynth synthesize` of Example 1, medians: unset (numpy) "
                 f"{s['synthesize_unset_median_s']:.2f} s, `auto` with a warm cache "
                 f"{s['synthesize_auto_median_s']:.2f} s")
    if "first_use_auto_s" in s:
        text += (f"; first use under `auto` (empty cache: numpy, background build) {s['first_use_auto_s']:.2f} s, "
                 f"the build done {s['background_build_s']:.0f} s later, the next run {s['next_run_auto_s']:.2f} s")
    return text + "."


def readme_table(data: dict) -> str:
    lines = ["| case | natsynth compiled ms | natsynth numpy ms | iteration compiled / numpy ms | best converged "
             "scipy (analytic J) ms | × vs scipy (target) | warm: natsynth / best scipy ms, × | iteration × vs "
             "scipy | × of the fastest calls | numba plain GN (user) ms | load | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    lines[0] = lines[0].replace("numba plain GN", "numba GN")
    for c in data["cases"]:
        r = c["rows"]
        b = r.get(c["best_scipy"]) if c["best_scipy"] else None
        u = r["numba GN (user)"]
        lines.append(
            f"| {c['case']} ({c['m']}×{c['nx']}, {c['iterations']} it) | {_ms(r['natsynth compiled']['median_s'])} | "
            f"{_ms(r['natsynth numpy']['median_s'])} | {_ms(r['iteration compiled']['median_s'])} / "
            f"{_ms(r['iteration numpy']['median_s'])} | "
            f"{(c['best_scipy'] + ' ' + _ms(b['median_s'])) if b else 'none converged'} | "
            f"{c['ratio_vs_best_scipy']:.2f} (≥ {c['target_factor']:g}) | {_warm_cell(c)} | "
            f"{b['median_s'] / r['iteration compiled']['median_s'] if b else float('nan'):.1f} | "
            f"{b['min_s'] / r['natsynth compiled']['min_s'] if b else float('nan'):.2f} | "
            f"{_ms(u['median_s'])}{'' if u['converged'] else ' (not converged)'} | "
            f"{c['load_before'][0]:.1f}–{c['load_after'][0]:.1f} | {c['acceptance']} |")
    s = data.get("startup")
    if s:
        lines += ["", _startup_text(s)]
    lines.append(f"\n{data['machine']}; cold: medians of {data['cases'][0]['reps']} round-robin calls (a "
                 f"baseline slower than {SLOW_S} s a call: {SLOW_REPS}); warm: medians of calls {BLOCK - 1} in "
                 "a row after an untimed one, rounds interleaved and spread among the cold ones (slow baselines left "
                 "out); the verdict needs "
                 "the median ratio (and the five-link's median time) in both; '× of the fastest calls' is "
                 "the cold ratio of the minimum "
                 "times, what an unloaded machine would come nearer to, not the acceptance. "
                 "`python -m benchmarks.kernel` wrote this table and benchmarks/kernel.json.")
    return "\n".join(lines)


def _warm_cell(c: dict) -> str:
    best = c.get("best_scipy_warm")
    if not best:
        return "—"
    nat, ref = c["rows"]["natsynth compiled"]["warm_median_s"], c["rows"][best]["warm_median_s"]
    return f"{_ms(nat)} / {best.removeprefix('scipy ')} {_ms(ref)}, {ref / nat:.2f}"


def write_readme(data: dict) -> None:
    text = README.read_text()
    block = f"<!-- kernel:start -->\n{readme_table(data)}\n<!-- kernel:end -->"
    if "<!-- kernel:start -->" in text:
        text = re.sub(r"<!-- kernel:start -->.*?<!-- kernel:end -->", lambda _: block, text, flags=re.S)
    else:
        text += "\n## Round 6 (issue 28): the compiled kernel\n\n" + block + "\n"
    README.write_text(text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=25)
    ap.add_argument("--json", type=Path, default=JSON)
    ap.add_argument("--no-startup", action="store_true")
    ap.add_argument("--readme", action="store_true", help="only rewrite the README table from --json")
    a = ap.parse_args(argv)
    if a.readme:
        write_readme(json.loads(a.json.read_text()))
        return 0
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import platform

    import numba
    import scipy
    from natsynth.synth.solvers import compiled

    compiled.ready(wait=True)
    data = {"machine": f"{os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}, "
                       f"scipy {scipy.__version__}, numba {numba.__version__}, "
                       f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}",
            "cases": []}
    for label, fname in CASES:
        c = _case(label, fname, a.reps)
        data["cases"].append(c)
        print(f"{label}: compiled {_ms(c['rows']['natsynth compiled']['median_s'])} ms, numpy "
              f"{_ms(c['rows']['natsynth numpy']['median_s'])} ms, best scipy {c['best_scipy']} ×"
              f"{c['ratio_vs_best_scipy'] or 0:.2f}, load {c['load_before'][0]:.1f} {c['acceptance']}", flush=True)
    if not a.no_startup:
        data["startup"] = _startup()
        print("startup", data["startup"])
    a.json.write_text(json.dumps(data, indent=1) + "\n")
    write_readme(data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
