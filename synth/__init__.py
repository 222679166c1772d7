"""natsynth.synth — dimensional kinematic synthesis in natural coordinates.

After Jiménez, Álvarez, Cardenal & Cuadrado, Mech. Mach. Theory 32(3) 323-341, 1997.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .errors import SpecError
from .model import Model
from .problem import Problem
from .result import SynthesisResult

# Eager: ``solve`` is also the name of the submodule synth.solve, and importing a submodule sets
# the package attribute of that name; bound here, after the import, the name stays the function.
from .solve import solve, synthesize

# Lazy (PEP 562): the spec loader (~50 ms) and the kinematic analysis (~15 ms) are imported on
# first use, not by every ``import synth`` (``natsynth validate`` needs neither; ``natsynth
# synthesize`` does not need the analysis).
_LAZY = {"Analysis": "kinematics", "Drive": "kinematics", "SweepResult": "kinematics", "load_spec": "spec"}

if TYPE_CHECKING:
    from .kinematics import Analysis, Drive, SweepResult
    from .spec import load_spec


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
