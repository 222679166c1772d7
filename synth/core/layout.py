"""The layout of the extended vector ``z = [x, c]`` of a model: where each entity's coordinates
sit at each precision point (unknowns ``x``: moving entities precision point by precision point,
then the free design variables; constants ``c``: fixed and prescribed coordinates, held design
variables, literals), the start ``x0`` and the bounds. :class:`synth.core.problem.Problem` binds the
constraints to it.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import SpecError
from .model import AXES, Model

AXIS_NAMES = list(AXES)


class Layout:
    """Where every coordinate and design variable lives in ``z``."""

    def __init__(self, model: Model) -> None:
        self.model = model
        d, pps = model.dim, model.precision_points
        N = len(pps)
        #: precision point name → its position (the compile path looks names up per constraint:
        #: a list's ``index`` made compile quadratic in N)
        self.pp_index: dict[str, int] = {p: i for i, p in enumerate(pps)}
        moving = [e for e in model.entities.values() if e.kind == "moving"]
        self.entity_index: dict[str, np.ndarray] = {}
        # unknowns point by point, entity by entity, axis by axis (paper eq 31's block order)
        n_e = len(moving)
        order = np.arange(N * n_e * d, dtype=np.int64).reshape(N, n_e, d)
        q0 = np.empty((N, n_e, d))
        for j, e in enumerate(moving):
            self.entity_index[e.name] = order[:, j, :].copy()
            q0[:, j, :] = _table(e, pps, d)  # one array call per entity, not one per point
        axes = AXIS_NAMES[:d]
        # the unknowns' names on first use (150,000 strings at 10,000 points; a solve reads none)
        self._names = ([f"{e.name}.{a}@" for e in moving for a in axes], tuple(pps))
        self._x_names: list[str] | None = None
        self.n_q = q0.size
        self.design_index: dict[str, int] = {}
        free = [v for v in model.design.values() if not v.fixed]
        for i, v in enumerate(free):
            self.design_index[v.name] = self.n_q + i
        self._names += ([v.name for v in free],)
        self.x0 = np.concatenate([q0.ravel(), np.array([v.value for v in free], float)])
        self.nx = self.x0.size
        self.lower = np.full(self.nx, -math.inf)
        self.upper = np.full(self.nx, math.inf)
        for v in free:
            self.lower[self.design_index[v.name]] = v.lower
            self.upper[self.design_index[v.name]] = v.upper
        self.consts: list[float] = []
        self._slot_of: dict[float, int] = {}
        for v in model.design.values():
            if v.fixed:
                self.design_index[v.name] = self.const_slot(v.value, shared=False)
        for e in model.entities.values():
            if e.kind == "fixed":
                row = []
                for k, c in enumerate(e.value or []):
                    if isinstance(c, str):
                        if c not in model.design:
                            raise SpecError(f"{'vectors' if e.vector else 'points'}.{e.name}"
                                            f".fixed[{k}]", f"unknown design variable {c!r}")
                        row.append(self.design_index[c])
                    else:
                        row.append(self.const_slot(c, shared=False))
                self.entity_index[e.name] = np.repeat(np.array(row)[None, :], N, axis=0)
            elif e.kind == "prescribed":
                # a slot of its own per coordinate, point by point, axis by axis (const_slot's
                # unshared order), all at once
                values = _table(e, pps, d)
                start = self.nx + len(self.consts)
                self.entity_index[e.name] = start + np.arange(N * d, dtype=np.int64).reshape(N, d)
                self.consts.extend(values.ravel().tolist())

    @property
    def x_names(self) -> list[str]:
        """``entity.axis@pp`` of every coordinate unknown, then the free design variables."""
        if self._x_names is None:
            heads, pps, free = self._names
            self._x_names = [h + p for p in pps for h in heads] + free
        return self._x_names

    def const_slot(self, value: float, shared: bool = True) -> int:
        """Index in z of a constant; literals share slots, named constants get their own."""
        value = float(value)
        if shared and value in self._slot_of:
            return self._slot_of[value]
        self.consts.append(value)
        slot = self.nx + len(self.consts) - 1
        if shared:
            self._slot_of[value] = slot
        return slot

    def z_initial(self) -> np.ndarray:
        return np.concatenate([self.x0, np.array(self.consts)])


def _table(e, pps: list[str], d: int) -> np.ndarray:
    """An entity's coordinates at every precision point as one ``(N, d)`` float array."""
    rows = list(map(e.initial.__getitem__, pps))
    try:
        return np.array(rows, float)[:, :d]
    except ValueError:  # rows of different lengths (only the first d coordinates count)
        return np.array([r[:d] for r in rows], float)
