"""natsynth.synth — dimensional kinematic synthesis in natural coordinates.

After Jiménez, Álvarez, Cardenal & Cuadrado, Mech. Mach. Theory 32(3) 323-341, 1997.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

# Lazy (PEP 562): every public name is imported on first use, so ``import natsynth.synth.model``
# (the exporter, validate's tests) loads the model, not the solvers (~30 modules) with it; the
# spec loader (~50 ms) and the kinematic analysis (~15 ms) wait for ``load_spec`` / ``Analysis``.
_LAZY = {"Analysis": "kinematics", "Drive": "drives", "Model": "model", "Problem": "problem",
         "SpecError": "errors", "SweepResult": "kinematics", "SynthesisResult": "result",
         "load_spec": "spec", "solve": "solve", "synthesize": "solve"}

if TYPE_CHECKING:
    from .drives import Drive
    from .errors import SpecError
    from .kinematics import Analysis, SweepResult
    from .model import Model
    from .problem import Problem
    from .result import SynthesisResult
    from .solve import solve, synthesize
    from .spec import load_spec


class _Package(types.ModuleType):
    """The package module: the name ``solve`` is the function, never the submodule of that name."""

    def __setattr__(self, name: str, value: Any) -> None:
        # importing the submodule synth.solve (which assembly, motion, ... do) sets the package
        # attribute ``solve`` to it; left alone, ``from natsynth.synth import solve`` would then give
        # the module. ``__getattr__`` below binds the function on first use instead.
        if name == "solve" and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    globals()[name] = value  # once: later look-ups do not come here
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = ["Analysis", "Drive", "Model", "Problem", "SpecError", "SweepResult",
           "SynthesisResult", "load_spec", "solve", "synthesize"]
