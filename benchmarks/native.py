# ruff: noqa: B023  (the timed closures are called at once, inside the loop body)
"""The numba Gauss-Newton kernel against its C twin (issue 28 item 1: "measure both and choose").

    python -m benchmarks.native [--reps 31] [--json benchmarks/native.json] [--no-compile]
    python -m benchmarks.native --readme      # only rewrite the README section from the JSON

benchmarks/native/gn.c is synth/solvers/_kernels.py's ``gn_loop`` in C, line for line (the same
sums in the same order, the same BLAS/LAPACK calls through numpy's own OpenBLAS, the same
stopping rules); benchmarks/native/_natsynth_gn.pyx is its Cython wrapper with gn_loop's call
signature. This script

* builds the extension into a temporary directory twice: ``-march=native`` (numba compiles for
  the host CPU too) and portable (x86-64 baseline, what a platform wheel would ship); the build's
  wall and CPU time is the "install" cost a source install would pay (Cython + gcc);
* checks that both give numba's iterates on the four benchmark cases (the arguments run_gn gives
  the numba kernel for ``gauss_newton`` on the scaled problem): the same iteration count, stop
  code and trace length, x and every iterate to 1e-12 of its size (measured: bit-equal);
* in fresh processes, interleaved: start-up (importing the extension vs ``import numba`` and the
  kernels' module), first use (that, plus the first solve of Example 1: numba's cached load of
  gn_loop's machine code), the second solve; and numba's first-ever compile of gn_loop (an
  empty NUMBA_CACHE_DIR), the counterpart of the C build;
* in this process: the warm loop on each case, median of interleaved rounds, wall and CPU time
  (``time.process_time``: 4 helpers share 2 cores, so wall time is inflated);
* installed size: the extension vs numba + llvmlite (+ numba's cache of the kernels).

Load averages (os.getloadavg) are recorded with every section. JSON to benchmarks/native.json and
a generated table in benchmarks/README.md (between ``<!-- native:start -->`` markers).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as natsynth's CLI sets it (before numpy loads BLAS)

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "benchmarks" / "native"
JSON = ROOT / "benchmarks" / "native.json"
README = ROOT / "benchmarks" / "README.md"
CASES = [("Example 1 four-bar", "fourbar_path.toml"), ("wiper stage 1", "wiper_linkage1.toml"),
         ("wiper stage 2", "wiper_linkage2.toml"), ("paper five-link", "five_link.toml")]
#: the warm row of gn_loop on Example 1 with max_iter 0 (arguments, work arrays, one Φ, the result)
OVERHEAD = "call overhead: Example 1, max_iter 0"
#: a warm row of wiper stage 1 with this many line-search points (its spec's: 10)
TRIALS = 40
#: no -ffast-math and no FMA contraction: numba contracts none either, so the iterates stay numba's
CFLAGS = ["-O3", "-ffp-contract=off", "-fPIC", "-shared"]
VARIANTS = {"native": ["-march=native"], "portable": []}
#: x agrees when |a - b| ≤ REL · max(|a|, max|x|) entrywise (tests/test_kernel.py's design rule:
#: room for a libm cos/sin ulp, nothing more)
REL = 1e-12


def missing_tools() -> str | None:
    """Why the extension cannot be built here (no gcc, no Cython), or None."""
    if shutil.which("gcc") is None:
        return "gcc not found"
    if importlib.util.find_spec("Cython") is None:
        return "Cython not installed (pip install cython: a benchmark-only tool)"
    return None


def _run(cmd: list[str], cwd: Path) -> tuple[float, float]:
    """Run ``cmd``; (wall s, CPU s of the child)."""
    c0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.perf_counter() - t0, (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)


def build(dest: Path, variant: str = "native") -> dict:
    """Cython and gcc into ``dest``: the module ``_natsynth_gn_<variant>`` (its own name, so both
    variants load into one process). Returns its path, the build's wall and CPU seconds, its size."""
    name = f"_natsynth_gn_{variant}"
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy(NATIVE / "_natsynth_gn.pyx", dest / f"{name}.pyx")
    cy_s, cy_cpu = _run([sys.executable, "-m", "cython", "-3", "-I", str(NATIVE), f"{name}.pyx", "-o", f"{name}.c"],
                        dest)
    so = dest / f"{name}{sysconfig.get_config_var('EXT_SUFFIX')}"
    cc_s, cc_cpu = _run(["gcc", *CFLAGS, *VARIANTS[variant], f"-I{sysconfig.get_paths()['include']}",
                         f"-I{NATIVE}", f"{name}.c", str(NATIVE / "gn.c"), "-o", str(so), "-lm"], dest)
    return {"variant": variant, "module": name, "path": str(so), "cython_s": cy_s, "cc_s": cc_s,
            "build_s": cy_s + cc_s, "build_cpu_s": cy_cpu + cc_cpu, "size_bytes": so.stat().st_size,
            "cflags": " ".join(CFLAGS + VARIANTS[variant])}


def load(path: str):
    """Import the built extension from its file."""
    name = Path(path).name.split(".")[0]
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def loop_args(fname: str) -> tuple[tuple, int]:
    """The arguments synth.solvers.compiled.run_gn gives the numba ``gn_loop`` when
    ``gauss_newton`` solves ``fname``'s scaled problem (as benchmarks/kernel.py's "iteration"
    row), caught from that very call (gn_loop's arguments built as run_gn builds them; numba is
    not imported); and n_q (the coordinates ahead of the design in x)."""
    from natsynth.synth import load_spec
    from natsynth.synth.core.problem import Problem
    from natsynth.synth.solvers import compiled
    from natsynth.synth.solvers.gauss_newton import gauss_newton
    from natsynth.synth.solvers.scaling import _scaled_problem
    from natsynth.synth.spec.load import solver_options

    model = load_spec(ROOT / "examples" / fname)
    opts = {k: v for k, v in solver_options(model).items() if k != "method"}
    p = Problem.from_model(model)
    ps = _scaled_problem(model, p)[1] or p
    seen: list = []
    saved = compiled.wanted, compiled.run_gn

    def spy(problem, x, **kw):  # catch the call, then let numpy solve (numba is not loaded here)
        seen.append((problem, np.array(x, float), kw))

    compiled.wanted, compiled.run_gn = (lambda choice: True), spy
    try:
        gauss_newton(ps, ps.x0, kernel="compiled", **opts)
    finally:
        compiled.wanted, compiled.run_gn = saved
    if not seen:
        raise RuntimeError(f"{fname}: the compiled kernel does not take this solve (not eligible)")
    problem, x, kw = seen[0]
    K = compiled.arrays(problem.kernel)
    n = max(int(kw["line_search_points"]), 1)
    args = (np.ascontiguousarray(x, float), K, np.ascontiguousarray(problem.consts, float),
            np.asarray(problem.lower, float), np.asarray(problem.upper, float), np.arange(1, n + 1) / n, K[14],
            float(kw["cost_tol"]), int(kw["max_iter"]), -1.0 if kw["ftol"] is None else float(kw["ftol"]),
            -1.0 if kw["xtol"] is None else float(kw["xtol"]), float(kw["cap"]), 1e-12)
    return args, p.layout.n_q


def agree(a: tuple, b: tuple, nq: int) -> dict:
    """How far gn_loop result ``b`` is from ``a``: iterations, stop code and trace length; the
    largest difference of x, of the design and of every iterate on the way (a converged x hides a
    different path to it), each relative to max(|a_i|, max|a|); bit-equality of the traces."""
    def rel(u, v):
        scale = max(float(np.max(np.abs(u))) if u.size else 0.0, 1e-300)
        return float(np.max(np.abs(u - v) / np.maximum(np.abs(u), scale))) if u.size else 0.0

    nt = a[8]
    same = (a[3], a[4], a[8]) == (b[3], b[4], b[8])
    out = {"iterations": [int(a[3]), int(b[3])], "stop_code": [int(a[4]), int(b[4])],
           "trace_len": [int(a[8]), int(b[8])], "x_rel": rel(a[0], b[0]), "design_rel": rel(a[0][nq:], b[0][nq:]),
           "trace_bit_equal": bool(same and np.array_equal(a[6][:nt], b[6][:nt])
                                   and np.array_equal(a[7][:nt], b[7][:nt]))}
    out["trace_rel"] = max((rel(a[6][t], b[6][t]) for t in range(nt)), default=0.0) if same else float("inf")
    out["agree"] = bool(same and out["x_rel"] <= REL and out["trace_rel"] <= REL)
    return out


def _timed(fn, inner: int) -> tuple[float, float]:
    w, c = time.perf_counter(), time.process_time()
    for _ in range(inner):
        fn()
    return (time.perf_counter() - w) / inner, (time.process_time() - c) / inner


def warm(cases: list[tuple[str, tuple]], impls: dict, reps: int) -> list[dict]:
    """Per case: every implementation's warm gn_loop, one batch each per round (a batch: ~2 ms of
    calls), rounds interleaved; medians and minima of wall and CPU time per call."""
    out = []
    for label, args in cases:
        fns = {name: (lambda f=f: f(*args)) for name, f in impls.items()}
        for fn in fns.values():
            fn()
        inner = max(1, int(2e-3 / max(_timed(fns["numba"], 3)[0], 1e-7)))
        wall: dict[str, list[float]] = {n: [] for n in fns}
        cpu: dict[str, list[float]] = {n: [] for n in fns}
        load0 = os.getloadavg()
        for _ in range(reps):
            for name, fn in fns.items():
                w, c = _timed(fn, inner)
                wall[name].append(w)
                cpu[name].append(c)
        rows = {n: {"median_us": float(np.median(wall[n]) * 1e6), "min_us": float(min(wall[n]) * 1e6),
                    "cpu_median_us": float(np.median(cpu[n]) * 1e6)} for n in fns}
        out.append({"case": label, "reps": reps, "calls_per_batch": inner, "load_before": load0,
                    "load_after": os.getloadavg(), "rows": rows})
    return out


#: one fresh process: import the kernel (numba + the kernels' module, or the extension), solve
#: Example 1 twice; prints wall and CPU seconds of each stage as JSON
_FRESH = """import json, os, sys, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, {root!r})
import numpy as np
from benchmarks.native import load, loop_args
args, _ = loop_args("fourbar_path.toml")
assert "numba" not in sys.modules
def now(): return time.perf_counter(), time.process_time()
t0 = now()
if {path!r}:
    gn = load({path!r}).gn_loop
else:
    import numba
    from natsynth.synth.solvers import _kernels
    gn = _kernels.gn_loop
t1 = now(); gn(*args); t2 = now(); gn(*args); t3 = now()
d = lambda a, b: [b[0] - a[0], b[1] - a[1]]
print(json.dumps({{"import": d(t0, t1), "first_solve": d(t1, t2), "second_solve": d(t2, t3)}}))
"""


def fresh(path: str | None, env: dict | None = None) -> dict:
    """:data:`_FRESH` in a new Python process (``path``: the extension; None: numba)."""
    r = subprocess.run([sys.executable, "-c", _FRESH.format(root=str(ROOT), path=path or "")], cwd=ROOT,
                       capture_output=True, text=True, env=env, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def startup(paths: dict[str, str], reps: int, compile_: bool) -> dict:
    """Fresh processes, interleaved: :func:`fresh` per implementation, medians of ``reps``; and,
    with ``compile_``, numba's first-ever compile of gn_loop (an empty NUMBA_CACHE_DIR, once)."""
    impls = {"numba": None, **paths}
    runs: dict[str, list[dict]] = {n: [] for n in impls}
    load0 = os.getloadavg()
    for _ in range(reps):
        for name, path in impls.items():
            runs[name].append(fresh(path))
    out: dict = {"reps": reps, "load_before": load0, "load_after": os.getloadavg(), "rows": {}}
    for name, rs in runs.items():
        row = {}
        for stage in ("import", "first_solve", "second_solve"):
            row[f"{stage}_s"] = float(np.median([r[stage][0] for r in rs]))
            row[f"{stage}_cpu_s"] = float(np.median([r[stage][1] for r in rs]))
        row["first_use_s"] = float(np.median([r["import"][0] + r["first_solve"][0] for r in rs]))
        row["first_use_cpu_s"] = float(np.median([r["import"][1] + r["first_solve"][1] for r in rs]))
        out["rows"][name] = row
    if compile_:
        with tempfile.TemporaryDirectory() as d:
            load1 = os.getloadavg()
            r = fresh(None, {**os.environ, "NUMBA_CACHE_DIR": d})
            out["numba_first_ever"] = {"first_use_s": r["import"][0] + r["first_solve"][0],
                                       "first_use_cpu_s": r["import"][1] + r["first_solve"][1],
                                       "load_before": load1, "load_after": os.getloadavg()}
    return out


def _du(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) if path.is_dir() else 0


def sizes(builds: list[dict]) -> dict:
    """Installed bytes: each extension; numba and llvmlite (packages and their .dist-info, .libs);
    numba's cache files of the kernels' modules beside them (what build_kernel writes)."""
    import llvmlite
    import numba

    site = Path(numba.__file__).resolve().parent.parent
    numba_b = sum(_du(p) for p in site.iterdir() if p.name.lower().startswith(("numba", "llvmlite")))
    cache = Path(ROOT / "synth" / "solvers" / "__pycache__")
    nb = sum(f.stat().st_size for f in cache.glob("_*kernels*.nb[ic]")) if cache.is_dir() else 0
    return {"extensions": {b["variant"]: b["size_bytes"] for b in builds}, "numba_llvmlite_bytes": numba_b,
            "numba_cache_bytes": nb, "numba_version": numba.__version__, "llvmlite_version": llvmlite.__version__}


def measure(reps: int, fresh_reps: int, compile_: bool) -> dict:
    """Every section of the module docstring, in one run."""
    import platform

    from natsynth.synth.solvers import compiled

    if not compiled.ready(wait=True):
        raise SystemExit(f"benchmarks/native.py: numba's kernel did not load: {compiled.load_error()}")
    k = compiled._state["module"]
    gcc = subprocess.run(["gcc", "-dumpfullversion"], capture_output=True, text=True).stdout.strip()
    data: dict = {"machine": f"{os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}, "
                             f"gcc {gcc}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"}
    with tempfile.TemporaryDirectory() as d:
        load0 = os.getloadavg()
        builds = [build(Path(d) / v, v) for v in VARIANTS]
        data["build"] = {"load_before": load0, "load_after": os.getloadavg(), "variants": builds}
        mods = {b["variant"]: load(b["path"]) for b in builds}
        cases = [(label, *loop_args(fname)) for label, fname in CASES]
        wiper = list(cases[1][1])
        wiper[5] = np.arange(1, TRIALS + 1) / TRIALS  # where the two differ: Φ at each trial point
        cases.append((f"wiper stage 1, {TRIALS} trial points", tuple(wiper), cases[1][2]))
        ex1 = list(cases[0][1])
        ex1[8] = 0  # max_iter 0: the call, the work arrays and one Φ — what a call costs beyond the loop
        cases.append((OVERHEAD, tuple(ex1), cases[0][2]))
        data["agreement"] = {label: {v: agree(k.gn_loop(*args), m.gn_loop(*args), nq) for v, m in mods.items()}
                             for label, args, nq in cases}
        impls = {"numba": k.gn_loop, **{f"C {v}": m.gn_loop for v, m in mods.items()}}
        data["warm"] = warm([(label, args) for label, args, _ in cases], impls, reps)
        data["startup"] = startup({f"C {b['variant']}": b["path"] for b in builds}, fresh_reps, compile_)
        data["sizes"] = sizes(builds)
    data["choice"] = choice(data)
    return data


def choice(data: dict) -> dict:
    """What the numbers say, axis by axis (C over numba ratios: > 1 means C is faster)."""
    s = data["startup"]["rows"]
    w = [c["rows"] for c in data["warm"] if c["case"] in {label for label, _ in CASES}]
    return {"first_use_numba_over_c": s["numba"]["first_use_s"] / s["C native"]["first_use_s"],
            "import_numba_over_c": s["numba"]["import_s"] / s["C native"]["import_s"],
            "warm_numba_over_c_native": [r["numba"]["median_us"] / r["C native"]["median_us"] for r in w],
            "warm_numba_over_c_portable": [r["numba"]["median_us"] / r["C portable"]["median_us"] for r in w],
            "warm_cpu_numba_over_c_native": [r["numba"]["cpu_median_us"] / r["C native"]["cpu_median_us"] for r in w],
            "all_agree": all(a["agree"] for v in data["agreement"].values() for a in v.values())}


def _us(x: float) -> str:
    return f"{x:.1f}"


def readme_table(data: dict) -> str:
    """The README section's generated part, from the JSON."""
    b = {v["variant"]: v for v in data["build"]["variants"]}
    lines = ["| case (iterations) | numba gn_loop µs (CPU) | C -march=native µs (CPU) | C portable µs (CPU) | "
             "numba ÷ C native | iterates | load |", "|---|---|---|---|---|---|---|"]
    for c in data["warm"]:
        r, a = c["rows"], data["agreement"][c["case"]]
        same = all(x["agree"] for x in a.values())
        bits = all(x["trace_bit_equal"] for x in a.values())
        it = "" if c["case"] == OVERHEAD else f" ({a['native']['iterations'][0]} it)"
        lines.append(f"| {c['case']}{it} | {_us(r['numba']['median_us'])} ({_us(r['numba']['cpu_median_us'])}) | "
                     f"{_us(r['C native']['median_us'])} ({_us(r['C native']['cpu_median_us'])}) | "
                     f"{_us(r['C portable']['median_us'])} ({_us(r['C portable']['cpu_median_us'])}) | "
                     f"{r['numba']['median_us'] / r['C native']['median_us']:.2f} | "
                     f"{'bit-equal' if bits else ('agree' if same else 'DIFFER')} "
                     f"(max rel. {max(x['x_rel'] for x in a.values()):.0e}) | "
                     f"{c['load_before'][0]:.1f}–{c['load_after'][0]:.1f} |")
    s = data["startup"]
    rows = s["rows"]
    lines += ["", "| fresh process, Example 1 | numba (cache warm) | C -march=native | C portable |",
              "|---|---|---|---|"]
    for key, what in (("import", "import: `import numba` + kernels' module / the extension"),
                      ("first_solve", "first solve (numba: loads gn_loop's cached machine code)"),
                      ("first_use", "first use = import + first solve"), ("second_solve", "second solve")):
        lines.append(f"| {what} | " + " | ".join(
            f"{rows[n][key + '_s'] * 1e3:.1f} ms (CPU {rows[n][key + '_cpu_s'] * 1e3:.1f})"
            for n in ("numba", "C native", "C portable")) + " |")
    fe = s.get("numba_first_ever")
    sz = data["sizes"]
    lines += ["", f"Install cost: the C extension's build (Cython + gcc) {b['native']['build_s']:.1f} s wall, "
              f"{b['native']['build_cpu_s']:.1f} s CPU (portable {b['portable']['build_s']:.1f} s / "
              f"{b['portable']['build_cpu_s']:.1f} s; load {data['build']['load_before'][0]:.1f}–"
              f"{data['build']['load_after'][0]:.1f})"
              + (f"; numba's first-ever compile of gn_loop (empty cache, import + first solve) "
                 f"{fe['first_use_s']:.1f} s wall, {fe['first_use_cpu_s']:.1f} s CPU "
                 f"(load {fe['load_before'][0]:.1f}–{fe['load_after'][0]:.1f})"
                 if fe else "")
              + f". Installed size: the extension {sz['extensions']['native'] / 1e3:.0f} kB "
              f"(portable {sz['extensions']['portable'] / 1e3:.0f} kB); numba {sz['numba_version']} + llvmlite "
              f"{sz['llvmlite_version']} {sz['numba_llvmlite_bytes'] / 1e6:.0f} MB, plus numba's cache of all of "
              f"natsynth's numba kernels (gn_loop is one) {sz['numba_cache_bytes'] / 1e6:.1f} MB. "
              f"Fresh processes: medians of {s['reps']} interleaved, "
              f"load {s['load_before'][0]:.1f}–{s['load_after'][0]:.1f}."]
    ch = data["choice"]
    w, wc = ch["warm_numba_over_c_native"], ch["warm_cpu_numba_over_c_native"]
    lines.append(f"\nC (-march=native) against numba, this run: first use {ch['first_use_numba_over_c']:.0f}× less "
                 f"time, the import {ch['import_numba_over_c']:.0f}×; the warm loop {min(w):.2f}–{max(w):.2f}× faster "
                 f"(CPU {min(wc):.2f}–{max(wc):.2f}×; portable {min(ch['warm_numba_over_c_portable']):.2f}–"
                 f"{max(ch['warm_numba_over_c_portable']):.2f}×); installed "
                 f"{sz['numba_llvmlite_bytes'] / sz['extensions']['native']:.0f}× smaller than numba + llvmlite; "
                 f"iterates {'the same on every case' if ch['all_agree'] else 'DIFFERENT (the timings mean nothing)'}.")
    lines.append(f"\n{data['machine']}; warm rows: medians of {data['warm'][0]['reps']} interleaved rounds of "
                 "~2 ms batches, wall (CPU) per call. `python -m benchmarks.native` wrote this and "
                 "benchmarks/native.json.")
    return "\n".join(lines)


def write_readme(data: dict) -> None:
    text = README.read_text()
    block = f"<!-- native:start -->\n{readme_table(data)}\n<!-- native:end -->"
    if "<!-- native:start -->" not in text:
        raise SystemExit("benchmarks/README.md: no <!-- native:start --> marker to write the table into")
    README.write_text(re.sub(r"<!-- native:start -->.*?<!-- native:end -->", lambda _: block, text, flags=re.S))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=31, help="warm rounds per case")
    ap.add_argument("--fresh-reps", type=int, default=5, help="fresh processes per implementation")
    ap.add_argument("--json", type=Path, default=JSON)
    ap.add_argument("--no-compile", action="store_true", help="skip numba's first-ever compile (minutes here)")
    ap.add_argument("--readme", action="store_true", help="only rewrite the README table from --json")
    a = ap.parse_args(argv)
    if a.readme:
        write_readme(json.loads(a.json.read_text()))
        return 0
    why = missing_tools()
    if why:
        print(f"benchmarks/native.py: cannot build the C kernel: {why}", file=sys.stderr)
        return 2
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    data = measure(a.reps, a.fresh_reps, not a.no_compile)
    a.json.write_text(json.dumps(data, indent=1) + "\n")
    write_readme(data)
    print(readme_table(data))
    return 0 if data["choice"]["all_agree"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
