"""``python -m natsynth.build_kernel``: build numba's cache of the compiled Gauss-Newton kernel
(synth/solvers/compiled.py) ahead of its first use, mark it warm for ``NATSYNTH_KERNEL=auto``,
and say what that cost. Exit 1 when the kernel cannot load (numba absent: ``pip install
natsynth[fast]``), with the reason.

``--quiet`` (the detached build ``auto`` starts on a cold cache): print nothing; ``--lock FILE``:
remove that lock file when done, whatever happened."""

from __future__ import annotations

import argparse
import os
import time


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m natsynth.build_kernel", description=__doc__.splitlines()[0])
    ap.add_argument("--quiet", action="store_true", help="print nothing (exit status only)")
    ap.add_argument("--lock", help="a lock file to remove when done")
    a = ap.parse_args(argv)
    try:
        from natsynth.synth.solvers import batched_newton, blocks, compiled, verdict

        t = time.perf_counter()
        ok = compiled.built(loaders=(blocks.load, batched_newton.load_sweep, verdict.load))
        why = "" if ok else f"not available: {compiled.load_error()}"
        if not a.quiet:
            print(f"natsynth compiled kernel: {'loaded' if ok else why} in {time.perf_counter() - t:.2f} s")
        return 0 if ok else 1
    finally:
        if a.lock:
            try:
                os.remove(a.lock)
            except OSError:
                pass


if __name__ == "__main__":
    raise SystemExit(main())
