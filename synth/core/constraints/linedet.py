"""Determinant of six lines in Plücker coordinates: det[uᵢ, pᵢ × uᵢ]ᵢ₌₁..₆ − V = 0.

Line i passes through point pᵢ along uᵢ: a segment ``[p, q]`` (uᵢ = q − p) or ``[p, "vector"]``
(uᵢ = the vector). The six rows are the constraint wrenches of a rigid body held by five rods and
driven along a sixth line (e.g. the five rods of a multi-link suspension and the vertical line
through the wheel centre): the determinant is the Jacobian determinant of the knuckle's kinematic
analysis, zero at a singular configuration (limit position, change of assembly mode). Its sign is
the assembly mode and changes only through a singularity; holding V per precision point away from
zero (a design variable with a bound) keeps every precision pose on the assembly mode and on the
side of the limit positions it started on — the spatial counterpart of a ``cross2d`` branch guard.
The value does not depend on the origin (moving it multiplies the line matrix by a unimodular
block matrix). Units: length⁹ when all six lines are segments, one power less for each unit-vector
line (scaling every length by s scales each segment row by s and the three moment columns by s); scale
the row with its weight.

Give ``value`` (an equation; a number or a design variable, per precision point allowed) or a
one-sided bound, ``max`` or ``min`` (a number): the residual is then max(det − max, 0) or
min(det − min, 0), zero while the bound holds — a guard without one slack variable per
precision point, so it costs nothing when the precision points are many.
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind, NoPolynomialForm


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (length 3). np.cross moves axes and checks shapes on every call,
    which was a tenth of a motion-valid five-link synthesis (three calls per evaluation)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _cofactors(M: np.ndarray) -> np.ndarray:
    """Cofactor matrices C = ∂det/∂M of ``(R, n, n)`` matrices: det·M⁻ᵀ where M is well
    conditioned (a guarded pose is), the n² minors where it is (nearly) singular."""
    R, n, _ = M.shape
    C = np.empty_like(M)
    s = np.linalg.svd(M, compute_uv=False)
    good = s[:, -1] > 1e-8 * s[:, 0]
    if good.any():
        Mg = M[good]
        C[good] = np.linalg.det(Mg)[:, None, None] * np.swapaxes(np.linalg.inv(Mg), 1, 2)
    if not good.all():
        Mb = M[~good]
        idx = np.arange(n)
        for i in range(n):
            rows = idx[idx != i]
            for j in range(n):
                cols = idx[idx != j]
                C[~good, i, j] = (-1.0) ** (i + j) * np.linalg.det(Mb[:, rows][:, :, cols])
    return C


class LineDet(ConstraintKind):
    name = "linedet"
    length_power = 9  # default; build sets it from the operands
    # a requirement on the design (keep away from singularities), not a joint: hard in synthesis,
    # not a target, and kinematic analysis drops it
    role = "guard"
    fields = ("lines", "value", "max", "min")
    required = ("lines",)
    field_powers = {"lines": None, "value": "row", "max": "row", "min": "row"}

    @classmethod
    def row_power(cls, fields, is_vector):
        # scaling every length by s scales a segment line's row by s and every moment column by s
        lines = fields.get("lines") or []
        return 3 + sum(1 for ln in lines if isinstance(ln, list) and len(ln) == 2 and not is_vector(ln[1]))

    def polynomial_error(self, args):
        raise NoPolynomialForm("linedet (a 6×6 determinant with one-sided bounds)")

    def __init__(self, dim: int, side: str = "eq") -> None:
        super().__init__(dim, side=side)
        self.side = side

    def arg_sizes(self) -> list[int]:
        # per line: head, tail (uᵢ = head − tail) and the point pᵢ it passes through; then V
        return [3] * 18 + [1]

    def n_eq(self) -> int:
        return 1

    @staticmethod
    def _lines(args):
        u = np.stack([args[3 * i] - args[3 * i + 1] for i in range(6)], axis=1)       # (R, 6, 3)
        p = np.stack([args[3 * i + 2] for i in range(6)], axis=1)
        return u, p, np.concatenate([u, _cross(p, u)], axis=2)                       # M (R, 6, 6)

    def compute_error(self, args):
        _, _, M = self._lines(args)
        e = (np.linalg.det(M) - args[18][:, 0])[:, None]
        if self.side == "max":
            return np.maximum(e, 0.0)
        if self.side == "min":
            return np.minimum(e, 0.0)
        return e

    def compute_jacobian(self, args):
        u, p, M = self._lines(args)
        cof = _cofactors(M)
        cu, cm = cof[:, :, :3], cof[:, :, 3:]
        # d det = Σᵢ cuᵢ·duᵢ + cmᵢ·(dpᵢ × uᵢ + pᵢ × duᵢ)
        d_u = cu + _cross(cm, p)          # cm·(p × du) = du·(cm × p)
        d_p = _cross(u, cm)               # cm·(dp × u) = dp·(u × cm)
        if self.side != "eq":   # one-sided: the derivative vanishes where the bound holds
            e = np.linalg.det(M) - args[18][:, 0]
            active = (e > 0) if self.side == "max" else (e < 0)
            d_u, d_p = d_u * active[:, None, None], d_p * active[:, None, None]
        else:
            active = np.ones(u.shape[0], bool)
        jac = []
        for i in range(6):
            jac += [d_u[:, i, None, :], -d_u[:, i, None, :], d_p[:, i, None, :]]
        return jac + [-active.astype(float)[:, None, None]]

    @classmethod
    def build(cls, fields, ctx):
        if ctx.dim != 3:
            ctx.fail("kind", "linedet needs a spatial mechanism (dim = 3)")
        lines = ctx.list_field("lines")
        if len(lines) != 6:
            ctx.fail("lines", f"expected six lines, got {len(lines)}")
        ents = ctx.layout.model.entities
        idx: list[np.ndarray] = []
        for i, ln in enumerate(lines):
            fname = f"lines[{i}]"
            if not isinstance(ln, list) or len(ln) != 2 or not all(isinstance(s, str) for s in ln):
                ctx.fail(fname, f"expected [point, point] or [point, vector], got {ln!r}")
            p = ctx.ref(ln[0], f"{fname}[0]", vector=False)
            second = ents.get(ln[1].partition("@")[0])
            if second is not None and second.vector:
                idx += [ctx.ref(ln[1], f"{fname}[1]", vector=True), ctx.zero(), p]
            else:
                if ln[0] == ln[1]:
                    ctx.fail(fname, f"segment {ln!r} has zero length (same point twice)")
                idx += [ctx.ref(ln[1], f"{fname}[1]", vector=False), p, p]
        given = [k for k in ("value", "max", "min") if k in fields]
        if len(given) != 1:
            ctx.fail("value", f"give exactly one of 'value', 'max' or 'min'; got {given or 'none'}")
        side = given[0] if given[0] != "value" else "eq"
        if side != "eq" and not isinstance(fields[given[0]], (int, float)):
            ctx.fail(given[0], f"expected a number, got {fields[given[0]]!r}")
        kind = cls(3, side)
        kind.length_power = cls.row_power(fields, ctx.is_vector)
        return kind, idx + [ctx.scalar(given[0], per_row=True)]
