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
        self.x_names: list[str] = []
        x0: list[float] = []
        moving = [e for e in model.entities.values() if e.kind == "moving"]
        self.entity_index: dict[str, np.ndarray] = {}
        for e in moving:
            self.entity_index[e.name] = np.empty((N, d), dtype=np.int64)
        # unknowns point by point, entity by entity, axis by axis (paper eq 31's block order)
        n_e = len(moving)
        order = np.arange(N * n_e * d, dtype=np.int64).reshape(N, n_e, d)
        for j, e in enumerate(moving):
            self.entity_index[e.name] = order[:, j, :].copy()
        if n_e:
            # one array call for all points (a stack per precision point was a tenth of a compile
            # at 10,000 of them)
            x0.extend(np.array([[e.initial[p][:d] for e in moving] for p in pps], float).ravel().tolist())
        axes = AXIS_NAMES[:d]
        self.x_names.extend(f"{e.name}.{a}@{p}" for p in pps for e in moving for a in axes)
        self.n_q = len(x0)
        self.design_index: dict[str, int] = {}
        free = [v for v in model.design.values() if not v.fixed]
        for v in free:
            self.design_index[v.name] = len(x0)
            self.x_names.append(v.name)
            x0.append(v.value)
        self.nx = len(x0)
        self.x0 = np.array(x0)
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
                t = np.empty((N, d), dtype=np.int64)
                for i, p in enumerate(pps):
                    for k in range(d):
                        t[i, k] = self.const_slot(float(e.initial[p][k]), shared=False)
                self.entity_index[e.name] = t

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
