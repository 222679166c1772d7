"""natsynth.synth — dimensional kinematic synthesis in natural coordinates.

After Jiménez, Álvarez, Cardenal & Cuadrado, Mech. Mach. Theory 32(3) 323-341, 1997.

The package is layers that only look down (``docs/architecture.md``; the contract is
``[tool.importlinter]`` in pyproject.toml, checked by ``lint-imports`` in CI):

``core`` (the model, its compiled residual/Jacobian, the constraint kinds) → ``spec`` (the TOML
language) → ``solvers`` (least squares: the one front ``solve`` and its methods) → ``analysis``
(kinematics of a fixed design) → ``strategies`` (the motion-valid strategy) → ``suspension``
(hardpoint tables, metrics, tuning) → ``synthesis`` (the public ``synthesize`` and ``load_spec``)
and ``homotopy`` (certified solution sets).

Every name below is imported on first use (PEP 562): ``import natsynth.synth`` loads nothing, so
the exporter, which needs only ``core``, never pulls in a solver.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# public name -> the module (below this package) that defines it
_LAZY = {"SpecError": "core.errors", "Model": "core.model", "Problem": "core.problem",
         "SynthesisResult": "solvers.result", "solve": "solvers.front",
         "synthesize": "synthesis", "load_spec": "synthesis",
         "Analysis": "analysis.kinematics", "Drive": "analysis.kinematics",
         "SweepResult": "analysis.kinematics"}

if TYPE_CHECKING:
    from .analysis.kinematics import Analysis, Drive, SweepResult
    from .core.errors import SpecError
    from .core.model import Model
    from .core.problem import Problem
    from .solvers.front import solve
    from .solvers.result import SynthesisResult
    from .synthesis import load_spec, synthesize


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    globals()[name] = value  # once: later look-ups do not come here
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = ["Analysis", "Drive", "Model", "Problem", "SpecError", "SweepResult", "SynthesisResult", "load_spec",
           "solve", "synthesize"]
