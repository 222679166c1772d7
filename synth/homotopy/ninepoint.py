"""The nine-point path synthesis of a four-bar (Wampler, Morgan and Sommese 1992) in isotropic
coordinates: eight equations of degree seven in eight unknowns, sixteen parameters.

Derivation. Put the origin at the first precision point P₀; P_j = P₀ + δ_j, j = 1..8. Write a
planar vector z as the pair (z, z̄) of isotropic coordinates, z = X + iY, z̄ = X − iY; for a real
design z̄ = conj(z), for a complex one z̄ is an independent unknown. The left dyad has its ground
pivot at x and its moving pivot (on the coupler) at a, both relative to P₀ in the first pose; the
right dyad likewise y, b. In pose j the coupler has turned by θ_j (|θ_j| = 1: θ̄_j = 1/θ_j) about
the coupler point, so the left moving pivot is at δ_j + θ_j a and the crank length is kept:

    (δ_j + θ_j a − x)(δ̄_j + θ̄_j ā − x̄) = (a − x)(ā − x̄).

Put θ_j = 1 + γ_j; then θ_j θ̄_j = 1 reads γ_j + γ̄_j + γ_j γ̄_j = 0 and, using it to remove the
term γ_j γ̄_j a ā, the crank condition becomes linear in (γ_j, γ̄_j) with a constant of degree one:

    A_j γ_j + Ā_j γ̄_j + C_j = 0,   A_j = a(δ̄_j − x̄),  Ā_j = ā(δ_j − x),
                                    C_j = (a − x) δ̄_j + (ā − x̄) δ_j + δ_j δ̄_j,

and the rocker's the same with (y, b): B_j γ_j + B̄_j γ̄_j + D_j = 0. By Cramer's rule
γ_j = n_j / d_j, γ̄_j = n̄_j / d_j with

    n_j = Ā_j D_j − C_j B̄_j,   n̄_j = B_j C_j − A_j D_j,   d_j = A_j B̄_j − Ā_j B_j,

and γ + γ̄ + γγ̄ = 0, times d_j², is the j-th equation (degree 7: n n̄ is of degree 6, d (n + n̄) of
degree 4 + 3):

    f_j = n_j n̄_j + d_j (n_j + n̄_j) = 0,   j = 1..8.

Unknowns (in this order) x, x̄, a, ā, y, ȳ, b, b̄; parameters δ_1..δ_8, δ̄_1..δ̄_8. The system has
degenerate solution sets (a = 0, b = 0, x = a, ... where d_j ≡ 0) besides the isolated ones; the
published count is 8652 nonsingular solutions, closed under

* the dyad swap (x, a) ↔ (y, b) (:func:`swap`: f_j is invariant, n, n̄, d change sign), and
* the Roberts cognates (:func:`cognates`, from the Cayley diagram): with ρ = a / (a − b) (the
  coupler point's place on the coupler, P₀ = M_A + ρ (M_B − M_A)) the third ground pivot is
  C = (1 − ρ) x + ρ y, and the two cognates are (x, x − a, C, (1 − ρ)(x − a)) and
  (y, y − b, C, ρ (y − b)) — the barred coordinates the same with ρ̄ = ā / (ā − b̄).

These six maps form a group of order 6 (S₃) acting freely on the generic solutions: 8652 / 6 =
1442 orbits, each one four-bar geometry up to its cognates and the naming of its dyads. The maps
do not depend on the parameters, so they commute with every monodromy loop: the fibre is found
from orbit representatives (:func:`orbit`).
"""

from __future__ import annotations

import numpy as np

NX = 8          # x, x̄, a, ā, y, ȳ, b, b̄
NP = 16         # δ_1..δ_8, δ̄_1..δ̄_8
NAMES = ("x", "xb", "a", "ab", "y", "yb", "b", "bb")
FAMILY = "fourbar-path9-free-pivots-wms1992-v1"   # the registry's key (families/ninepoint.py)
GENERIC_COUNT = 8652      # published: nonsingular solutions, dyad-swap pairs counted twice
ORBIT_SIZE = 6


def _blocks(x: np.ndarray, p: np.ndarray):
    """The per-equation pieces (each (m, 8)) and the unknowns as (m, 1) columns."""
    x = np.asarray(x, complex)
    p = np.broadcast_to(np.asarray(p, complex), (x.shape[0], NP))
    X, Xb, a, ab, Y, Yb, b, bb = (x[:, i:i + 1] for i in range(NX))
    dj, ej = p[:, :8], p[:, 8:]
    A, Ab = a * (ej - Xb), ab * (dj - X)
    B, Bb = b * (ej - Yb), bb * (dj - Y)
    C = (a - X) * ej + (ab - Xb) * dj + dj * ej
    D = (b - Y) * ej + (bb - Yb) * dj + dj * ej
    return (X, Xb, a, ab, Y, Yb, b, bb, dj, ej), (A, Ab, B, Bb, C, D)


def F(x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """f (m, 8), f_x (m, 8, 8), f_p (m, 8, 16) at x (m, 8), p (m, 16) or (16,): the tracker's
    system (synth/homotopy/tracker.py). The derivatives are the chain rule through n, n̄, d."""
    (X, Xb, a, ab, Y, Yb, b, bb, dj, ej), (A, Ab, B, Bb, C, D) = _blocks(x, p)
    n, nb, d = Ab * D - C * Bb, B * C - A * D, A * Bb - Ab * B
    f = n * nb + d * (n + nb)
    # df/dn = nb + d, df/dnb = n + d, df/dd = n + nb, pushed onto A, Ab, B, Bb, C, D
    u, v, w = nb + d, n + d, n + nb
    gA, gAb = -v * D + w * Bb, u * D - w * B
    gB, gBb = v * C - w * Ab, -u * C + w * A
    gC, gD = -u * Bb + v * B, u * Ab - v * A
    m = f.shape[0]
    fx = np.empty((m, 8, NX), complex)
    fx[:, :, 0] = -gAb * ab - gC * ej                 # x
    fx[:, :, 1] = -gA * a - gC * dj                   # x̄
    fx[:, :, 2] = gA * (ej - Xb) + gC * ej            # a
    fx[:, :, 3] = gAb * (dj - X) + gC * dj            # ā
    fx[:, :, 4] = -gBb * bb - gD * ej                 # y
    fx[:, :, 5] = -gB * b - gD * dj                   # ȳ
    fx[:, :, 6] = gB * (ej - Yb) + gD * ej            # b
    fx[:, :, 7] = gBb * (dj - Y) + gD * dj            # b̄
    fp = np.zeros((m, 8, NP), complex)
    j = np.arange(8)
    fp[:, j, j] = gAb * ab + gBb * bb + gC * (ab - Xb + ej) + gD * (bb - Yb + ej)   # δ_j
    fp[:, j, 8 + j] = gA * a + gB * b + gC * (a - X + dj) + gD * (b - Y + dj)      # δ̄_j
    return f, fx, fp


def scale(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(m, 8) the size of f_j's terms, |n||n̄| + |d|(|n| + |n̄|) with every product in n, n̄, d
    taken in absolute value: what a relative residual divides by."""
    (X, Xb, a, ab, Y, Yb, b, bb, dj, ej), (A, Ab, B, Bb, C, D) = _blocks(x, p)
    aC = np.abs(a - X) * np.abs(ej) + np.abs(ab - Xb) * np.abs(dj) + np.abs(dj * ej)
    aD = np.abs(b - Y) * np.abs(ej) + np.abs(bb - Yb) * np.abs(dj) + np.abs(dj * ej)
    A, Ab, B, Bb = np.abs(A), np.abs(Ab), np.abs(B), np.abs(Bb)
    n, nb, d = Ab * aD + aC * Bb, B * aC + A * aD, A * Bb + Ab * B
    return n * nb + d * (n + nb)


def relative_residual(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(m,) max_j |f_j| / scale_j: 1e-16 is rounding, whatever the size of the design."""
    f = F(x, p)[0]
    return np.max(np.abs(f) / np.maximum(scale(x, p), 1e-300), axis=1)


def rotations(x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(θ_j, θ̄_j), each (m, 8): the coupler's turn from P₀ to P_j, 1 + n/d and 1 + n̄/d."""
    _, (A, Ab, B, Bb, C, D) = _blocks(x, p)
    n, nb, d = Ab * D - C * Bb, B * C - A * D, A * Bb - Ab * B
    return 1 + n / d, 1 + nb / d


# --- the symmetry group ------------------------------------------------------------------------
def swap(x: np.ndarray) -> np.ndarray:
    """The dyad swap (x, a) ↔ (y, b) of solutions (m, 8)."""
    x = np.asarray(x, complex)
    return np.concatenate([x[..., 4:], x[..., :4]], axis=-1)


def cognates(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two Roberts cognates of solutions (m, 8) (module doc: the Cayley diagram)."""
    x = np.asarray(x, complex)
    X, Xb, a, ab, Y, Yb, b, bb = (x[..., i] for i in range(NX))
    r, rb = a / (a - b), ab / (ab - bb)
    C, Cb = (1 - r) * X + r * Y, (1 - rb) * Xb + rb * Yb
    one = np.stack([X, Xb, X - a, Xb - ab, C, Cb, (1 - r) * (X - a), (1 - rb) * (Xb - ab)], axis=-1)
    two = np.stack([Y, Yb, Y - b, Yb - bb, C, Cb, r * (Y - b), rb * (Yb - bb)], axis=-1)
    return one, two


def degeneracy(y: np.ndarray, tol: float = 1e-6) -> list[str]:
    """Why a solution (8,) is a degenerate four-bar, if it is: the vectors (both isotropic
    coordinates) that vanish within ``tol`` relative to its size, by name."""
    X, Xb, a, ab, Y, Yb, b, bb = np.asarray(y, complex)
    s = tol * (1 + float(np.abs(y).max()))
    tests = {"moving pivot A at the coupler point (a = 0)": (a, ab), "moving pivot B at the coupler point (b = 0)":
             (b, bb), "zero crank (x = a)": (X - a, Xb - ab), "zero rocker (y = b)": (Y - b, Yb - bb),
             "zero coupler (a = b)": (a - b, ab - bb), "coincident ground pivots (x = y)": (X - Y, Xb - Yb)}
    return [k for k, (u, v) in tests.items() if max(abs(u), abs(v)) <= s]


def orbit(x: np.ndarray) -> np.ndarray:
    """(m, 6, 8): each solution, its two cognates, and the dyad swaps of the three."""
    x = np.asarray(x, complex)
    one, two = cognates(x)
    three = np.stack([x, one, two], axis=1)
    return np.concatenate([three, swap(three)], axis=1)


def canonical(x: np.ndarray) -> np.ndarray:
    """(m, 8): one fixed member of each solution's orbit (the smallest by a random real linear
    functional of fixed seed), so equal orbits give equal representatives."""
    orb = orbit(x)
    w = np.random.default_rng(12345).standard_normal(NX) + 1j * np.random.default_rng(54321).standard_normal(NX)
    key = (orb @ w).real
    k = np.argmin(key, axis=1)
    return orb[np.arange(orb.shape[0]), k]


# --- parameters, start pairs, a hand-built four-bar ------------------------------------------------
def params_of(P: np.ndarray) -> np.ndarray:
    """(16,) complex parameters of nine real precision points P (9, 2): δ_j, then conj(δ_j)."""
    P = np.asarray(P, float)
    if P.shape != (9, 2):
        raise ValueError(f"expected nine precision points (9, 2), got shape {P.shape}")
    z = P[:, 0] + 1j * P[:, 1]
    dz = z[1:] - z[0]
    return np.concatenate([dz, dz.conj()])


def start_pair(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A generic point (x, p) of the incidence variety, x chosen first: x random complex, each δ_j
    random complex and δ̄_j a root of f_j(x; δ_j, ·), a cubic (interpolated at four points)."""
    x = rng.standard_normal(NX) + 1j * rng.standard_normal(NX)
    d = rng.standard_normal(8) + 1j * rng.standard_normal(8)
    e = np.empty(8, complex)
    nodes = np.array([-1.0, 0.0, 1.0, 2.0]) * (1 + 0.5j)
    vals = np.array([F(x[None], np.concatenate([d, np.full(8, t)])[None])[0][0] for t in nodes])  # (4, 8)
    coef = np.linalg.solve(np.vander(nodes, 4), vals)    # (4, 8): the cubics, highest power first
    for j in range(8):
        roots = np.roots(coef[:, j])
        e[j] = roots[np.argmin(np.abs(roots - rng.standard_normal()))]
    return x, np.concatenate([d, e])


def fourbar_x(A, B, Ma, Mb, P0) -> np.ndarray:
    """The unknowns (8,) of a real four-bar: ground pivots A, B, moving pivots Ma, Mb and the
    coupler point P0, all in the first pose (2-vectors)."""
    z = [complex(*np.asarray(v, float)) - complex(*np.asarray(P0, float)) for v in (A, Ma, B, Mb)]
    return np.array([z[0], z[0].conjugate(), z[1], z[1].conjugate(),
                     z[2], z[2].conjugate(), z[3], z[3].conjugate()])


def coupler_points(A, B, crank: float, coupler: float, rocker: float, rho: complex,
                   angles: np.ndarray, branch: int = 1) -> dict[str, np.ndarray]:
    """A four-bar's closed-form loop solution at crank angles (rad): the crank tip M_A = A +
    crank·e^{iφ}, the rocker tip M_B on both circles (|M_B − M_A| = coupler, |M_B − B| = rocker;
    ``branch`` ±1 picks the intersection) and the coupler point P = M_A + ρ (M_B − M_A).
    Returns complex arrays ``Ma``, ``Mb``, ``P``; raises ValueError where the loop does not close."""
    a, bp = complex(*A), complex(*B)
    ma = a + crank * np.exp(1j * np.asarray(angles, float))
    dv = bp - ma
    dist = np.abs(dv)
    # M_B = M_A + coupler e^{i(arg dv + s·α)}, α the triangle's angle at M_A (law of cosines)
    c = (coupler**2 + dist**2 - rocker**2) / (2 * coupler * dist)
    if np.any(np.abs(c) > 1):
        raise ValueError("the loop does not close at some crank angle")
    mb = ma + coupler * np.exp(1j * (np.angle(dv) + branch * np.arccos(c)))
    return {"Ma": ma, "Mb": mb, "P": ma + rho * (mb - ma)}
