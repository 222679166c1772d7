"""The ``natsynth`` command: synthesize | export | validate | run | regress.

This module is the console entry point and imports nothing heavy at module level: numpy, scipy,
MuJoCo and matplotlib take ~1 s to load, and a Ctrl-C or SIGTERM in that time must end with one
line and exit 130 / 143 like at any other moment, not with a 40-line traceback from inside numpy.
The error path itself (every command, every exit status) is :mod:`synth.errorpath`.
"""

from __future__ import annotations

import os
import signal
import sys

# Our linear algebra is many small products; on a shared 2-core machine OpenBLAS's threads fight
# over them (N = 1000 precision points: 0.7 s on one thread, 1.3-1.7 s on two with a busy core).
# Must be set before numpy loads; a user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


class _EarlyInterrupt(KeyboardInterrupt):
    """A signal before synth.errorpath is loaded (it carries ``signum`` like errorpath.Interrupted)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _early(signum, frame) -> None:
    raise _EarlyInterrupt(signum)


if __name__ == "__main__":  # ``python -m natsynth.cli``: from the first line on, not only once main() runs
    for _s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_s, _early)


def _extra(sub) -> None:
    from . import commands, pipeline

    commands.register(sub)
    pipeline.register(sub)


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
    except KeyboardInterrupt as e:  # only before synth.cli.main took over (it catches everything)
        name = signal.Signals(getattr(e, "signum", signal.SIGINT)).name
        try:
            print(f"natsynth: error: interrupted by {name} while starting: nothing was written", file=sys.stderr)
        except Exception:  # noqa: BLE001 — stderr gone: the exit status still says it
            pass
        return 128 + int(getattr(e, "signum", signal.SIGINT))
    except Exception as e:  # noqa: BLE001 — a broken install (ImportError...): still one line
        if "--debug" in (sys.argv if argv is None else argv):
            raise
        print(f"natsynth: internal error: {type(e).__name__}: {e} (run with --debug for the traceback)",
              file=sys.stderr)
        return 3
    finally:
        if argv is not None:  # called in-process (tests): leave the caller's handlers as they were; as
            for s, h in old.items():  # a program, keep ours until exit (a late Ctrl-C: no traceback)
                signal.signal(s, h)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
