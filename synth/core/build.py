"""What a constraint kind sees while it binds its spec fields to indices into ``z``.

:meth:`synth.core.problem.Problem.from_model` makes one :class:`BuildContext` per declared
constraint and hands it to the kind's ``build``: entity references become index arrays of the
layout, numbers become constant slots, design variable names their columns; every bad field is a
one-line :class:`SpecError` naming it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .arguments import finite as _finite
from .constraints import KINDS
from .errors import SpecError
from .model import AXES, ConstraintDecl, _at_pps, _has_at, _walk_strings, check_name

__all__ = ["BuildContext"]


class BuildContext:
    """What a constraint kind sees while it binds its fields to indices into ``z``."""

    def __init__(self, layout: Any, decl: ConstraintDecl, where: str) -> None:
        self.layout = layout
        self.decl = decl
        self.kind = KINDS[decl.kind]
        self.fields = decl.fields
        self.where = where
        self.dim = layout.model.dim
        pps = layout.model.precision_points
        if decl.label:
            try:
                check_name(decl.label, f"{where}.label", "label")
            except SpecError as e:
                self.fail("label", e.problem)
        if decl.at is not None and len(set(decl.at)) != len(decl.at):
            dup = next(a for i, a in enumerate(decl.at) if a in decl.at[:i])
            self.fail("at", f"names precision point {dup!r} twice: its rows would count twice")
        self.tied = _has_at(decl.fields)
        for fname, v in decl.fields.items():
            for s in _walk_strings(v):
                _, at, pp = s.partition("@")
                if at and pp not in layout.pp_index:
                    self.fail(fname, f"unknown precision point {pp!r} in {s!r}")
        if self.tied:
            if decl.at is not None:
                self.fail("at", "a constraint with name@pp references already says its "
                          "precision points; drop 'at'")
            self.rows: list[int | None] = [None]
            self.row_labels = ["&".join(sorted(_at_pps(decl.fields), key=layout.pp_index.__getitem__))]
            self._take: np.ndarray | None = None
        elif decl.at is not None:
            self.rows = [layout.pp_index[p] for p in decl.at]
            self.row_labels = list(decl.at)
            self._take = np.array(self.rows, np.intp)
        else:  # every precision point in order: a table is taken whole
            self.rows = list(range(len(pps)))
            self.row_labels = list(pps)
            self._take = None
        self.R = len(self.rows)

    def fail(self, fieldname: str, problem: str):
        raise SpecError(f"{self.where}.{fieldname}", problem)

    def _get(self, fieldname: str, index: int | None = None):
        if fieldname not in self.fields:
            self.fail(fieldname, "missing")
        v = self.fields[fieldname]
        if index is not None:
            if not isinstance(v, list) or index >= len(v):
                self.fail(fieldname, f"expected a list, got {v!r}")
            v = v[index]
        return v

    def list_field(self, fieldname: str) -> list:
        v = self._get(fieldname)
        if not isinstance(v, list):
            self.fail(fieldname, f"expected a list, got {v!r}")
        return v

    # -- entity references -----------------------------------------------------------------
    def ref(self, ref: Any, fieldname: str, vector: bool | None = None) -> np.ndarray:
        """Index array ``(R, dim)`` of an entity reference ``name`` or ``name@pp``."""
        if not isinstance(ref, str):
            self.fail(fieldname, f"expected a point or vector name, got {ref!r}")
        name, _, pp = ref.partition("@")
        ents = self.layout.model.entities
        if name not in ents:
            self.fail(fieldname, f"unknown point or vector {name!r}")
        ent = ents[name]
        if vector is not None and ent.vector != vector:
            self.fail(fieldname, f"{name!r} is a {'vector' if ent.vector else 'point'}; "
                      f"expected a {'vector' if vector else 'point'}")
        table = self.layout.entity_index[name]  # (N, dim)
        if pp:
            if pp not in self.layout.pp_index:
                self.fail(fieldname, f"unknown precision point {pp!r} in {ref!r}")
            return np.repeat(table[self.layout.pp_index[pp]][None, :], self.R, axis=0)
        if self.tied:
            if ent.kind != "fixed":
                self.fail(fieldname, f"{name!r} moves: in a constraint that ties precision "
                          f"points name it as {name}@<precision point>")
            return table[:1].copy()
        return table.copy() if self._take is None else table[self._take]

    def entity(self, fieldname: str) -> np.ndarray:
        """An entity field; a field that only makes sense for a point (or only for a vector,
        the kind's ``entity_roles``) refuses the other kind of entity."""
        role = self.kind.entity_roles.get(fieldname)
        return self.ref(self._get(fieldname), fieldname,
                        vector=None if role is None else role == "vector")

    def is_vector(self, ref: Any) -> bool:
        """Whether the entity reference ``name`` / ``name@pp`` names a unit vector."""
        ent = self.layout.model.entities.get(str(ref).partition("@")[0])
        return bool(ent is not None and ent.vector)

    def points(self, fieldname: str, n: int) -> list[np.ndarray]:
        v = self._get(fieldname)
        if not isinstance(v, list) or len(v) != n:
            self.fail(fieldname, f"expected a list of {n} point names, got {v!r}")
        idx = [self.ref(r, f"{fieldname}[{i}]", vector=False) for i, r in enumerate(v)]
        if len(set(v)) != n:
            self.fail(fieldname, f"names the same point twice ({v!r}): the constraint is degenerate")
        return idx

    def operand(self, fieldname: str, index: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(head, tail)`` of an operand: a vector name, or a segment ``[i, j]`` = r_j − r_i."""
        v = self._get(fieldname, index)
        fname = fieldname if index is None else f"{fieldname}[{index}]"
        if isinstance(v, str):
            return self.ref(v, fname, vector=True), self.zero()
        if isinstance(v, list) and len(v) == 2:
            tail = self.ref(v[0], f"{fname}[0]", vector=False)
            head = self.ref(v[1], f"{fname}[1]", vector=False)
            if v[0] == v[1]:
                self.fail(fname, f"segment {v!r} has zero length (same point twice)")
            return head, tail
        self.fail(fname, f"expected a vector name or a segment [from, to], got {v!r}")
        raise AssertionError  # unreachable

    def zero(self) -> np.ndarray:
        return np.full((self.R, self.dim), self.layout.const_slot(0.0), dtype=np.int64)

    # -- scalars -----------------------------------------------------------------------------
    def _scalar_value(self, v: Any, fname: str) -> int:
        if isinstance(v, str):
            if v not in self.layout.model.design:
                self.fail(fname.split(".")[-1], f"unknown design variable {v!r}")
            return self.layout.design_index[v]
        return self.layout.const_slot(_finite_ctx(self, v, fname))

    def scalar(self, fieldname: str, default: float | None = None, index: int | None = None,
               per_row: bool = False) -> np.ndarray:
        """``(R, 1)``: a design variable name, a number, or (``per_row``) ``{pp: number}``."""
        if fieldname not in self.fields:
            if default is None:
                self.fail(fieldname, "missing")
            return np.full((self.R, 1), self.layout.const_slot(default), dtype=np.int64)
        v = self._get(fieldname, index)
        fname = fieldname if index is None else f"{fieldname}[{index}]"
        if per_row and isinstance(v, dict):
            vals = self._row_dict(v, fname)
            return np.array([[self._scalar_value(x, fname)] for x in vals], dtype=np.int64)
        return np.full((self.R, 1), self._scalar_value(v, fname), dtype=np.int64)

    def angle(self, rad_field: str, deg_field: str, per_row: bool = False) -> np.ndarray:
        """An angle in rad: ``angle`` (design variable or number, rad) or ``angle_deg``."""
        has_r, has_d = rad_field in self.fields, deg_field in self.fields
        if has_r == has_d:
            self.fail(deg_field, f"give exactly one of '{rad_field}' (rad or a design "
                      f"variable) or '{deg_field}' (degrees)")
        if has_r:
            return self.scalar(rad_field, per_row=per_row)
        v = self.fields[deg_field]
        vals = self._row_dict(v, deg_field) if isinstance(v, dict) else [v] * self.R
        if not per_row and isinstance(v, dict):
            self.fail(deg_field, "expected one number")
        slots = [self.layout.const_slot(math.radians(_finite_ctx(self, x, deg_field)))
                 for x in vals]
        return np.array(slots, dtype=np.int64)[:, None]

    def _row_dict(self, v: dict, fname: str) -> list:
        out = []
        for k in v:
            if str(k) not in self.layout.pp_index:
                self.fail(f"{fname}.{k}", f"unknown precision point {k!r}")
        for label in self.row_labels:
            if label not in v:
                self.fail(fname, f"missing a value for precision point {label!r}")
            out.append(v[label])
        return out

    def per_row(self, fieldname: str, size: int) -> np.ndarray:
        """Constant targets ``(R, size)``: one list for all rows, or ``{pp: list}``."""
        v = self._get(fieldname)
        vals = self._row_dict(v, fieldname) if isinstance(v, dict) else [v] * self.R
        out = np.empty((self.R, size), dtype=np.int64)
        for r, row in enumerate(vals):
            if isinstance(row, (int, float)) and size == 1:
                row = [row]
            if not isinstance(row, list) or len(row) != size:
                self.fail(fieldname, f"expected {size} numbers per precision point, got {row!r}")
            out[r] = [self.layout.const_slot(_finite_ctx(self, x, fieldname)) for x in row]
        return out

    def components(self, fieldname: str) -> tuple[int, ...]:
        if fieldname not in self.fields:
            return tuple(range(self.dim))
        v = self.fields[fieldname]
        if not isinstance(v, list) or not v:
            self.fail(fieldname, f"expected a list of axes like [\"x\", \"z\"], got {v!r}")
        comps = tuple(self._axis_value(a, fieldname) for a in v)
        if len(set(comps)) != len(comps):
            self.fail(fieldname, "repeats an axis")
        return comps

    def axis(self, fieldname: str) -> int:
        return self._axis_value(self._get(fieldname), fieldname)

    def _axis_value(self, a: Any, fieldname: str) -> int:
        if isinstance(a, str) and a in AXES and AXES[a] < self.dim:
            return AXES[a]
        self.fail(fieldname, f"expected an axis among {list(AXES)[:self.dim]}, got {a!r}")
        raise AssertionError

    def reference_of(self, idx: np.ndarray, fieldname: str) -> np.ndarray:
        """Constants holding a reference for ``idx``: given values, else the initial values."""
        if fieldname in self.fields:
            return self.per_row(fieldname, idx.shape[1])
        lay = self.layout
        values = [float(lay.x0[i]) if i < lay.nx else lay.consts[i - lay.nx] for i in idx.ravel().tolist()]
        out = np.array([lay.const_slot(v) for v in values], dtype=idx.dtype)  # row by row, as before
        return out.reshape(idx.shape)


def _finite_ctx(ctx: BuildContext, v: Any, fname: str) -> float:
    try:
        return _finite(v, fname)
    except SpecError as e:
        ctx.fail(fname, e.problem)
        raise
