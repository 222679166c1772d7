"""How far below natsynth's cold call the compiled lean path's floor lies (issue 28's cold lines).

    python -m benchmarks.cold_floor [--reps 21] [--json benchmarks/cold_floor.json]

For Example 1 and both wiper stages, three *heads* are timed cold, in the regime of
:mod:`benchmarks.kernel` (each head is followed by every other entry of that benchmark: the numpy
path, the iteration alone, the scipy methods, the numba GN; so each head comes after the same
work as ``natsynth compiled`` does there), rounds interleaving the heads:

* ``synthesize``: the call a user makes (its lean path, the compiled kernel);
* ``least Python``: the lean path's one compiled call (the loop, the canonical signs, J, the
  costs, the size), the flat errors, the compiled judge, and the two result records built from
  them with every presentation field deferred. It is **not a verdict** (no target is measured
  in its unit, no role read): it is the least Python any result of that call must run;
* ``compiled call alone``: the lean path's compiled call with its prepared arguments.

The reference is the fastest converged scipy method (analytic Jacobian), cold, in the same
rounds. Its ratio over each head says what the cold line (≥ 3×) could reach: when even the least
Python misses it, no trimming of the verdict's Python meets it; only a smaller compiled call
(its code and data, cold) could.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as natsynth's CLI sets it (before numpy loads BLAS)

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
JSON = ROOT / "benchmarks" / "cold_floor.json"
CASES = [("Example 1 four-bar", "fourbar_path.toml"), ("wiper stage 1", "wiper_linkage1.toml"),
         ("wiper stage 2", "wiper_linkage2.toml")]
HEADS = ("synthesize", "least Python", "compiled call alone")


def lean_path(p, opts: dict):
    """The lean path (:class:`synth.solvers.scaling.Lean`) that ``synthesize(p, **opts)`` takes
    from its third call on (built on the second)."""
    from natsynth.synth import synthesize
    from natsynth.synth.solvers.scaling import Lean

    for _ in range(3):
        synthesize(p, kernel="compiled", **opts)
    (lean,) = [entry[-1] for entry in p._synthesize_calls.values() if isinstance(entry[-1], Lean)]
    return lean


def heads(p, opts: dict) -> dict:
    """The three heads of a case (module docstring), name → a call of no arguments."""
    from natsynth.synth import synthesize
    from natsynth.synth.solvers.front import _consts
    from natsynth.synth.solvers.outcome import Assessment, Deferred
    from natsynth.synth.solvers.result import SynthesisResult
    from natsynth.synth.solvers.verdict import flat_errors

    lean = lean_path(p, opts)
    start, po, vk = lean._start(lean.ps), lean.po, lean.vk
    args = (start[4], *start[5], *lean.signs, np.asarray(po.lower, float), np.asarray(po.upper, float),
            lean.f, _consts(po), lean.pix)

    def alone():
        return vk.solve_post(*args)

    def least():
        it, code, val, fc, xs, x, X, J, proven, costs, size = vk.solve_post(*args)
        errs = flat_errors(po, x)
        scaled, lim, k, hard_ok, joints_ok, held, offs = vk.judge(errs[0], size, *lean.judge)
        solved = bool(hard_ok) and bool(held.all())
        a = Assessment(solved, "exact", "solved" if solved else "not_solved", "converged", lean.tol, size,
                       "", bool(hard_ok), None, Deferred(list), [])
        history = costs.tolist()
        return SynthesisResult(
            x=x, status=1, message=Deferred(str), method="gn", iterations=it, objective_initial=0.0,
            objective_final=history.pop(), design_initial=Deferred(dict), design=Deferred(dict),
            coordinates=Deferred(dict), constraints=Deferred(list), checks=Deferred(list), rank=Deferred(dict),
            history=list(X), cost_history=history, stop_reason="converged", assessment=a, kernel="compiled")

    return {"synthesize": lambda: synthesize(p, kernel="compiled", **opts), "least Python": least,
            "compiled call alone": alone}


def case(label: str, fname: str, reps: int) -> dict:
    """One case's cold medians of the heads and of the other entries, and the ratios."""
    from benchmarks.kernel import baseline_numbers, entries, slow_entries

    runs, p, opts = entries(fname)
    first, slow = slow_entries(runs)
    del runs["natsynth compiled"]  # the heads stand in its place
    top = heads(p, opts)
    design = first["natsynth compiled"].x[p.layout.n_q:]
    times: dict[str, list[float]] = {name: [] for name in [*top, *runs]}
    load0 = os.getloadavg()
    for _ in range(reps):
        for head, fn in top.items():
            for name, call in ((head, fn), *((n, f) for n, f in runs.items() if n not in slow)):
                t = time.perf_counter()
                call()
                times[name].append(time.perf_counter() - t)
    out = {"case": label, "spec": fname, "reps": reps, "load_before": load0, "load_after": os.getloadavg(),
           "cold_median_s": {n: float(np.median(ts)) for n, ts in times.items() if ts}}
    converged = [n for n in runs if n.startswith("scipy") and n not in slow
                 and baseline_numbers(p, first[n].x, design)["converged"]]
    best = min(converged, key=out["cold_median_s"].get) if converged else None
    out["best_scipy"] = best
    out["ratio_vs_best_scipy"] = {h: (out["cold_median_s"][best] / out["cold_median_s"][h] if best else None)
                                  for h in top}
    return out


def table(data: dict) -> str:
    """The record as a Markdown table: per case the cold medians and the ratio over each head."""
    lines = ["| case | best scipy, cold ms | " + " | ".join(f"{h}: ms, ×" for h in HEADS) + " | load |",
             "|---|---|" + "---|" * len(HEADS) + "---|"]
    for c in data["cases"]:
        med, best = c["cold_median_s"], c["best_scipy"]
        cells = [f"{med[h] * 1e3:.3f}, ×{c['ratio_vs_best_scipy'][h]:.2f}" if best else f"{med[h] * 1e3:.3f}"
                 for h in HEADS]
        ref = f"{best.removeprefix('scipy ')} {med[best] * 1e3:.3f}" if best else "none converged"
        lines.append(f"| {c['case']} | {ref} | " + " | ".join(cells)
                     + f" | {c['load_before'][0]:.1f}–{c['load_after'][0]:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=21)
    ap.add_argument("--json", type=Path, default=JSON)
    a = ap.parse_args(argv)
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import platform

    import numba
    import scipy
    from natsynth.synth.solvers import compiled

    if not compiled.ready(wait=True):
        print("the compiled kernel is not available (pip install 'natsynth[fast]')", file=sys.stderr)
        return 2
    data = {"machine": f"{os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}, "
                       f"scipy {scipy.__version__}, numba {numba.__version__}, "
                       f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}",
            "cases": [case(label, fname, a.reps) for label, fname in CASES]}
    print(table(data))
    a.json.write_text(json.dumps(data, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
