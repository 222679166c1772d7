"""The ``natsynth`` command: synthesize | export | validate | run | regress.

This module is the console entry point and imports nothing heavy at module level: numpy, scipy,
MuJoCo and matplotlib take ~1 s to load, and a Ctrl-C or SIGTERM in that time must end with one
line and exit 130 / 143 like at any other moment, not with a 40-line traceback from inside numpy.
The error path itself (every command, every exit status) is :mod:`synth.errorpath`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys

# Our linear algebra is many small products; on a shared 2-core machine OpenBLAS's threads fight
# over them (N = 1000 precision points: 0.7 s on one thread, 1.3-1.7 s on two with a busy core).
# Must be set before numpy loads; a user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _early(signum, frame) -> None:
    """SIGINT/SIGTERM before synth.errorpath takes over: nothing is written yet, so end at once with
    the line and the status (raising could itself surface as a traceback from module-level code)."""
    name = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}.get(signum, str(signum))
    try:
        os.write(2, f"natsynth: error: interrupted by {name} while starting: nothing was written\n".encode())
    finally:
        os._exit(128 + signum)


if __name__ == "__main__":  # ``python -m natsynth.cli``: from the first line on, not only once main() runs
    for _s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_s, _early)


def _extra(sub) -> None:
    from . import analyze, commands, homotopy_cmd, pipeline
    from .explore import register as explore_commands  # explore, sensitivity, montecarlo

    commands.register(sub)
    pipeline.register(sub)
    explore_commands(sub)
    analyze.register(sub)  # analyze, tune
    homotopy_cmd.register(sub)


def main(argv: list[str] | None = None) -> int:
    old = {}
    try:
        for s in (signal.SIGINT, signal.SIGTERM):
            old[s] = signal.signal(s, _early)
    except ValueError:  # not the main thread: Python allows no handlers there
        pass
    try:
        from synth import cli as synth_cli  # numpy, scipy: the slow part

        return synth_cli.main(argv, extra=_extra)  # installs the full error path itself
    except KeyboardInterrupt:  # a handler other than ours was active (main() called from Python)
        print("natsynth: error: interrupted by SIGINT while starting: nothing was written", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 — a broken install (ImportError...): still one line
        if "--debug" in (sys.argv if argv is None else argv):
            raise
        print(f"natsynth: internal error: {type(e).__name__}: {e} (run with --debug for the traceback)",
              file=sys.stderr)
        return 3
    finally:
        with contextlib.suppress(ValueError):
            for s, h in old.items():
                # called from Python (tests): the caller's handlers back; as a program, a signal while
                # the interpreter shuts down ends quietly too (stdout is flushed by now)
                signal.signal(s, h if argv is not None else _early)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
