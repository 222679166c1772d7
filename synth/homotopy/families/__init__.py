"""Problem families with small formulations: a family recognises a model's structure, names its
parameters (the numbers that change from one instance to the next: pivots, precision points),
evaluates a square polynomial ``System`` in its own few unknowns (synth.homotopy.tracker), and
maps each of its solutions one-to-one to the natural-coordinate unknowns of the model.

A family registers by being defined (a :class:`Family` subclass with its own ``key``), one module
per family in this package, like constraint kinds: importing the package imports every module,
and no list names a family. :func:`family_of` is the one dispatch.

Its generic solution set (found once by monodromy at a random complex parameter point) is stored
under ``start_file`` (synth/homotopy/data/ for the bundled ones, else the user cache): see
:mod:`synth.homotopy.startstore`.
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import ClassVar

import numpy as np

from ...core.model import Model

#: every family by its structure key
FAMILIES: dict[str, Family] = {}


class Family:
    """One family (subclass and set ``key``, ``n``, ``k``; the instance is registered).

    key        the structure key (names the stored start set; bump its version when F changes)
    n, k       unknowns and parameters of F
    start_file the stored start set's file name (default ``key + ".npz"``)
    expected   the generic root count, when known from an independent computation (monodromy
               stops when it is reached; otherwise it stops after quiet loops)
    describe   one line naming the family (printed when explore picks it)

    Optional: ``bertini_solutions(p, seed) -> (N, n) array | None``, every finite solution at
    real ``p`` by Bertini 2 (the fallback for paths the tracker lost; None without Bertini).
    """

    key: ClassVar[str] = ""
    n: ClassVar[int] = 0
    k: ClassVar[int] = 0
    expected: ClassVar[int | None] = None
    describe: ClassVar[str] = ""

    def __init_subclass__(cls, **kw) -> None:
        super().__init_subclass__(**kw)
        if cls.key:
            if cls.key in FAMILIES:
                raise ValueError(f"family key {cls.key!r} defined twice")
            FAMILIES[cls.key] = cls()

    @property
    def start_file(self) -> str:
        return f"{self.key}.npz"

    def matches(self, model: Model) -> bool:
        raise NotImplementedError

    def parameters(self, model: Model) -> np.ndarray:
        """(k,) complex: this instance's point in parameter space."""
        raise NotImplementedError

    def F(self, x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The square system, batched: x (m, n), p (m, k) -> f (m, n), f_x (m, n, n), f_p (m, n, k)."""
        raise NotImplementedError

    def to_model_x(self, problem, x_family: np.ndarray) -> np.ndarray:
        """The natural-coordinate x (complex) of one family solution (n,)."""
        raise NotImplementedError

    def random_instance(self, rng: np.random.Generator) -> np.ndarray:
        """Real parameters of a generic instance (tests and benchmarks: 'another instance')."""
        return rng.standard_normal(self.k)


def family_of(model: Model) -> Family | None:
    """The family whose structure ``model`` has, or None (then the generic path applies)."""
    for fam in FAMILIES.values():
        try:
            if fam.matches(model):
                return fam
        except (KeyError, ValueError, TypeError, AttributeError, IndexError):
            continue
    return None


for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["FAMILIES", "Family", "family_of"]
