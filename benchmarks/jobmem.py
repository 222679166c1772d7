"""The memory of the scaling group's whole job (issue 28, item 2): build + Problem.from_model +
solve + rank report of the N-point five-link, measured as one job, the way the acceptance line
("N = 10,000 ≤ 300 MiB") reads it.

Two figures, both needed because each misses something the other sees:

* :func:`traced_peak` — tracemalloc's peak over the whole job in this process (Python's and
  numpy's allocations; not numba's own, e.g. the lists a compiled loop returns);
* :func:`rss_peak` — a subprocess (``python -m benchmarks.jobmem --child N KERNEL``) that imports, loads
  the kernels, then does the whole job: its peak resident set above the resident set after the
  imports (everything the job touched, numba's allocations and the allocator's slack included).
  The peak is Linux's VmHWM, reset after the imports through /proc/self/clear_refs when the
  kernel allows it (else ``ru_maxrss``, whose baseline is then the imports' own peak).

Run by benchmarks/run.py's ``group_scaling``; the target takes the larger of the two. By hand:
``NATSYNTH_KERNEL=auto python -m benchmarks.jobmem [--size N] [--kernel K] [--breakdown]``
(``--breakdown``: what is live at the traced peak, by the repository line that allocated it).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def traced_peak(job) -> int:
    """Peak bytes traced by tracemalloc during ``job()`` (the whole job, one run)."""
    tracemalloc.start()
    try:
        job()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _status_kib(field: str) -> int | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _reset_hwm() -> bool:
    """Reset VmHWM to the current resident set (Linux ≥ 4.0: ``echo 5 > /proc/self/clear_refs``)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def rss_peak(N: int, kernel: str, src: Path | None = None, timeout: float = 600.0) -> dict:
    """The subprocess's figures for the whole job at ``N`` under ``kernel`` (``src``: the folder
    synth is imported from): {"rss_peak_bytes" (peak above the post-import baseline),
    "baseline_bytes", "peak_bytes", "hwm_reset"}, or {"error": ...}."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(src or ROOT), str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    p = subprocess.run([sys.executable, "-m", "benchmarks.jobmem", "--child", str(N), kernel], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=timeout)
    if p.returncode != 0:
        return {"error": (p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1]}
    return json.loads(p.stdout.strip().splitlines()[-1])


def _child(N: int, kernel: str) -> int:
    """The subprocess of :func:`rss_peak`: one whole job, its figures as one JSON line."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import numpy as np

    from benchmarks import fivelink
    from benchmarks.run import _kernels_for_scaling, _scaled_problem, _scaled_solve

    if kernel not in _kernels_for_scaling():  # imports and numba's cache load: the baseline
        print(json.dumps({"error": f"kernel {kernel} not available"}))
        return 0
    poses = fivelink.travel_poses(np.linspace(-0.1, 0.1, N))  # the targets' data, as the group
    reset = _reset_hwm()
    base = (_status_kib("VmRSS") if reset else _status_kib("VmHWM")) or 0
    _, problem, *_ = _scaled_problem(N, poses)
    _scaled_solve(problem, kernel)
    peak = _status_kib("VmHWM") or 0
    print(json.dumps({"rss_peak_bytes": (peak - base) * 1024, "baseline_bytes": base * 1024,
                      "peak_bytes": peak * 1024, "hwm_reset": reset}))
    return 0


def breakdown(job, top: int = 25) -> tuple[int, list[tuple[str, int]]]:
    """tracemalloc's peak of ``job()`` and what is live at it, by the innermost line of this
    repository that allocated it: (peak bytes, [(file:line, bytes)] largest first). Two runs: the
    first finds the peak, the second snapshots when the traced memory first comes within 1 MiB
    of it (a profile hook on every call and return)."""
    peak = traced_peak(job)
    got: dict = {"at": 0, "snap": None}

    def hook(frame, event, arg):
        cur = tracemalloc.get_traced_memory()[0]
        if cur > got["at"] + (1 << 20) and cur > 0.97 * peak:
            got["at"], got["snap"] = cur, tracemalloc.take_snapshot()

    tracemalloc.start(12)
    sys.setprofile(hook)
    try:
        job()
    finally:
        sys.setprofile(None)
        tracemalloc.stop()
    if got["snap"] is None:
        return peak, []
    root, lines = str(ROOT) + os.sep, {}
    for st in got["snap"].statistics("traceback"):
        fr = next((f for f in reversed(st.traceback) if f.filename.startswith(root)), st.traceback[0])
        key = f"{fr.filename.removeprefix(root)}:{fr.lineno}"
        lines[key] = lines.get(key, 0) + st.size
    return peak, sorted(lines.items(), key=lambda kv: -kv[1])[:top]


def main(argv: list[str]) -> int:
    import argparse

    if argv[:1] == ["--child"]:
        return _child(int(argv[1]), argv[2])
    ap = argparse.ArgumentParser(prog="python -m benchmarks.jobmem", description=(
        "The whole job's memory of the N-point five-link (build + compile + solve + rank): "
        "tracemalloc's peak here and a subprocess's peak RSS above its post-import baseline; the "
        "acceptance line (N = 10,000 ≤ 300 MiB) takes the larger. Run with NATSYNTH_KERNEL=auto for "
        "the compiled kernel."))
    ap.add_argument("--size", "-N", type=int, default=10000, help="precision points (default 10000)")
    ap.add_argument("--kernel", default="compiled", choices=["numpy", "compiled"], help="default compiled")
    ap.add_argument("--breakdown", action="store_true",
                    help="also what is live at the traced peak, by file:line (slower: two more runs)")
    a = ap.parse_args(argv)
    import numpy as np

    from benchmarks import fivelink
    from benchmarks.run import _kernels_for_scaling, _scaled_problem, _scaled_solve

    if a.kernel not in _kernels_for_scaling():
        print(f"jobmem: kernel {a.kernel} not available (numba absent, or NATSYNTH_KERNEL not auto/compiled)",
              file=sys.stderr)
        return 2
    poses = fivelink.travel_poses(np.linspace(-0.1, 0.1, a.size))

    def job():
        return _scaled_solve(_scaled_problem(a.size, poses)[1], a.kernel)

    load0 = os.getloadavg()[0]
    traced = traced_peak(job)
    rss = rss_peak(a.size, a.kernel)
    mib = 2**20
    print(f"N={a.size} {a.kernel}: traced {traced / mib:.1f} MiB, RSS above the imports "
          f"{rss.get('rss_peak_bytes', 0) / mib:.1f} MiB{'' if 'error' not in rss else ' (' + rss['error'] + ')'}; "
          f"job {max(traced, rss.get('rss_peak_bytes', 0)) / mib:.1f} MiB (≤ 300: "
          f"{'PASS' if max(traced, rss.get('rss_peak_bytes', 0)) <= 300 * mib else 'MISS'}); "
          f"load {load0:.1f}-{os.getloadavg()[0]:.1f}")
    if a.breakdown:
        peak, lines = breakdown(job)
        print(f"live at the traced peak ({peak / mib:.1f} MiB), by the repository line that allocated it:")
        for where, b in lines:
            print(f"  {b / mib:7.1f} MiB  {where}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
