"""Linear combination (paper eqs 6-7 in 3D form): r − r₀ − Σⱼ cⱼ eⱼ = 0.

Fixes a point (with ``origin``) or a vector (no origin) in a body frame spanned by the basis
operands eⱼ; the coefficients cⱼ are design variables (local coordinates of the point).
"""

from __future__ import annotations

import numpy as np

from .base import ConstraintKind
from .fields import point_power


def _coefficient_powers(c: dict, isv) -> list[int]:
    # r − r₀ = Σ cⱼ eⱼ: cⱼ carries the point's length power less the operand's own
    rp = 0 if isv(c.get("point")) else 1
    return [rp - (0 if isinstance(b, str) else 1) for b in (c.get("basis") or [])]


class LinComb(ConstraintKind):
    name = "lincomb"
    length_power = 1  # default; build sets it from the operands
    fields = ("point", "origin", "basis", "coefficients")
    required = ("point", "basis", "coefficients")
    # ``point`` is a point with an ``origin`` and a vector without one (checked in build)
    entity_roles = {"origin": "point"}
    field_powers = {"point": None, "origin": None, "basis": None, "coefficients": _coefficient_powers}

    @classmethod
    def row_power(cls, fields, is_vector):
        return point_power(fields, is_vector)

    def __init__(self, dim: int, n_basis: int) -> None:
        super().__init__(dim, n_basis=n_basis)
        self.n_basis = n_basis

    def arg_sizes(self) -> list[int]:
        d = self.dim
        return [d, d] + [d, d] * self.n_basis + [1] * self.n_basis

    def n_eq(self) -> int:
        return self.dim

    def _split(self, args):
        nb = self.n_basis
        heads = args[2:2 + 2 * nb:2]
        tails = args[3:3 + 2 * nb:2]
        coefs = args[2 + 2 * nb:]
        return args[0], args[1], heads, tails, coefs

    def compute_error(self, args):
        r, r0, heads, tails, coefs = self._split(args)
        e = r - r0
        for h, t, c in zip(heads, tails, coefs):
            e = e - c * (h - t)
        return e

    def compute_jacobian(self, args):
        r, r0, heads, tails, coefs = self._split(args)
        R = r.shape[0]
        eye = np.broadcast_to(np.eye(self.dim), (R, self.dim, self.dim))
        jac = [eye, -eye]
        for c in coefs:
            jc = -c[:, 0, None, None] * eye
            jac += [jc, -jc]
        jac += [-(h - t)[:, :, None] for h, t in zip(heads, tails)]
        return jac

    @classmethod
    def build(cls, fields, ctx):
        basis = ctx.list_field("basis")
        coefs = ctx.list_field("coefficients")
        if not basis:
            ctx.fail("basis", "is empty: give at least one basis operand")
        for j in range(len(basis)):
            if basis[j] in basis[:j]:
                ctx.fail(f"basis[{j}]", f"repeats basis operand {basis[j]!r}: the basis is degenerate")
        if len(basis) != len(coefs):
            ctx.fail("coefficients", f"needs one coefficient per basis operand "
                     f"({len(basis)} basis, {len(coefs)} coefficients)")
        # r − r₀ = Σ cⱼ eⱼ: a point relative to its origin, or a vector (no origin)
        vector = "origin" not in fields
        name = fields["point"].partition("@")[0] if isinstance(fields["point"], str) else None
        ent = ctx.layout.model.entities.get(name)
        if ent is not None and ent.vector != vector:
            ctx.fail("point", f"{name!r} is a {'vector' if ent.vector else 'point'}: a lincomb "
                     + ("without an 'origin' combines a vector; give 'origin' for a point" if vector
                        else "with an 'origin' places a point"))
        r = ctx.ref(fields["point"], "point", vector=vector)
        r0 = ctx.entity("origin") if "origin" in fields else ctx.zero()
        idx = [r, r0]
        for j in range(len(basis)):
            idx += list(ctx.operand("basis", j))
        idx += [ctx.scalar("coefficients", index=j) for j in range(len(coefs))]
        kind = cls(ctx.dim, len(basis))
        kind.length_power = cls.row_power(fields, ctx.is_vector)
        return kind, idx
