"""Five-point path generation of a four-bar with given ground pivots, in reduced loop equations:
an independent formulation to certify the count of natsynth's natural-coordinate system.

The natural-coordinate export of ``examples/fourbar_path.toml`` has 26 unknowns and a total
degree of 2²⁶ (no ab-initio start system can be tracked), so its count comes from monodromy.
Here the same problem is written the classical way (Morgan and Wampler 1990): the coupler's
crank and rocker attachment vectors u = 1 − 3 and v = 2 − 3 at the first precision point, and
the coupler rotation (c_j, s_j) from point 1 to point j, j = 2..5. With 3 at P_j and R_j the
rotation, 1_j = P_j + R_j u and 2_j = P_j + R_j v, and the crank / rocker lengths eliminated:

    (P_j − A)·R_j u − (P_1 − A)·u + (|P_j − A|² − |P_1 − A|²)/2 = 0     (|u|² cancels)
    (P_j − B)·R_j v − (P_1 − B)·v + (|P_j − B|² − |P_1 − B|²)/2 = 0
    c_j² + s_j² − 1 = 0

12 unknowns, 12 equations of degree 2: total degree 4096; with the variable groups {u, v} and
{c_j, s_j} per j, a 2-homogeneous count of 4⁴ = 256. Both start systems are complete (with
probability one); each solution maps one-to-one to a solution of the natural-coordinate model
(:func:`to_model_x`), so the two sets can be compared point by point.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..core.model import Model
from ..core.problem import Problem
from .polynomial import Poly

NX = 12   # u1 u2 v1 v2, then (c_j, s_j) for j = 2..5


@dataclass
class PathData:
    A: np.ndarray
    B: np.ndarray
    P: np.ndarray          # (5, 2)


def data_of(model: Model) -> PathData:
    """Pivots A, B and the five coupler-point positions of a four-bar path spec laid out like
    ``examples/fourbar_path.toml`` (fixed points A, B; prescribed point 3)."""
    e = model.entities
    pps = model.precision_points
    if len(pps) != 5 or any(e.get(n) is None for n in ("A", "B", "3")):
        raise ValueError("expected five precision points and points A, B (fixed) and 3 (prescribed)")
    pr = Problem.from_model(model)
    z = np.concatenate([np.zeros(pr.nx), pr.consts])
    ix = pr.layout.entity_index

    def at(name: str, i: int) -> np.ndarray:
        return z[ix[name][i]].astype(float)

    return PathData(at("A", 0), at("B", 0), np.array([at("3", i) for i in range(5)]))


def equations(d: PathData) -> list[Poly]:
    u = [Poly.var(0), Poly.var(1)]
    v = [Poly.var(2), Poly.var(3)]
    out: list[Poly] = []
    for j in range(1, 5):
        c, s = Poly.var(4 + 2 * (j - 1)), Poly.var(5 + 2 * (j - 1))
        for w, G in ((u, d.A), (v, d.B)):
            dj, d1 = d.P[j] - G, d.P[0] - G
            rw = [c * w[0] - s * w[1], s * w[0] + c * w[1]]
            out.append(rw[0] * float(dj[0]) + rw[1] * float(dj[1]) - w[0] * float(d1[0]) - w[1] * float(d1[1])
                       + 0.5 * float(dj @ dj - d1 @ d1))
        out.append(c * c + s * s - 1.0)
    return out


GROUPS = [[0, 1, 2, 3]] + [[4 + 2 * k, 5 + 2 * k] for k in range(4)]


def _sample_data() -> PathData:
    rng = np.random.default_rng(0)
    return PathData(rng.standard_normal(2), rng.standard_normal(2), rng.standard_normal((5, 2)))


def total_degree() -> int:
    return int(np.prod([max(p.degree(), 1) for p in equations(_sample_data())]))


def mhom_count() -> int:
    """The 2-homogeneous Bézout number of :data:`GROUPS` (from the equations' degrees)."""
    from .polynomial import mhom_bezout

    polys = equations(_sample_data())
    deg = np.array([[p.degree(set(g)) for g in GROUPS] for p in polys], dtype=int)
    return int(mhom_bezout(deg, [len(g) for g in GROUPS]))


@dataclass
class Run:
    x: np.ndarray            # (n, 12) finite endpoints, distinct
    n_paths: int
    at_infinity: int
    failed: int
    singular: int
    seconds: float


def solve(d: PathData, start_system: str, seed: int, workers: int | None = 1) -> Run:
    """All finite solutions of the reduced system by one of Bertini's start systems."""
    from bertini.nag_algorithm import ZeroDimSolver

    from .engine import START_SYSTEMS, _configure, _node, _solved_endpoints, bertini
    from .killable import run_killable

    b = bertini()
    b.random.set_random_seed(int(seed))
    xs = [b.Variable(f"y{i}") for i in range(NX)]
    var = dict(enumerate(xs))
    sysm = b.System()
    if start_system == "multihomogeneous":
        for g in GROUPS:
            sysm.add_variable_group(b.VariableGroup([xs[i] for i in g]))
    else:
        sysm.add_variable_group(b.VariableGroup(xs))
    for p in equations(d):
        sysm.add_function(_node(b, p, var))
    t0 = time.perf_counter()
    solver = ZeroDimSolver(sysm, startsystem=START_SYSTEMS[start_system], mptype="double", endgame="cauchy")
    _configure(solver, workers)
    e = run_killable(lambda: _solved_endpoints(solver, None, t0))
    keep: list[int] = []
    for k, y in enumerate(e.x):
        if all(np.abs(y - e.x[m]).max() > 1e-6 * max(1.0, np.abs(y).max()) for m in keep):
            keep.append(k)
    x = e.x[keep] if keep else np.zeros((0, NX), complex)
    return Run(x, e.n_paths, e.at_infinity, e.failed, int(e.singular[keep].sum()) if keep else 0, e.seconds)


def to_model_x(problem, d: PathData, y: np.ndarray) -> np.ndarray:
    """The natural-coordinate x (complex; lengths L, W as the model names them) of a reduced
    solution y: points 1, 2 at every precision point, L1A, L12, L2B, L13, L23 as principal
    square roots of the (complex) squared lengths, W from the model's own cross2d row."""
    lay = problem.layout
    u, v = y[0:2], y[2:4]
    x = np.zeros(problem.nx, complex)
    rot = [np.eye(2, dtype=complex)] + [np.array([[y[4 + 2 * k], -y[5 + 2 * k]], [y[5 + 2 * k], y[4 + 2 * k]]])
                                         for k in range(4)]
    pts = {"1": [d.P[i] + rot[i] @ u for i in range(5)], "2": [d.P[i] + rot[i] @ v for i in range(5)]}
    for name, vals in pts.items():
        for i, p in enumerate(vals):
            x[lay.entity_index[name][i]] = p
    p1, p2, p3 = pts["1"][0], pts["2"][0], d.P[0]

    def sq(a):
        return a @ a   # complex, no conjugate: the polynomial's L²

    lengths = {"L1A": sq(p1 - d.A), "L12": sq(p1 - p2), "L2B": sq(p2 - d.B), "L13": sq(u), "L23": sq(v)}
    for n, lam in lengths.items():
        x[lay.design_index[n]] = np.sqrt(lam)
    # cross2d of (1, 2, 3) at the first point, as synth/core/constraints/cross2d.py defines it
    a, c = p2 - p1, p3 - p1
    x[lay.design_index["W"]] = a[0] * c[1] - a[1] * c[0]
    return x


def from_model_x(problem, d: PathData, x: np.ndarray) -> np.ndarray:
    """The reduced unknowns y of a natural-coordinate solution x (inverse of :func:`to_model_x`):
    u, v at the first point; (c_j, s_j) the complex rotation taking u to 1_j − P_j, i.e.
    c = u·w / u·u, s = u×w / u·u (no conjugates, so complex solutions map too)."""
    lay = problem.layout
    x = np.asarray(x, complex)
    p = {n: [x[lay.entity_index[n][i]] for i in range(5)] for n in ("1", "2")}
    u, v = p["1"][0] - d.P[0], p["2"][0] - d.P[0]
    y = np.zeros(NX, complex)
    y[0:2], y[2:4] = u, v
    for j in range(1, 5):
        w = p["1"][j] - d.P[j]
        uu = u @ u
        y[4 + 2 * (j - 1)] = (u @ w) / uu
        y[5 + 2 * (j - 1)] = (u[0] * w[1] - u[1] * w[0]) / uu
    return y


def residual(d: PathData, y: np.ndarray) -> np.ndarray:
    vals = np.asarray(y, complex)
    return np.array([p.evaluate(vals) for p in equations(d)])
