"""Five-pose rigid-body guidance of an RR dyad (Burmester), as a natsynth model and classically.

Poses: the coupler frame (origin P, unit axis e at angle φ) at five positions. The dyad's moving
pivot 1 is body-fixed, ``1 = P + ξ e + η e⊥`` (``local2d``), and stays at distance L from the
ground pivot A = (ax, ay) (``distance``): 15 unknowns, 15 equations.

The classical construction (:func:`burmester_classical`) works on the 4 bilinear equations of
the circle-point m = (ξ, η) and the centre point a, |P_j + M_j m − a|² = |P_1 + M_1 m − a|²,
j = 2..5 (M_j the rotation of pose j): a is eliminated with poses 2-3, leaving two cubics in m
whose resultant in η is a degree-9 polynomial in ξ (numpy); spurious roots (where poses 2-3 do
not determine a) are dropped. Nothing of natsynth's synthesis or of Bertini is used (only the
one Newton iteration, :func:`synth.solvers.newton.newton`, polishes the roots).
"""

from __future__ import annotations

import numpy as np

from ..core.model import Model
from ..solvers.newton import newton

#: five poses (P_x, P_y, φ rad) in general position, used by the tests and the benchmark
POSES = [(0.0, 0.0, 0.0), (1.0, 0.2, 0.35), (1.8, 0.9, 0.8), (2.2, 1.9, 1.3), (1.9, 2.9, 1.9)]


def burmester_model(poses: list[tuple[float, float, float]] = POSES) -> Model:
    """The five-pose dyad as a natsynth model (start values are arbitrary: homotopy needs none)."""
    pps = [str(i + 1) for i in range(len(poses))]
    m = Model(2, pps, name="burmester_dyad")
    m.point("P", prescribed={p: [x, y] for p, (x, y, _) in zip(pps, poses)})
    m.point("Q", prescribed={p: [x + np.cos(f), y + np.sin(f)] for p, (x, y, f) in zip(pps, poses)})
    m.design_variable("ax", 0.3)
    m.design_variable("ay", -0.4)
    m.design_variable("xi", 0.5)
    m.design_variable("eta", 0.7)
    m.design_variable("L", 1.0)
    m.point("A", fixed=["ax", "ay"])
    m.point("1", initial=[0.5, 0.7])
    m.add("local2d", label="body_point", point="1", origin="P", axis="Q", xi="xi", eta="eta")
    m.add("distance", label="crank", points=["A", "1"], length="L")
    return m


def _rot(f: float) -> np.ndarray:
    return np.array([[np.cos(f), -np.sin(f)], [np.sin(f), np.cos(f)]])


def _rows(poses, m):
    """Rows (2(P_j + M_j m − P_1 − M_1 m), |P_j + M_j m|² − |P_1 + M_1 m|²) of the linear
    equations in a, for j = 2..5, as functions of m = (ξ, η) (complex allowed)."""
    P = [np.array(p[:2]) for p in poses]
    M = [_rot(p[2]) for p in poses]
    w1 = P[0] + M[0] @ m
    out = []
    for j in range(1, len(poses)):
        wj = P[j] + M[j] @ m
        out.append(np.concatenate([2 * (wj - w1), [wj @ wj - w1 @ w1]]))
    return np.array(out)  # (4, 3): [coeff_ax, coeff_ay, rhs]


def _cubic_pair(poses, xi: complex):
    """Coefficients in η of det(rows 1,2,k) for k = 3, 4 at ξ (each a cubic in η, by sampling)."""
    etas = np.array([-1.5, -0.5, 0.5, 1.5])
    vals = np.array([[np.linalg.det(_rows(poses, np.array([xi, e]))[[0, 1, k]]) for e in etas]
                     for k in (2, 3)])
    V = np.vander(etas, 4)
    return [np.linalg.solve(V, v) for v in vals]


def burmester_classical(poses: list[tuple[float, float, float]] = POSES) -> np.ndarray:
    """All finite (circle point m, centre point a) pairs, complex ones included: ``(n, 4)`` rows
    ``(ξ, η, ax, ay)``."""
    # the resultant in η of the two cubics, as a polynomial in ξ of degree ≤ 9, by interpolation
    nodes = 3.0 * np.exp(2j * np.pi * (np.arange(16) + 0.3) / 16)
    res = []
    for xi in nodes:
        c1, c2 = _cubic_pair(poses, xi)
        S = np.zeros((6, 6), complex)
        for r in range(3):
            S[r, r:r + 4] = c1
            S[3 + r, r:r + 4] = c2
        res.append(np.linalg.det(S))
    coef = np.polyfit(nodes, np.array(res), 9)
    coef = coef[np.argmax(np.abs(coef) > 1e-10 * np.abs(coef).max()):]
    out = []
    for xi in np.roots(coef):
        c1, c2 = _cubic_pair(poses, xi)
        for eta in np.roots(c1):
            # loose screen (the interpolated resultant carries ~1e-6 error); Newton decides
            if abs(np.polyval(c2, eta)) > 1e-3 * max(1.0, np.abs(c2).max()):
                continue
            m = np.array([xi, eta])
            A = _rows(poses, m)
            if np.linalg.svd(A[:2, :2], compute_uv=False)[-1] < 1e-6:  # poses 2-3 do not fix a
                continue
            v = _newton(poses, np.array([xi, eta, *np.linalg.solve(A[:2, :2], A[:2, 2])]))
            A = _rows(poses, v[:2])
            if (np.abs(A[:, :2] @ v[2:] - A[:, 2]).max() < 1e-11
                    and np.linalg.svd(A[:2, :2], compute_uv=False)[-1] > 1e-6):
                out.append(v)
    return _distinct(out)


def _newton(poses, v: np.ndarray, steps: int = 8) -> np.ndarray:
    """Polish (ξ, η, ax, ay) on the four bilinear equations (finite differences are not
    needed: the Jacobian is written out): ``steps`` Newton steps, fewer once F = 0 exactly."""
    def F(v: np.ndarray) -> np.ndarray:
        A = _rows(poses, v[:2])
        return A[:, :2] @ v[2:] - A[:, 2]

    def step(v: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, None]:
        m, a = v[:2], v[2:]
        P = [np.array(p[:2]) for p in poses]
        M = [_rot(p[2]) for p in poses]
        w1 = P[0] + M[0] @ m
        J = np.zeros((4, 4), complex)
        for j in range(1, len(poses)):
            wj = P[j] + M[j] @ m
            J[j - 1, :2] = 2 * (M[j] - M[0]).T @ a - 2 * (M[j].T @ wj - M[0].T @ w1)
            J[j - 1, 2:] = 2 * (wj - w1)
        return -np.linalg.solve(J, F), None
    return newton(F, v, step, max_iter=steps).x


def _distinct(rows: list[np.ndarray], tol: float = 1e-7) -> np.ndarray:
    out: list[np.ndarray] = []
    for r in rows:
        if all(np.abs(r - o).max() > tol * max(1.0, np.abs(o).max()) for o in out):
            out.append(r)
    return np.array(out)
