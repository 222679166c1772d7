"""Base class of every constraint kind.

A constraint kind is a small, stateless rule: given its arguments gathered from the extended
vector ``z`` (one row per precision point, or a single row for constraints that tie precision
points together) it returns the residual and the analytic Jacobian with respect to each argument.
It never sees the problem layout; :mod:`synth.core.problem` scatters its Jacobian blocks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .fields import KindFields

ROLES = ("geometric", "functional", "guard", "soft")
#: what the rows relate (``ConstraintKind.relates``)
RELATES = ("entities", "world", "itself")
#: every kind by name: a kind registers by being defined (``ConstraintKind.__init_subclass__``)
KINDS: dict[str, type[ConstraintKind]] = {}


class NoPolynomialForm(ValueError):
    """The rows of a kind are no polynomial of its arguments (:meth:`ConstraintKind.polynomial_error`)."""


class ConstraintKind(KindFields):
    """A family of equations Φ(args) = 0, vectorised over rows.

    Subclasses set ``name`` and ``role`` and implement :meth:`arg_sizes` (how many entries each
    argument has), :meth:`n_eq`, :meth:`compute_error` and :meth:`compute_jacobian`; what the
    kind is in the spec (its fields, their length powers, ``build``) is
    :class:`synth.core.constraints.fields.KindFields`. A class that sets its own ``name`` is a
    kind: defining it registers it in :data:`KINDS` (a subclass that keeps its parent's name, e.g.
    a test's variant, does not).

    A kind declares what its rows are, so no caller keeps lists of kind names:

    ``role``
        ``"geometric"`` — a fact about the mechanism (rigid lengths, joints): a hard equation of
        synthesis and of kinematic analysis. ``"functional"`` — a design requirement stated per
        precision point (path, guidance, function generation): a hard equation of synthesis, a
        *target* with its own unit and optional tolerance, dropped by kinematic analysis.
        ``"guard"`` — a requirement that keeps the design away from singular configurations
        (``linedet``): hard in synthesis, not a target, dropped by kinematic analysis. ``"soft"``
        — a regularisation row (``anchor``, minimum change): never required to vanish.
    ``functional``
        Derived: True for every role but geometric (what :meth:`synth.core.problem.Problem.from_model`'s
        ``include_functional`` and the analysis filters have always read).
    ``per_configuration``
        The kind describes one configuration of the mechanism, so kinematic analysis keeps it
        (True for geometric kinds; an instance may still not, see
        :func:`synth.core.constraints.fields.describes_configuration`).
    ``invariant_along_motion``
        The row holds by continuity along any motion once it holds at the start (handedness,
        ``triple``): a redundant equation in kinematic analysis, which may drop it.
    ``relates``
        ``"entities"`` — the rows relate entities to one another and hold whatever rigid motion
        moves them all (a distance, a dot product, a point on a line): rigidity holds them among
        entities of one body. ``"world"`` — the rows tie an entity to the world frame (a held
        coordinate, a target position). ``"itself"`` — the rows are a property of one entity on
        its own, in any frame (a unit vector's length).
    ``length_power``
        Length dimension k of each row's residual (distance rows length², angle2d rows
        dimensionless, positions length): a row is judged against ``tol · size**k``.
        ``build`` sets it per instance where it depends on the operands (unit vector or segment).
    ``polynomial_factor``
        The argument the residual divides by (angle2d's L), or None: :meth:`polynomial_error`
        is the residual times it.

    What the rows hold, read off the fields by those who build on it (the exporter, the drive,
    the suspension layout), is declared by :meth:`length_between`, :meth:`circle`,
    :meth:`point_on_line` and :meth:`parallel`: None unless the kind holds that.
    """

    role: ClassVar[str] = "geometric"
    #: Derived from ``role`` in ``__init_subclass__``: True unless the kind is geometric.
    functional: ClassVar[bool] = False
    per_configuration: ClassVar[bool] = True
    invariant_along_motion: ClassVar[bool] = False
    relates: ClassVar[str] = "entities"
    polynomial_factor: ClassVar[int | None] = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.role not in ROLES:
            raise TypeError(f"{cls.__name__}.role must be one of {ROLES}, got {cls.role!r}")
        if cls.relates not in RELATES:
            raise TypeError(f"{cls.__name__}.relates must be one of {RELATES}, got {cls.relates!r}")
        cls.functional = cls.role != "geometric"
        if "per_configuration" not in cls.__dict__:
            cls.per_configuration = cls.role == "geometric"
        if cls.__dict__.get("name"):
            old = KINDS.get(cls.name)
            if old is not None and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
                raise TypeError(f"{cls.__name__}: kind {cls.name!r} is already {old.__module__}.{old.__qualname__}")
            KINDS[cls.name] = cls

    def __init__(self, dim: int, **params: Any) -> None:
        self.dim = dim
        self.params = params

    def key(self) -> str:
        """What makes two instances of this kind compute the same thing: the class and every
        parameter, exactly (an array by its bytes: its repr rounds to 8 digits). Instances with
        one key are evaluated as one group, and the fused kernel traces each key once."""
        return f"{type(self).__module__}.{type(self).__qualname__}:{_exact(vars(self))!r}"

    @property
    def hard(self) -> bool:
        """Rows that must vanish for a synthesis to be solved (every role but soft)."""
        return self.role != "soft"

    def row_powers(self) -> np.ndarray:
        """Length dimension of each of the :meth:`n_eq` rows (see ``length_power``)."""
        return np.full(self.n_eq(), self.length_power, dtype=int)

    def measure(self, args: list[np.ndarray]) -> dict[str, Any] | None:
        """How far each row (precision point) is from its target in the target's own unit:
        ``{"off": (R,), "unit": "length" | "deg" | "1", ...}``; None when the kind has no unit
        of its own beyond its residual (then the residual, in length**k, is reported)."""
        return None

    def target(self, fields: dict[str, Any], index: list[np.ndarray], r: int, z: np.ndarray) -> dict | None:
        """The requirement of row ``r`` as a measurable target, for a run to check on MuJoCo's
        own sites: ``{"kind": "position" | "angle" | "slide", "point", "value", ...}`` with the
        values read from ``z`` through ``index``; None for a kind that states no target (every
        geometric kind). A functional kind without one is reported unchecked by the run."""
        return None

    def polynomial_error(self, args: list[np.ndarray]) -> np.ndarray:
        """The rows as polynomials of the arguments (homotopy): the residual, times argument
        ``polynomial_factor`` when the residual divides by it. Raises :class:`NoPolynomialForm`
        when the rows are no polynomial."""
        return self.compute_error(args)

    @classmethod
    def length_between(cls, fields: dict[str, Any]) -> tuple[Any, Any] | None:
        """``(the two points, the length)`` when the rows hold two points at a fixed distance
        (a rod between them), as the spec gives them; None otherwise."""
        return None

    @classmethod
    def circle(cls, fields: dict[str, Any]) -> tuple[Any, Any, Any] | None:
        """``(point, centre, radius)`` when the rows keep a point on a circle about an axis
        through the centre (an arm of a revolute); None otherwise."""
        return None

    @classmethod
    def point_on_line(cls, fields: dict[str, Any]) -> tuple[Any, Any, Any] | None:
        """``(point, origin, direction)`` when the rows put a point on the line through
        ``origin`` along ``direction`` (a vector or a segment); None otherwise."""
        return None

    @classmethod
    def parallel(cls, fields: dict[str, Any]) -> tuple[Any, Any] | None:
        """``(a, b)`` when the rows hold two operands (vectors or segments) parallel, i.e. points
        on one line; None otherwise."""
        return None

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


def _exact(v: Any) -> Any:
    """``v`` as nested tuples whose repr loses nothing (see :meth:`ConstraintKind.key`)."""
    if isinstance(v, np.ndarray):
        return ("ndarray", v.dtype.str, v.shape, v.tobytes().hex())
    if isinstance(v, dict):
        return tuple(sorted((str(k), _exact(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple)):
        return tuple(_exact(x) for x in v)
    return v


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
