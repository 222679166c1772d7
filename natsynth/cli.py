"""The ``natsynth`` command: synthesize | export | validate | run | regress."""

from __future__ import annotations

import sys

from synth import cli as synth_cli


def _extra(sub) -> None:
    from . import commands, pipeline

    commands.register(sub)
    pipeline.register(sub)


def main(argv: list[str] | None = None) -> int:
    return synth_cli.main(argv, extra=_extra)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
