"""natsynth — the composition layer: synthesize (synth) → export (mjcf_export) → prove (validate).

This package is the only place that imports all three; ``validate`` never imports ``synth``.
"""

from ._version import __version__

__all__ = ["RunResult", "__version__", "run"]


def __getattr__(name: str):
    # natsynth.run / natsynth.RunResult (natsynth.api) on first use: ``import natsynth`` stays as
    # cheap as the CLI's start needs (the run pulls in numpy, MuJoCo and the solvers)
    if name in ("run", "RunResult"):
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'natsynth' has no attribute {name!r}")
