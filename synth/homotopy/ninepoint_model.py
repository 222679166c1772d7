"""The nine-point family (:mod:`synth.homotopy.ninepoint`) and the natural-coordinate model of a
spec laid out like ``examples/fourbar_path_nine_points.toml``: which models it fits, their
parameters, and the one-to-one map of a family solution to the model's unknowns.

The model: fixed points A, B whose coordinates are design variables (free pivots), moving points
1 (crank tip) and 2 (rocker tip), point 3 prescribed at nine precision points; distances A-1,
1-2, 2-B, 1-3, 2-3 (design lengths) and cross2d (1, 2, 3) = W. A family solution (x, a, y, b)
names A = P₀ + x, 1 = P₀ + a, B = P₀ + y, 2 = P₀ + b in the first pose, so the dyad swap is a
different model solution (the crank is A-1): the map is one-to-one on the 8652.
"""

from __future__ import annotations

import numpy as np

from ..core.constraints import KINDS
from ..core.constraints.cross2d import Cross2D
from ..core.constraints.distance import Distance
from ..core.model import Model
from ..core.problem import Problem
from . import ninepoint as nine

#: the constraint rows the family stands for: (kind class, points) -> the design variable
ROWS = {(Distance, ("A", "1")): "L1A", (Distance, ("1", "2")): "L12", (Distance, ("2", "B")): "L2B",
        (Distance, ("1", "3")): "L13", (Distance, ("2", "3")): "L23", (Cross2D, ("1", "2", "3")): "W"}
PIVOTS = {"A": ("xA", "yA"), "B": ("xB", "yB")}


def matches(model: Model) -> bool:
    """Whether ``model`` is the nine-point path problem with free pivots (module doc)."""
    e = model.entities
    if model.dim != 2 or len(model.precision_points) != 9:
        return False
    kinds = {"A": "fixed", "B": "fixed", "1": "moving", "2": "moving", "3": "prescribed"}
    if set(e) != set(kinds) or any(e[n].kind != k for n, k in kinds.items()):
        return False
    if any(list(e[n].value) != list(v) for n, v in PIVOTS.items()):
        return False
    rows = {}
    for c in model.constraints:
        value = c.fields.get("length", c.fields.get("value"))
        if c.at is not None or not isinstance(value, str):
            return False
        rows[(KINDS[c.kind], tuple(c.fields.get("points", ())))] = value
    return rows == ROWS


def precision_points(model: Model) -> np.ndarray:
    """(9, 2) the prescribed positions of point 3."""
    pr = Problem.from_model(model)
    z = np.concatenate([np.zeros(pr.nx), pr.consts])
    ix = pr.layout.entity_index["3"]
    return np.array([z[ix[i]] for i in range(9)], float)


def parameters(model: Model) -> np.ndarray:
    """(16,) the family's parameters δ_j, δ̄_j of the model's nine points."""
    return nine.params_of(precision_points(model))


def cartesian(z: np.ndarray, zb: np.ndarray) -> np.ndarray:
    """(…, 2) complex Cartesian coordinates (X, Y) of isotropic (z, z̄): X = (z + z̄)/2,
    Y = (z − z̄)/2i (real for z̄ = conj z)."""
    return np.stack([(z + zb) / 2, (z - zb) / 2j], axis=-1)


def to_model_x(problem: Problem, P: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The natural-coordinate unknowns (complex, nx) of a family solution y (8,): points 1, 2 at
    every precision point (θ_j from :func:`ninepoint.rotations`), the pivots' design
    coordinates, the lengths as principal square roots of their (complex) squares, W from the
    cross2d row's own definition (p2 − p1) × (p3 − p1) in the first pose."""
    lay = problem.layout
    P = np.asarray(P, float)
    y = np.asarray(y, complex)
    z0 = complex(P[0, 0], P[0, 1])
    p = nine.params_of(P)
    th, thb = nine.rotations(y[None], p)
    th, thb = np.concatenate([[1.0], th[0]]), np.concatenate([[1.0], thb[0]])
    d = np.concatenate([[0.0], p[:8]])
    db = np.concatenate([[0.0], p[8:]])
    X, Xb, a, ab, Y, Yb, b, bb = y
    x = np.zeros(problem.nx, complex)
    pts = {"1": cartesian(z0 + d + th * a, z0.conjugate() + db + thb * ab),
           "2": cartesian(z0 + d + th * b, z0.conjugate() + db + thb * bb)}
    for name, vals in pts.items():
        for i in range(9):
            x[lay.entity_index[name][i]] = vals[i]
    piv = {"A": cartesian(z0 + X, z0.conjugate() + Xb), "B": cartesian(z0 + Y, z0.conjugate() + Yb)}
    for name, (u, v) in PIVOTS.items():
        x[lay.design_index[u]], x[lay.design_index[v]] = piv[name]
    sq = {"L1A": (a - X) * (ab - Xb), "L12": (b - a) * (bb - ab), "L2B": (b - Y) * (bb - Yb),
          "L13": a * ab, "L23": b * bb}
    for n, lam in sq.items():
        x[lay.design_index[n]] = np.sqrt(lam)
    p1, p2 = pts["1"][0], pts["2"][0]
    u, w = p2 - p1, P[0] - p1
    x[lay.design_index["W"]] = u[0] * w[1] - u[1] * w[0]
    return x


def from_model_x(problem: Problem, P: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The family solution (8,) of model unknowns x (inverse of :func:`to_model_x` on its image):
    the first pose's A, 1, B, 2 relative to P₀ in isotropic coordinates (no conjugates: complex
    solutions map too)."""
    lay = problem.layout
    x = np.asarray(x, complex)
    P = np.asarray(P, float)
    di = lay.design_index
    pts = {"A": np.array([x[di["xA"]], x[di["yA"]]]) - P[0], "B": np.array([x[di["xB"]], x[di["yB"]]]) - P[0],
           "1": x[lay.entity_index["1"][0]] - P[0], "2": x[lay.entity_index["2"][0]] - P[0]}
    out = []
    for n in ("A", "1", "B", "2"):
        u, v = pts[n]
        out += [u + 1j * v, u - 1j * v]
    return np.array(out)


def _flags(model: Model, designs: list) -> list[dict]:
    """atlas_flags of each (design, coordinates): one Dask task's share."""
    from .classify import atlas_flags

    return [atlas_flags(model, d, c) for d, c in designs]


def model_report(model: Model, inst, *, classify: bool = True, seed: int = 0, seconds: float | None = None,
                 client=None, chunk: int = 8):
    """A :class:`synth.homotopy.HomotopyReport` of a solved instance
    (:class:`synth.homotopy.ninepoint_solve.Instance`): one Solution per family solution (the
    natural-coordinate x by :func:`to_model_x`), each flagged with its cognate triple
    (``triple``: the orbit), which of the three cognates (``cognate``) and which naming of the
    dyads (``swapped``); the real ones polished by the project's Gauss-Newton and classified
    (branch / circuit / order defects, Grashof, transmission angle) as every homotopy run is —
    the classification (seconds per design: two circuit traces) in ``chunk``-design tasks on a
    Dask ``client`` when one is given."""
    from . import HomotopyReport, Solution, _polish

    pr = Problem.from_model(model)
    P = precision_points(model)
    sols = []
    for k, y in enumerate(inst.x):
        x = to_model_x(pr, P, y)
        scale = max(1.0, float(np.abs(x).max()))
        with np.errstate(over="ignore", invalid="ignore"):
            res = float(np.abs(pr.residual(x)).max()) / scale**2
        real = bool(inst.real[k]) and float(np.abs(x.imag).max()) <= 1e-8 * scale
        s = Solution(x, real, False, res, res <= 1e-8, x_poly=y)
        s.flags = {"triple": int(inst.orbit[k]), "cognate": k % 3, "swapped": bool(k % 6 >= 3)}
        if s.real and s.satisfies_full:
            _polish(pr, s)
        sols.append(s)
    todo = [s for s in sols if s.real and s.satisfies_full and s.polished] if classify else []
    parts = [[(s.design, s.coordinates) for s in todo[i:i + chunk]] for i in range(0, len(todo), chunk)]
    if client is not None and parts:
        flags = [f for part in client.gather(client.map(_flags, [model] * len(parts), parts, pure=False))
                 for f in part]
    else:
        flags = [f for part in parts for f in _flags(model, part)]
    for s, f in zip(todo, flags):
        s.flags.update(f)
    note = (f"nine-point family ({nine.FAMILY}): {inst.n_paths} orbit representatives tracked, "
            f"{inst.tracked_ok} regular on the direct route, {inst.recovered} settled by re-tracking or the endgame, "
            f"{inst.lost} unresolved, {inst.triples} cognate triples "
            f"({len(inst.x)} solutions, published generic {nine.GENERIC_COUNT}); "
            f"max relative residual {float(inst.residual.max(initial=0.0)):.2g}")
    return HomotopyReport("monodromy", list(pr.x_names), list(pr.layout.design_index), sols, inst.n_paths,
                          inst.at_infinity, inst.lost, 7**8, None,
                          inst.seconds if seconds is None else seconds, seed, {}, note)
