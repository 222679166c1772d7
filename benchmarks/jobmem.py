"""The memory of the scaling group's whole job (issue 28, item 2): build + Problem.from_model +
solve + rank report of the N-point five-link, measured as one job, the way the acceptance line
("N = 10,000 ≤ 300 MiB") reads it.

Two figures, both needed because each misses something the other sees:

* :func:`traced_peak` — tracemalloc's peak over the whole job in this process (Python's and
  numpy's allocations; not numba's own, e.g. the lists a compiled loop returns);
* :func:`rss_peak` — a subprocess (``python -m benchmarks.jobmem N KERNEL``) that imports, loads
  the kernels, then does the whole job: its peak resident set above the resident set after the
  imports (everything the job touched, numba's allocations and the allocator's slack included).
  The peak is Linux's VmHWM, reset after the imports through /proc/self/clear_refs when the
  kernel allows it (else ``ru_maxrss``, whose baseline is then the imports' own peak).

Run by benchmarks/run.py's ``group_scaling``; the target takes the larger of the two.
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
    p = subprocess.run([sys.executable, "-m", "benchmarks.jobmem", str(N), kernel], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=timeout)
    if p.returncode != 0:
        return {"error": (p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1]}
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv: list[str]) -> int:
    N, kernel = int(argv[0]), argv[1]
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


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
