"""Planar angle in sin/cos-over-length form (paper eq 37):

    (x − x_o)/L − cos ψ = 0,   (y − y_o)/L − sin ψ = 0.

Dividing by L keeps a vanishing bar from satisfying the equations (eq 36's flaw). Used for
function generation (ψ given per precision point) and as the crank driver in kinematic analysis.
"""

from __future__ import annotations

import math

import numpy as np

from .base import ConstraintKind, NoPolynomialForm

#: up to this many rows :meth:`Angle2D.measure_gathered` finishes in Python floats
SCALAR_ROWS = 32
#: np.degrees' factor (numpy's 180.0 / NPY_PI, CPython's radToDeg: the same double)
_RAD_TO_DEG = 180.0 / math.pi


class Angle2D(ConstraintKind):
    name = "angle2d"
    role = "functional"
    fields = ("point", "origin", "length", "angle_deg", "angle")
    required = ("point", "origin", "length")
    lengths = ("length",)
    field_powers = {"point": None, "origin": None, "length": 1, "angle": 0, "angle_deg": 0}
    tolerance_power = 0  # degrees
    relates = "world"  # ψ is measured from the world x axis
    polynomial_factor = 2  # the residual is over L

    def arg_sizes(self) -> list[int]:
        return [2, 2, 1, 1]

    def n_eq(self) -> int:
        return 2

    def compute_error(self, args):
        p, o, L, psi = args
        d = (p - o) / L
        return d - np.concatenate([np.cos(psi), np.sin(psi)], axis=1)

    def polynomial_error(self, args):
        """The residual × L: (p − o) − L (cos ψ, sin ψ); ψ must be a number (the angle is given)."""
        p, o, L, psi = args
        if psi.dtype == object:  # still holds a polynomial: cos ψ has none
            raise NoPolynomialForm("angle2d with an unknown angle ψ")
        return (p - o) - L * np.concatenate([np.cos(psi), np.sin(psi)], axis=1)

    def measure(self, args):
        """Angle off in degrees (wrapped to ±180) and radius off |p − o| − L (length)."""
        p, o, L, psi = args
        return _measure(p - o, L[:, 0], psi[:, 0])

    def measure_index(self, index):
        """What :meth:`measure_gathered` reads of the stacked argument indices (structure, kept
        by the caller): the point's, the origin's, and the length's and ψ's side by side."""
        return index[0], index[1], np.concatenate([index[2], index[3]], axis=1)

    def measure_gathered(self, z, ix):
        """:meth:`measure` of the rows ``ix`` (:meth:`measure_index`'s) of ``z``, its fields
        lists: the same numbers. Up to :data:`SCALAR_ROWS` rows past the one arctan2 (numpy's,
        on the layout :meth:`measure` gives it) in Python floats, the same IEEE operations in the
        same order (a handful of rows: cheaper than eight array operations)."""
        d = z[ix[0]] - z[ix[1]]
        lp = z[ix[2]]
        if d.shape[0] > SCALAR_ROWS:
            m = _measure(d, lp[:, 0], lp[:, 1])
            return {k: v.tolist() if k != "unit" else v for k, v in m.items()}
        ang = np.arctan2(d[:, 1], d[:, 0]).tolist()
        lp = lp.tolist()
        pi, turn, r2d = math.pi, 2 * math.pi, _RAD_TO_DEG
        # Python's float % is numpy's remainder (fmod, then the divisor's sign), x·(180/π) is
        # np.degrees' and math.degrees' product, √ is correctly rounded either way
        off = [((a - psi + pi) % turn - pi) * r2d for a, (_, psi) in zip(ang, lp)]
        radius = list(map(abs, [L for L, _ in lp]))
        r_off = [h - r for h, r in zip(map(math.sqrt, [dx * dx + dy * dy for dx, dy in d.tolist()]), radius)]
        return {"off": off, "unit": "deg", "radius_off": r_off, "radius": radius}

    def target(self, fields, index, r, z):
        return {"kind": "angle", "point": fields["point"], "origin": fields["origin"],
                "value": np.array([np.degrees(float(z[index[3][r, 0]]))])}

    def compute_jacobian(self, args):
        p, o, L, psi = args
        R = p.shape[0]
        eye = np.broadcast_to(np.eye(2), (R, 2, 2)) / L[:, :, None]
        dL = (-(p - o) / L**2)[:, :, None]
        dpsi = np.concatenate([np.sin(psi), -np.cos(psi)], axis=1)[:, :, None]
        return [eye, -eye, dL, dpsi]

    @classmethod
    def build(cls, fields, ctx):
        if ctx.dim != 2:
            ctx.fail("kind", "angle2d needs a planar mechanism")
        return cls(2), [ctx.entity("point"), ctx.entity("origin"), ctx.scalar("length"),
                        ctx.angle("angle", "angle_deg", per_row=True)]


def _measure(d, L, psi):
    """The angle off (degrees, wrapped to ±180; numpy's arctan2 on every machine), the radius off
    |d| − |L| and |L| of the rows of ``d`` = p − o: the arithmetic of
    ``(arctan2(d_y, d_x) − ψ + π) mod 2π − π`` and ``norm(d, axis=1) − |L|`` in that order, the
    temporaries reused in place (the same bits, fewer arrays)."""
    off = np.arctan2(d[:, 1], d[:, 0])
    off -= psi
    off += np.pi
    np.remainder(off, 2 * np.pi, out=off)
    off -= np.pi
    np.degrees(off, out=off)
    radius = np.abs(L)
    d *= d  # |d| as np.linalg.norm(d, axis=1) computes it (√ of add.reduce of d·d), without its wrapper
    r = np.sqrt(np.add.reduce(d, axis=1))
    r -= radius
    return {"off": off, "unit": "deg", "radius_off": r, "radius": radius}
