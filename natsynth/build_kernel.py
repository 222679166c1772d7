"""``python -m natsynth.build_kernel``: build numba's cache of the compiled Gauss-Newton kernel
(synth/solvers/compiled.py) ahead of its first use, and say what that cost. Exit 1 when the
kernel cannot load (numba absent: ``pip install natsynth[fast]``), with the reason."""

from __future__ import annotations

import time


def main() -> int:
    from natsynth.synth.solvers import compiled

    t = time.perf_counter()
    ok = compiled.ready(wait=True)
    why = "" if ok else f"not available: {compiled.load_error()}"
    print(f"natsynth compiled kernel: {'loaded' if ok else why} in {time.perf_counter() - t:.2f} s")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
