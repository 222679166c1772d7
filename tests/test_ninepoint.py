"""The nine-point family (synth/homotopy/ninepoint.py): its equations on a hand-built four-bar,
its derivatives against finite differences, its symmetry group, and the one-to-one map to the
natural-coordinate model of examples/fourbar_path_nine_points.toml."""

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth import load_spec
from natsynth.synth.core.problem import Problem
from natsynth.synth.homotopy import ninepoint as nine
from natsynth.synth.homotopy import ninepoint_model as nm

SPEC = Path(__file__).resolve().parents[1] / "examples" / "fourbar_path_nine_points.toml"
# the example's four-bar (its header comment): pivots, crank / coupler / rocker, coupler point ρ
A, B, RHO = (0.0, 0.0), (4.0, 0.3), 0.35 + 0.8j
ANGLES = 0.3 + 0.65 * np.arange(9)


def _fourbar(A=A, B=B, lengths=(1.0, 3.5, 3.0), rho=RHO, angles=ANGLES):
    cp = nine.coupler_points(A, B, *lengths, rho, angles)
    P = np.c_[cp["P"].real, cp["P"].imag]
    ma, mb = cp["Ma"][0], cp["Mb"][0]
    return nine.fourbar_x(A, B, (ma.real, ma.imag), (mb.real, mb.imag), P[0]), P


def _random(rng, m):
    return (rng.standard_normal((m, nine.NX)) + 1j * rng.standard_normal((m, nine.NX)),
            rng.standard_normal((m, nine.NP)) + 1j * rng.standard_normal((m, nine.NP)))


@pytest.mark.parametrize("geometry", [
    dict(),
    dict(A=(1.0, -2.0), B=(-3.0, 0.5), lengths=(1.5, 4.0, 3.2), rho=-0.4 + 1.3j, angles=np.linspace(0, 6, 9)),
])
def test_equations_vanish_on_a_hand_built_fourbar(geometry):
    # the residual relative to the size of f_j's terms: a real design to rounding (1e-12)
    y, P = _fourbar(**geometry)
    p = nine.params_of(P)
    assert nine.relative_residual(y[None], p)[0] <= 1e-12
    # and the rotations are the coupler's: |θ_j| = 1, θ̄_j = conj(θ_j)
    th, thb = nine.rotations(y[None], p)
    assert np.abs(th * thb - 1).max() <= 1e-12 and np.abs(thb - th.conj()).max() <= 1e-12


def test_a_perturbed_point_is_not_a_solution():
    y, P = _fourbar()
    P = P.copy()
    P[5, 1] += 1e-3
    assert nine.relative_residual(y[None], nine.params_of(P))[0] > 1e-6


def test_derivatives_against_complex_finite_differences():
    # f is holomorphic: a central difference along a complex direction h has error O(h²) ~ 1e-12
    # relative at h = 1e-6 (here 1e-8 leaves room for the rounding of f, ~1e-16 / 1e-6)
    rng = np.random.default_rng(3)
    x, p = _random(rng, 4)
    f, fx, fp = nine.F(x, p)
    h = 1e-6 * np.exp(0.7j)
    for i in range(nine.NX):
        e = np.zeros(nine.NX, complex)
        e[i] = h
        fd = (nine.F(x + e, p)[0] - nine.F(x - e, p)[0]) / (2 * h)
        assert np.abs(fd - fx[:, :, i]).max() <= 1e-8 * np.abs(fx).max()
    for k in range(nine.NP):
        e = np.zeros(nine.NP, complex)
        e[k] = h
        fd = (nine.F(x, p + e)[0] - nine.F(x, p - e)[0]) / (2 * h)
        assert np.abs(fd - fp[:, :, k]).max() <= 1e-8 * np.abs(fp).max()


def test_shapes_and_broadcast_parameters():
    rng = np.random.default_rng(4)
    x, p = _random(rng, 3)
    f, fx, fp = nine.F(x, p[0])
    assert f.shape == (3, 8) and fx.shape == (3, 8, 8) and fp.shape == (3, 8, 16)
    np.testing.assert_allclose(nine.F(x[1:2], p[0])[0], f[1:2], rtol=1e-14)


def test_start_pair_lies_on_the_incidence_variety():
    x, p = nine.start_pair(np.random.default_rng(5))
    assert nine.relative_residual(x[None], p)[0] <= 1e-12


def test_symmetry_group_maps_solutions_to_solutions():
    # at a generic complex point (x chosen first) and on the real four-bar
    for y, p in (nine.start_pair(np.random.default_rng(6)), (lambda yp: (yp[0], nine.params_of(yp[1])))(_fourbar())):
        orb = nine.orbit(y[None])[0]
        assert orb.shape == (6, 8)
        assert nine.relative_residual(orb, p).max() <= 1e-12
        # six distinct solutions (the group acts freely on a generic point)
        gaps = [np.abs(orb[i] - orb[j]).max() for i in range(6) for j in range(i)]
        assert min(gaps) > 1e-3


def test_the_group_is_closed_of_order_six():
    # the orbit of every orbit member is the same set: a cognate of a cognate is a member
    y, _ = nine.start_pair(np.random.default_rng(7))
    orb = nine.orbit(y[None])[0]
    for z in orb:
        other = nine.orbit(z[None])[0]
        assert all(np.abs(other - w).max(axis=1).min() <= 1e-10 * np.abs(orb).max() for w in orb)
    # one representative per orbit, whichever member is given
    can = nine.canonical(orb)
    assert np.abs(can - can[0]).max() <= 1e-12 * np.abs(orb).max()


def test_cognates_of_the_real_fourbar_are_the_cayley_diagram():
    # closed form check: the third ground pivot C makes ABC similar to the coupler triangle
    y, P = _fourbar()
    one, two = nine.cognates(y[None])
    z0 = complex(*P[0])
    a_, b_, c_ = A[0] + 1j * A[1], B[0] + 1j * B[1], one[0, 4] + z0
    ma, mb = y[2] + z0, y[6] + z0
    assert abs((c_ - a_) / (b_ - a_) - (z0 - ma) / (mb - ma)) <= 1e-12
    assert abs(two[0, 4] - one[0, 4]) <= 1e-12   # both cognates share C


def test_spec_matches_and_maps_one_to_one():
    model = load_spec(SPEC)
    assert nm.matches(model)
    assert not nm.matches(load_spec(SPEC.parent / "fourbar_path_free_pivots.toml"))
    pr = Problem.from_model(model)
    P = nm.precision_points(model)
    y, P_built = _fourbar()
    # the spec holds the four-bar's points as one machine printed them (repr, exact there); another
    # machine's sin/cos may differ in the last bit, so: the same points to a few ulps of the largest
    np.testing.assert_allclose(P, P_built, rtol=0, atol=8 * np.finfo(float).eps * np.abs(P_built).max())
    orb = nine.orbit(y[None])[0]
    xs = [nm.to_model_x(pr, P, z) for z in orb]
    for z, x in zip(orb, xs):
        assert np.abs(pr.residual(x)).max() <= 1e-12 * max(1.0, np.abs(x).max()) ** 2
        assert np.abs(nm.from_model_x(pr, P, x) - z).max() <= 1e-12
    # six distinct model solutions (the dyad swap renames the crank)
    assert min(np.abs(xs[i] - xs[j]).max() for i in range(6) for j in range(i)) > 1e-3
    # the first is the hand-built design
    d = pr.design_values(xs[0].real)
    assert d["xB"] == pytest.approx(4.0, abs=1e-12) and d["L12"] == pytest.approx(3.5, abs=1e-12)


def test_complex_solutions_map_to_complex_model_solutions():
    # a complex family solution at the spec's real parameters is not at hand without tracking;
    # the map's algebra is checked at a generic complex point against the model's rows written
    # in isotropic form: |1_j − A|² = L1A² for every pose
    y, p = nine.start_pair(np.random.default_rng(8))
    th, thb = nine.rotations(y[None], p)
    X, Xb, a, ab = y[:4]
    lhs = (p[:8] + th[0] * a - X) * (p[8:] + thb[0] * ab - Xb)
    assert np.abs(lhs - (a - X) * (ab - Xb)).max() <= 1e-10 * abs((a - X) * (ab - Xb))


def test_the_registry_finds_the_family_and_maps_like_the_model_module():
    from natsynth.synth.homotopy.families import FAMILIES, family_of
    from natsynth.synth.homotopy.families.ninepoint import NinePoint

    model = load_spec(SPEC)
    fam = family_of(model)
    assert isinstance(fam, NinePoint) and FAMILIES[fam.key] is fam and fam.solves_itself
    assert family_of(load_spec(SPEC.parent / "fourbar_path.toml")) is not fam
    pr = Problem.from_model(model)
    y, _ = _fourbar()
    P = nm.precision_points(model)   # the spec's own points, the family's input (not a rebuilt copy)
    np.testing.assert_array_equal(fam.to_model_x(pr, y), nm.to_model_x(pr, P, y))
    np.testing.assert_array_equal(fam.parameters(model), nine.params_of(P))
    p = fam.random_instance(np.random.default_rng(0))
    assert p.shape == (16,) and np.allclose(p[8:], p[:8].conj())
