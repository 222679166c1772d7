"""Design-space exploration on Dask: multi-start atlases (``natsynth explore``), implicit-function
sensitivities (``natsynth sensitivity``) and tolerance Monte Carlo (``natsynth montecarlo``)."""

from __future__ import annotations


def register(sub) -> None:
    """Add the sub-commands to ``natsynth``'s parser (called from natsynth.cli)."""
    from .cli import register as _register

    _register(sub)
