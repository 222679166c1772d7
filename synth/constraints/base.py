"""Base class of every constraint kind.

A constraint kind is a small, stateless rule: given its arguments gathered from the extended
vector ``z`` (one row per precision point, or a single row for constraints that tie precision
points together) it returns the residual and the analytic Jacobian with respect to each argument.
It never sees the problem layout; :mod:`synth.problem` scatters its Jacobian blocks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np


@dataclass
class ArgSpec:
    """One argument of a kind: a name and its size (``"d"`` = the mechanism dimension)."""

    name: str
    size: int | str


class ConstraintKind:
    """A family of equations Φ(args) = 0, vectorised over rows.

    Subclasses set ``name``, ``functional`` and implement :meth:`args_of` (how many entries each
    argument has), :meth:`n_eq`, :meth:`compute_error` and :meth:`compute_jacobian`, and
    :meth:`build`, which turns spec fields into argument references through a
    :class:`synth.model.BuildContext`.
    """

    name: ClassVar[str] = ""
    #: Functional constraints state design requirements; kinematic analysis drops them.
    functional: ClassVar[bool] = False
    #: Fields the spec may give for this kind (besides kind/name/weight/at).
    fields: ClassVar[tuple[str, ...]] = ()
    required: ClassVar[tuple[str, ...]] = ()
    #: Fields that are lengths: the spec loader requires them positive (literal or initial value).
    lengths: ClassVar[tuple[str, ...]] = ()

    def __init__(self, dim: int, **params: Any) -> None:
        self.dim = dim
        self.params = params

    def arg_sizes(self) -> list[int]:
        """Entries of each argument (its width in ``z``)."""
        raise NotImplementedError

    def n_eq(self) -> int:
        """Scalar equations per row."""
        raise NotImplementedError

    def compute_error(self, args: list[np.ndarray]) -> np.ndarray:
        """Residual, shape ``(R, n_eq)``; ``args[a]`` has shape ``(R, arg_sizes()[a])``."""
        raise NotImplementedError

    def compute_jacobian(self, args: list[np.ndarray]) -> list[np.ndarray]:
        """∂Φ/∂args[a] for every argument, each of shape ``(R, n_eq, arg_sizes()[a])``."""
        raise NotImplementedError

    @classmethod
    def build(cls, fields: dict[str, Any], ctx: Any) -> tuple[ConstraintKind, list[np.ndarray]]:
        """Make the kind and its argument index arrays (each ``(R, size)``) from spec fields."""
        raise NotImplementedError


@dataclass
class Instance:
    """A constraint kind bound to index arrays into ``z`` — one block of equations."""

    kind: ConstraintKind
    index: list[np.ndarray]
    weight: float
    label: str
    rows: list[str]
    fields: dict[str, Any] = field(default_factory=dict)

    @property
    def n_rows(self) -> int:
        return self.index[0].shape[0]

    @property
    def size(self) -> int:
        return self.n_rows * self.kind.n_eq()


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(R, 3)`` arrays (faster than np.cross for small R)."""
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )


def skew(a: np.ndarray) -> np.ndarray:
    """Row-wise skew matrices ``[a]×`` with ``[a]× b = a × b``, shape ``(R, 3, 3)``."""
    z = np.zeros(a.shape[0])
    return np.stack(
        [
            np.stack([z, -a[:, 2], a[:, 1]], axis=1),
            np.stack([a[:, 2], z, -a[:, 0]], axis=1),
            np.stack([-a[:, 1], a[:, 0], z], axis=1),
        ],
        axis=1,
    )
