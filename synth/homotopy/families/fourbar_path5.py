"""Five-point path generation of a four-bar with fixed ground pivots (paper Example 1's shape),
in path5's reduced loop equations with the pivots and the precision points as *parameters*:

    x = (u, v, c_2, s_2, ..., c_5, s_5)        12 unknowns (synth/homotopy/path5.py)
    p = (A, B, P_1, ..., P_5)                   14 parameters

u = 1 − 3 and v = 2 − 3 at the first precision point, (c_j, s_j) the coupler's rotation from
point 1 to point j. Rows, for j = 2..5: the crank row (A, u), the rocker row (B, v), c_j² + s_j² − 1.
The structure is recognised by roles, not names: two fixed points, one prescribed point, two
moving points, five distances (each moving point to one fixed point, to the other moving point
and to the prescribed one) and one cross2d of the coupler triangle, all lengths and W design
variables.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.constraints import KINDS, Cross2D, Distance
from ...core.model import Model
from . import Family


@dataclass
class Roles:
    A: str          # fixed pivot of the crank (the moving point ``m1``)
    B: str
    m1: str
    m2: str
    P: str          # the prescribed coupler point
    lengths: dict[str, str]     # "m1A", "m1m2", "m2B", "m1P", "m2P" -> design variable
    cross: tuple[list[str], str]  # cross2d points, its design variable


def _numeric(v) -> bool:
    return v is not None and len(v) == 2 and all(isinstance(c, (int, float)) for c in v)


def roles(model: Model) -> Roles | None:
    """The roles of a model of this family's structure, or None."""
    if model.dim != 2 or len(model.precision_points) != 5:
        return None
    ents = {n: e for n, e in model.entities.items() if not e.vector}
    if len(ents) != len(model.entities):
        return None
    fixed = [n for n, e in ents.items() if e.kind == "fixed" and _numeric(e.value)]
    presc = [n for n, e in ents.items() if e.kind == "prescribed" and len(e.initial) == 5]
    moving = [n for n, e in ents.items() if e.kind == "moving"]
    if (len(fixed), len(presc), len(moving), len(ents)) != (2, 1, 2, 5) or len(model.constraints) != 6:
        return None
    dist: dict[frozenset, str] = {}
    cross = None
    for c in model.constraints:
        kind = KINDS.get(c.kind)
        if c.at is not None or c.tolerance is not None:
            return None
        if kind is Distance and isinstance(c.fields.get("length"), str):
            dist[frozenset(c.fields["points"])] = c.fields["length"]
        elif kind is Cross2D and isinstance(c.fields.get("value"), str):
            cross = (list(c.fields["points"]), c.fields["value"])
        else:
            return None
    if cross is None or len(dist) != 5 or set(cross[0]) != {*moving, *presc}:
        return None
    m1, m2 = moving
    P = presc[0]
    A = next((f for f in fixed if frozenset((f, m1)) in dist), None)
    B = next((f for f in fixed if f != A and frozenset((f, m2)) in dist), None)
    pairs = {"m1A": (m1, A), "m1m2": (m1, m2), "m2B": (m2, B), "m1P": (m1, P), "m2P": (m2, P)}
    if A is None or B is None or any(frozenset(v) not in dist for v in pairs.values()):
        return None
    lengths = {k: dist[frozenset(v)] for k, v in pairs.items()}
    names = [*lengths.values(), cross[1]]
    if len(set(names)) != 6 or any(model.design[n].fixed for n in names):
        return None
    return Roles(A, B, m1, m2, P, lengths, cross)


_ROWS = (np.arange(4) * 3, np.arange(4) * 3 + 1, np.arange(4) * 3 + 2)   # crank, rocker, circle rows
_CCOL = 4 + 2 * np.arange(4)          # c_j (s_j next to it)
_PCOL = 4 + 2 * np.arange(1, 5)       # P_j's x in p, j = 2..5 (its y next to it)


class FourbarPath5(Family):
    key = "fourbar-path5-fixed-pivots-v1"
    n, k = 12, 14
    describe = "four-bar path generation, five precision points, fixed pivots (12 reduced unknowns)"

    def matches(self, model: Model) -> bool:
        return roles(model) is not None

    def parameters(self, model: Model) -> np.ndarray:
        r = roles(model)
        e = model.entities
        P = [e[r.P].initial[pp] for pp in model.precision_points]
        return np.concatenate([np.asarray(e[r.A].value, float), np.asarray(e[r.B].value, float),
                               np.ravel(P)]).astype(complex)

    def F(self, x: np.ndarray, p: np.ndarray):
        m = x.shape[0]
        c, s = x[:, 4::2], x[:, 5::2]                       # (m, 4)
        Px, Py = p[:, 4::2], p[:, 5::2]                     # (m, 5) the five points
        f = np.empty((m, 12), complex)
        fx = np.zeros((m, 12, 12), complex)
        fp = np.zeros((m, 12, 14), complex)
        for side in (0, 1):                                 # the crank rows (A, u), the rocker rows (B, v)
            w0, w1 = x[:, 2 * side, None], x[:, 2 * side + 1, None]
            g0, g1 = p[:, 2 * side, None], p[:, 2 * side + 1, None]
            dj0, dj1 = Px[:, 1:] - g0, Py[:, 1:] - g1       # P_j − G, j = 2..5
            d10, d11 = Px[:, :1] - g0, Py[:, :1] - g1       # P_1 − G
            Rw0, Rw1 = c * w0 - s * w1, s * w0 + c * w1     # R_j w
            rows = _ROWS[side]
            f[:, rows] = (dj0 * Rw0 + dj1 * Rw1 - d10 * w0 - d11 * w1
                          + 0.5 * (dj0 * dj0 + dj1 * dj1 - d10 * d10 - d11 * d11))
            fx[:, rows, 2 * side] = dj0 * c + dj1 * s - d10
            fx[:, rows, 2 * side + 1] = dj1 * c - dj0 * s - d11
            fx[:, rows, _CCOL] = dj0 * w0 + dj1 * w1
            fx[:, rows, _CCOL + 1] = dj1 * w0 - dj0 * w1
            fp[:, rows, 2 * side] = w0 - Rw0 - dj0 + d10
            fp[:, rows, 2 * side + 1] = w1 - Rw1 - dj1 + d11
            fp[:, rows, _PCOL] = Rw0 + dj0
            fp[:, rows, _PCOL + 1] = Rw1 + dj1
            fp[:, rows, 4] = -w0 - d10
            fp[:, rows, 5] = -w1 - d11
        circ = _ROWS[2]
        f[:, circ] = c * c + s * s - 1.0
        fx[:, circ, _CCOL] = 2 * c
        fx[:, circ, _CCOL + 1] = 2 * s
        return f, fx, fp

    def to_model_x(self, problem, x_family: np.ndarray) -> np.ndarray:
        model = problem.layout.model
        ro = roles(model)
        p = self.parameters(model)
        A, B, P = p[0:2], p[2:4], p[4:].reshape(5, 2)
        y = np.asarray(x_family, complex)
        u, v = y[0:2], y[2:4]
        rot = [np.eye(2, dtype=complex)] + [np.array([[y[4 + 2 * j], -y[5 + 2 * j]], [y[5 + 2 * j], y[4 + 2 * j]]])
                                             for j in range(4)]
        lay = problem.layout
        x = np.zeros(problem.nx, complex)
        pts = {ro.m1: [P[i] + rot[i] @ u for i in range(5)], ro.m2: [P[i] + rot[i] @ v for i in range(5)]}
        for name, vals in pts.items():
            for i, q in enumerate(vals):
                x[lay.entity_index[name][i]] = q
        at1 = {ro.m1: pts[ro.m1][0], ro.m2: pts[ro.m2][0], ro.P: P[0], ro.A: A, ro.B: B}

        def sq(a):
            return a @ a       # complex, no conjugate: the polynomial's L²
        pairs = {"m1A": (ro.m1, ro.A), "m1m2": (ro.m1, ro.m2), "m2B": (ro.m2, ro.B), "m1P": (ro.m1, ro.P),
                 "m2P": (ro.m2, ro.P)}
        for key, (a, b) in pairs.items():
            x[lay.design_index[ro.lengths[key]]] = np.sqrt(sq(at1[a] - at1[b]))
        (a, b, c), w = ro.cross
        e, g = at1[b] - at1[a], at1[c] - at1[a]
        x[lay.design_index[w]] = e[0] * g[1] - e[1] * g[0]
        return x

    def random_instance(self, rng: np.random.Generator) -> np.ndarray:
        """Pivots and five points of a plausible layout (a 10-unit box, points above the pivots)."""
        A, B = rng.uniform(-2, 2, 2), rng.uniform([8, -2], [12, 2])
        P = np.stack([np.linspace(3, 7, 5) + rng.uniform(-0.5, 0.5, 5), rng.uniform(7, 12, 5)], axis=1)
        return np.concatenate([A, B, P.ravel()])

    def bertini_solutions(self, p: np.ndarray, seed: int = 0) -> np.ndarray | None:
        """Every finite solution at real ``p`` by Bertini 2 ab initio (path5's 2-homogeneous start
        system, 256 paths): the fallback for paths the tracker lost. None without Bertini."""
        from .. import path5
        from ..engine import available

        if not available() or np.abs(np.imag(p)).max() > 0:
            return None
        p = np.real(p)
        d = path5.PathData(p[0:2], p[2:4], p[4:].reshape(5, 2))
        return path5.solve(d, "multihomogeneous", seed, workers=1).x
