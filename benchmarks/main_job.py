"""The main job's wall time: ``natsynth run examples/five_link_motion.toml`` (issue 28, item 3).

    python3 benchmarks/main_job.py [--runs 7] [--kernels unset,auto] [--inline] [--wait-quiet S]
                                   [--trace N] [--fresh] [--json PATH]

* warm rows: ``runs`` rounds of fresh subprocesses, one run of every variant a round (the order
  reversed every other round), after one untimed round: the figures in the forked worker (the
  default) under each NATSYNTH_KERNEL of ``--kernels`` (``unset``: the command as a user types it,
  numpy in a one-shot run; ``auto``: numba and the kernels loaded because their cache is warm),
  and with ``--inline`` the figures in process (``NATSYNTH_FIGURES=inline``). ``worker`` in the
  record is the invoking shell's NATSYNTH_KERNEL's row. Bytecode is cached the way an installed
  package has it (``PYTHONDONTWRITEBYTECODE`` removed, bytecode in a temporary
  ``PYTHONPYCACHEPREFIX``, so the checkout is left alone); the environment (font cache, kernel
  cache, the shell's NATSYNTH_KERNEL) is stated. Per run: wall (monotonic, start to reaped), CPU
  of the whole process tree (``os.wait4``), the CPU of the command's own process alone (the
  critical path's work when the worker runs beside it, written by the runner at exit) and the
  load before it; the load before and after the block. The runner ends as the console script
  does (``natsynth.cli.exit_now``: the interpreter's teardown is not in the wall time).
  ``--wait-quiet S`` first waits up to S seconds for the load to fall below 1. Medians.
* ``--trace N``: on a loaded machine the pairs' wall times say little about the overlap; these
  runs time the worker's events in CPU seconds of each process and estimate what an idle 2-core
  machine would take (the worker starts at the fork, warms up, draws each figure when it is
  free and asked; the parent waits, then finishes): an estimate, without I/O.
* ``--fresh``: the first-ever run after install: the checkout built as a wheel, installed into a
  new venv outside the checkout (``pip install``), a new ``MPLCONFIGDIR`` (matplotlib builds its
  font list on first import) and every ``__pycache__`` of the venv removed; then the same run
  once more (bytecode and font cache now warm), and a third variant with pip's own bytecode kept
  and only the font cache fresh (the font cache's share).

Absolute times on the shared development machine are inflated by the other processes: the load
is printed with every figure; ratios and CPU seconds travel better. Nothing asserts on time.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "examples" / "five_link_motion.toml"
# the command run in process; the command's own CPU (RUSAGE_SELF) goes to $NATSYNTH_BENCH_SELF at exit;
# then it ends as the console script does (natsynth.cli.exit_now: no interpreter teardown; a checkout
# older than exit_now ends by sys.exit, as its console script did)
RUNNER = ("import os, resource, sys\n"
          "from natsynth import cli\n"
          "rc = cli.main(sys.argv[1:])\n"
          "ru = resource.getrusage(resource.RUSAGE_SELF)\n"
          "open(os.environ['NATSYNTH_BENCH_SELF'], 'w').write(repr(ru.ru_utime + ru.ru_stime))\n"
          "getattr(cli, 'exit_now', sys.exit)(rc)\n")


# the same command with the worker's events timed in CPU seconds of each process (parent: at the
# fork, at every figure asked for, around the wait; worker: before and after every figure)
TRACER = ("import json, os, sys, time\n"
          "import natsynth.plots_worker as pw\n"
          "TR = os.environ['NATSYNTH_BENCH_TRACE']\n"
          "ev = {}\n"
          "class Traced:\n"
          "    def __init__(self, fn, name): self.fn, self.name = fn, name\n"
          "    def __call__(self, *a, **k):\n"
          "        t0 = time.process_time(); self.fn(*a, **k)\n"
          "        open(TR + '.child', 'a').write(json.dumps([self.name, t0, time.process_time()]) + '\\n')\n"
          "init, submit, finish = pw.FigureWorker.__init__, pw.FigureWorker.submit, pw.FigureWorker.finish\n"
          "def i(self, *a, **k): ev['fork'] = time.process_time(); init(self, *a, **k)\n"
          "def s(self, n, fn, *a, **k):\n"
          "    ev.setdefault('asks', []).append([n, time.process_time()]); submit(self, n, Traced(fn, n), *a, **k)\n"
          "def f(self):\n"
          "    ev['wait'] = time.process_time(); w = time.monotonic(); finish(self)\n"
          "    ev['waited_wall'] = time.monotonic() - w; ev['waited'] = time.process_time()\n"
          "pw.FigureWorker.__init__, pw.FigureWorker.submit, pw.FigureWorker.finish = i, s, f\n"
          "from natsynth import cli\n"
          "rc = cli.main(sys.argv[1:]); ev['exit'] = time.process_time()\n"
          "json.dump(ev, open(TR + '.parent', 'w')); getattr(cli, 'exit_now', sys.exit)(rc)\n")


def trace(runs: int, python: str = sys.executable) -> dict:
    """What an idle 2-core machine would take, from each process's CPU seconds: the worker starts
    at the fork, warms up, and draws each figure when it is free and the figure has been asked
    for; the parent waits for it, then finishes. An estimate (no I/O, no start-up of the
    interpreter before its first instruction), printed beside the load it was measured at."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="natsynth-mainjob-trace-") as tmp:
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE", "NATSYNTH_FIGURES")}
        env.update(PYTHONPATH=str(ROOT), PYTHONPYCACHEPREFIX=str(Path(tmp) / "pycache"), MPLBACKEND="Agg")
        for k in range(runs + 1):
            tr = str(Path(tmp) / f"trace{k}")
            load = _load()
            _timed([python, "-c", TRACER, "run", str(SPEC), "--out", str(Path(tmp) / "out")],
                   {**env, "NATSYNTH_BENCH_TRACE": tr})
            if not k:
                continue                              # the warm-up (bytecode)
            ev = json.loads(Path(tr + ".parent").read_text())
            jobs = [json.loads(line) for line in Path(tr + ".child").read_text().splitlines()]
            t = ev["fork"] + jobs[0][1]               # the worker's CPU before its first figure: its warm-up
            for (_n, c0, c1), (_, asked) in zip(jobs, ev["asks"]):   # in submission order (a figure
                t = max(t, asked) + (c1 - c0)                          # may come in two jobs)
            after = ev["exit"] - ev["waited"]
            rows.append({"load": load, "parent_cpu_s": round(ev["exit"], 3), "fork_at": round(ev["fork"], 3),
                         "worker_warm_up_s": round(jobs[0][1], 3),
                         "jobs": [{"figure": n, "asked_at": round(asked, 3), "cpu_s": round(c1 - c0, 3)}
                                  for (n, c0, c1), (_, asked) in zip(jobs, ev["asks"])],
                         "parent_waits_from": round(ev["wait"], 3), "worker_done_at": round(t, 3),
                         "idle_estimate_s": round(max(ev["wait"], t) + after, 3),
                         "waited_wall_s_at_this_load": round(ev["waited_wall"], 3)})
    return {"runs": rows, "idle_estimate_median_s": round(statistics.median(r["idle_estimate_s"] for r in rows), 3),
            "NATSYNTH_KERNEL": os.environ.get("NATSYNTH_KERNEL", "unset")}


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()] if hasattr(os, "getloadavg") else []


def _timed(argv: list[str], env: dict[str, str], cwd: Path | None = None) -> dict[str, float]:
    t0 = time.monotonic()
    p = subprocess.Popen(argv, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.monotonic() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    err = p.stderr.read().decode(errors="replace") if p.stderr else ""
    if p.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(argv)}: exit {p.returncode}: {err.strip()[-300:]}")
    return {"wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime, "exit": p.returncode}


#: the kernel settings the warm rows time, interleaved: ``unset`` is the command as a user types it
#: (one-shot: numpy, synth.solvers.compiled), ``auto`` the kernel loaded because its cache is warm
KERNELS = ("unset", "auto")


def _kernel_env(env: dict[str, str], kernel: str) -> dict[str, str]:
    e = {k: v for k, v in env.items() if k != "NATSYNTH_KERNEL"}
    return e if kernel == "unset" else {**e, "NATSYNTH_KERNEL": kernel}


def environment(python: str = sys.executable) -> dict:
    """What the warm rows run with, stated in the record: bytecode, matplotlib's font cache, numba's
    kernel cache (its warm marker, synth.solvers.compiled.warm) and the invoking NATSYNTH_KERNEL."""
    probe = subprocess.run([python, "-c", "from natsynth.synth.solvers import compiled; print(compiled.warm())"],
                           env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True)
    return {"bytecode": "cached (a temporary PYTHONPYCACHEPREFIX, written by the untimed first round)",
            "MPLCONFIGDIR": os.environ.get("MPLCONFIGDIR", "unset: matplotlib's default, its font cache warm"),
            "kernel_cache_warm": probe.stdout.strip() == "True",
            "NATSYNTH_KERNEL_of_the_invoking_shell": os.environ.get("NATSYNTH_KERNEL", "unset"),
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "unset (natsynth.cli sets 1)")}


def wait_quiet(limit_s: float, below: float = 1.0) -> dict:
    """Wait up to ``limit_s`` for the 1-minute load to fall below ``below`` (the line is judged at
    load < 1); the record says how long it waited and the load it started at."""
    t0, first = time.monotonic(), _load()
    while limit_s > 0 and time.monotonic() - t0 < limit_s and _load() and _load()[0] >= below:
        time.sleep(5)
    return {"waited_s": round(time.monotonic() - t0, 1), "load_when_asked": first, "load_at_start": _load()}


def warm(runs: int, python: str = sys.executable, kernels: tuple[str, ...] = KERNELS, inline: bool = False) -> dict:
    """``runs`` rounds of the main job, one run of every variant a round (the figure worker under
    each of ``kernels``; with ``inline`` also the figures in process, the environment's kernel),
    the order reversed every other round so a drift of the load falls on every variant alike,
    after one untimed round (bytecode, file cache). The load before the block and before every run."""
    with tempfile.TemporaryDirectory(prefix="natsynth-mainjob-") as tmp:
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE", "NATSYNTH_FIGURES")}
        env.update(PYTHONPATH=str(ROOT), PYTHONPYCACHEPREFIX=str(Path(tmp) / "pycache"), MPLBACKEND="Agg")
        variants = {f"worker_kernel_{k}": _kernel_env({**env, "NATSYNTH_FIGURES": "worker"}, k) for k in kernels}
        if inline:
            variants["inline"] = {**env, "NATSYNTH_FIGURES": "inline"}
        rows: dict[str, list[dict]] = {name: [] for name in variants}
        load_block = _load()
        for k in range(runs + 1):                      # k = 0: the untimed round (bytecode, file cache)
            for name in (list(variants) if k % 2 else list(variants)[::-1]):
                self_file = Path(tmp) / f"self-{name}"
                load = _load()
                r = _timed([python, "-c", RUNNER, "run", str(SPEC), "--out", str(Path(tmp) / f"out-{name}")],
                           {**variants[name], "NATSYNTH_BENCH_SELF": str(self_file)})
                r["own_cpu_s"] = float(self_file.read_text())
                r["load_1min_before"] = load[0] if load else None
                if k:
                    rows[name].append(r)
        load_end = _load()

    def summary(name: str) -> dict:
        rs = rows[name]
        out = {key: round(statistics.median(r[key] for r in rs), 3) for key in ("wall_s", "cpu_s", "own_cpu_s")}
        out["wall_s_min_max"] = [round(min(r["wall_s"] for r in rs), 3), round(max(r["wall_s"] for r in rs), 3)]
        out["load_1min_before_runs"] = [min(r["load_1min_before"] for r in rs), max(r["load_1min_before"] for r in rs)]
        out["NATSYNTH_KERNEL"] = variants[name].get("NATSYNTH_KERNEL", "unset")
        out["runs"] = [{k: round(v, 3) for k, v in r.items()} for r in rs]
        return out

    out: dict = {"runs": runs, "load_before_block": load_block, "load_after_block": load_end,
                 # the key benchmarks/docs.py reads: the load before every round (and after the last)
                 "load_before_after_each_pair": [[r["load_1min_before"]] for r in rows[next(iter(rows))]] + [load_end],
                 "by_variant": {name: summary(name) for name in rows}}
    # "worker": the command under the invoking shell's NATSYNTH_KERNEL (the line's row in the docs)
    mine = f"worker_kernel_{os.environ.get('NATSYNTH_KERNEL', 'unset')}"
    out["worker"] = out["by_variant"].get(mine) or out["by_variant"][next(iter(rows))]
    if len(kernels) > 1 and "worker_kernel_unset" in rows and "worker_kernel_auto" in rows:
        pairs = list(zip(rows["worker_kernel_unset"], rows["worker_kernel_auto"]))
        out["auto_minus_unset_median_of_rounds"] = {key: round(statistics.median(b[key] - a[key] for a, b in pairs), 3)
                                                    for key in ("wall_s", "cpu_s", "own_cpu_s")}
    return out


def _strip_pycache(root: Path) -> None:
    for d in list(root.rglob("__pycache__")):
        shutil.rmtree(d, ignore_errors=True)


def fresh(python: str = sys.executable) -> dict:
    """The first-ever run after install, in a new venv outside the checkout."""
    with tempfile.TemporaryDirectory(prefix="natsynth-fresh-") as tmp:
        t = Path(tmp)
        subprocess.run([python, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(t / "whl"), str(ROOT)],
                       check=True, stdout=subprocess.DEVNULL)
        base = getattr(sys, "_base_executable", python)
        subprocess.run([base, "-m", "venv", str(t / "venv")], check=True)
        vpy = str(t / "venv" / "bin" / "python")
        wheel = next((t / "whl").glob("natsynth-*.whl"))
        subprocess.run([vpy, "-m", "pip", "install", "-q", str(wheel)], check=True, stdout=subprocess.DEVNULL)
        (t / "run").mkdir()
        shutil.copy(SPEC, t / "run" / SPEC.name)
        env = {k: v for k, v in os.environ.items()
               if k not in ("PYTHONDONTWRITEBYTECODE", "PYTHONPATH", "PYTHONPYCACHEPREFIX", "NATSYNTH_FIGURES")}
        res: dict = {"load_before": _load(), "NATSYNTH_KERNEL": os.environ.get("NATSYNTH_KERNEL", "unset")}

        def once(out: str, mpl: str) -> dict:
            own = t / f"self-{out}"
            e = {**env, "MPLCONFIGDIR": str(t / mpl), "NATSYNTH_BENCH_SELF": str(own)}
            r = _timed([vpy, "-c", RUNNER, "run", SPEC.name, "--out", out], e, t / "run")
            r["own_cpu_s"] = float(own.read_text())
            return r

        # pip's own bytecode kept, only matplotlib's font cache new: the font cache's share
        res["fresh_font_cache_only"] = once("o0", "mpl0")
        _strip_pycache(t / "venv")
        res["first_ever"] = once("o1", "mpl1")      # no bytecode, no font cache
        res["second"] = once("o2", "mpl1")
        res["load_after"] = _load()
        return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--kernels", default=",".join(KERNELS),
                    help="NATSYNTH_KERNEL settings timed, interleaved (unset: the command as a user types it)")
    ap.add_argument("--inline", action="store_true", help="also the figures in process (the worker's A/B)")
    ap.add_argument("--wait-quiet", type=float, default=0.0, metavar="S",
                    help="wait up to S seconds for the 1-minute load to fall below 1 before the warm rows")
    ap.add_argument("--fresh", action="store_true", help="also time the first-ever run in a new venv")
    ap.add_argument("--no-warm", action="store_true", help="skip the warm pairs")
    ap.add_argument("--trace", type=int, default=0, metavar="N",
                    help="N runs with the worker's events timed: an idle 2-core estimate from CPU seconds")
    ap.add_argument("--json", help="write the results here (committed only as the lead's final word)")
    a = ap.parse_args(argv)
    bad = sorted(set(k.strip() for k in a.kernels.split(",")) - {"unset", "numpy", "auto", "compiled", ""})
    if bad:
        ap.error(f"--kernels: {', '.join(bad)}: expected unset, numpy, auto or compiled")
    res: dict = {"command": f"natsynth run {SPEC.relative_to(ROOT)} --out DIR", "cores": os.cpu_count()}
    if not a.no_warm:
        res["environment"] = environment()
        res["quiet"] = wait_quiet(a.wait_quiet)
        res["warm"] = warm(a.runs, kernels=tuple(k.strip() for k in a.kernels.split(",") if k.strip()),
                           inline=a.inline)
    if a.trace:
        res["trace"] = trace(a.trace)
    if a.fresh:
        res["fresh"] = fresh()
    text = json.dumps(res, indent=1)
    print(text)
    if a.json:
        Path(a.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
