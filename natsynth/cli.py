"""The ``natsynth`` command: synthesize | export | validate | run | regress."""

from __future__ import annotations

import os
import sys

# Our linear algebra is many small products; on a shared 2-core machine OpenBLAS's threads fight
# over them (N = 1000 precision points: 0.7 s on one thread, 1.3-1.7 s on two with a busy core).
# Must be set before numpy loads; a user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from synth import cli as synth_cli  # noqa: E402


def _extra(sub) -> None:
    from . import commands, pipeline

    commands.register(sub)
    pipeline.register(sub)
    __import__("natsynth.homotopy_cmd").homotopy_cmd.register(sub)


def main(argv: list[str] | None = None) -> int:
    return synth_cli.main(argv, extra=_extra)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
