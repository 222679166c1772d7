"""Polynomial export (synth.homotopy.polynomial): every kind's polynomial equals its residual, the
square-down keeps the block structure and the true solutions, and the Bézout counts are right."""

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.core.model import Model
from natsynth.synth.core.problem import Problem
from natsynth.synth.homotopy.polynomial import NotPolynomial, Poly, export, mhom_bezout, polynomial_system
from natsynth.synth.solvers.front import solve
from natsynth.synth.synthesis import load_spec

ROOT = Path(__file__).resolve().parents[1]


def _spatial_model() -> Model:
    """A 3D model using unit, dot, angle, collinear, lincomb, triple, coordinate, anchor, position."""
    m = Model(3, ["1", "2"])
    m.design_variable("La", 1.5)
    m.design_variable("c1", 0.3)
    m.design_variable("V", 0.2)
    m.point("O", fixed=[0.0, 0.0, 0.0])
    m.point("P", initial=[1.0, 0.5, 0.2])
    m.point("Q", initial=[0.2, 1.0, 0.4])
    m.point("T", prescribed={"1": [0.3, 0.1, 0.9], "2": [0.2, 0.4, 0.8]})
    m.vector("u", initial=[0.0, 0.6, 0.8])
    m.add("unit", vector="u")
    m.add("dot", a="u", b=["O", "P"], value=0.4)
    m.add("angle", a=["O", "P"], b="u", la="La", angle_deg=60.0)
    m.add("collinear", a=["O", "Q"], b=["P", "T"])
    m.add("lincomb", point="Q", origin="O", basis=["u", ["O", "P"]], coefficients=["c1", 0.7])
    m.add("triple", a=["O", "P"], b=["O", "Q"], c="u", value="V")
    m.add("coordinate", point="P", axis="z", value=0.25)
    m.add("anchor", design="La")
    m.add("position", point="Q", target={"1": [0.1], "2": [0.3]}, components=["x"])
    return m


def _planar_model() -> Model:
    m = Model(2, ["1", "2", "3"])
    m.design_variable("xi", 0.4)
    m.design_variable("eta", -0.2)
    m.design_variable("L", 2.0)
    m.point("A", fixed=[0.0, 0.0])
    m.point("P", prescribed={"1": [1.0, 0.0], "2": [1.2, 0.3], "3": [1.1, 0.8]})
    m.point("Q", prescribed={"1": [2.0, 0.0], "2": [2.1, 0.6], "3": [1.7, 1.6]})
    m.point("1", initial=[1.5, 0.1])
    m.point("2", initial=[0.5, 1.0])
    m.add("local2d", point="1", origin="P", axis="Q", xi="xi", eta="eta")
    m.add("angle2d", point="2", origin="A", length="L", angle_deg={"1": 20.0, "2": 50.0, "3": 80.0})
    m.add("cross2d", points=["A", "1", "2"], value=0.3)
    return m


CASES = {"spatial": _spatial_model, "planar": _planar_model,
         "fourbar_path": lambda: load_spec(ROOT / "examples/fourbar_path.toml"),
         "five_link": lambda: load_spec(ROOT / "examples/five_link.toml"),
         "slider_crank": lambda: load_spec(ROOT / "tests/specs/slider_crank.toml")}


@pytest.mark.parametrize("case", sorted(CASES))
def test_rows_equal_residual_at_random_complex_points(case):
    pr = Problem.from_model(CASES[case]())
    ps = export(pr)
    assert len(ps.rows) == pr.m
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = pr.x0 + rng.standard_normal(pr.nx) + 1j * rng.standard_normal(pr.nx)
        want = ps.full_residual(x)
        assert np.abs(ps.row_values(ps.to_poly_x(x)) - want).max() <= 1e-10 * max(1.0, np.abs(want).max())


def test_every_polynomial_kind_is_covered():
    kinds = {i.kind.name for c in ("spatial", "planar") for i in Problem.from_model(CASES[c]()).instances}
    assert kinds >= {"unit", "dot", "angle", "collinear", "lincomb", "triple", "coordinate", "anchor",
                     "position", "local2d", "angle2d", "cross2d"}


def test_degrees_are_exact():
    pr = Problem.from_model(load_spec(ROOT / "examples/fourbar_path.toml"))
    ps = export(pr)
    assert max(p.degree() for p in ps.rows) == 2
    # cross2d 1-2-3 with 3 prescribed: linear in W, bilinear in the coordinates of 1 and 2
    cross = ps.rows[pr.slices[-1].start]
    assert cross.degree(set(range(pr.layout.n_q, pr.nx))) == 1


def test_linedet_and_unknown_angles_are_refused():
    with pytest.raises(NotPolynomial, match="linedet"):
        export(Problem.from_model(load_spec(ROOT / "examples/five_link_curve.toml")))
    m = _planar_model()
    m.design_variable("psi", 0.3)
    m.add("angle2d", point="2", origin="A", length="L", angle="psi")
    with pytest.raises(NotPolynomial, match="unknown angle"):
        export(Problem.from_model(m))


def test_square_down_keeps_blocks_and_the_paper_design():
    pr = Problem.from_model(load_spec(ROOT / "examples/fourbar_path.toml"))
    r = solve(pr, method="gn")
    ps = polynomial_system(pr, r.x, seed=4)
    # 30 rows, rank 26: precision point 1 keeps its 6 rows, the others 5 (the coupler's W is
    # redundant given the three coupler sides once W is fixed at the first point)
    assert [ps.kept[(i,)] for i in range(5)] == [6, 5, 5, 5, 5]
    assert ps.note == ""
    for i, p in enumerate(ps.square):  # each square equation stays inside one precision point
        touched = {g for g, grp in enumerate(ps.groups[:5]) if p.variables() & set(grp)}
        assert len(touched) == 1, i
    assert ps.squared == list(range(pr.layout.n_q, pr.nx - 1))   # the five lengths, not W
    y = ps.to_poly_x(r.x)
    assert np.abs(ps.square_residual(y)).max() < 1e-9
    # the square system at the solution is regular (the randomisation kept the rank)
    J = np.array([[g.evaluate(ps._values(y, None)) for g in (p.diff(v) for v in range(pr.nx))]
                  for p in ps.square], complex)
    assert np.linalg.matrix_rank(J) == pr.nx
    assert ps.total_degree() == 2**26


def test_without_reference_rows_are_mixed_globally():
    pr = Problem.from_model(load_spec(ROOT / "examples/fourbar_path.toml"))
    ps = polynomial_system(pr, None, seed=1)
    assert "mixed globally" in ps.note
    assert all(len(p.variables()) > 20 for p in ps.square)


def test_mhom_bezout():
    # x·y − 1, x + y − 2 in groups {x}, {y}: bidegrees (1,1), (1,1) → 2
    assert mhom_bezout(np.array([[1, 1], [1, 1]]), [1, 1]) == 2
    # two bilinear equations in ({x1, x2}, {}) groups of sizes 2 and 0 → 1·1 = 1
    assert mhom_bezout(np.array([[1], [1]]), [2]) == 1
    # eigenvalue problem A v = λ v, v·c = 1 in n = 3: groups {v} (3) and {λ} (1): 3 solutions
    d = np.array([[1, 1], [1, 1], [1, 1], [1, 0]])
    assert mhom_bezout(d, [3, 1]) == 3
    assert mhom_bezout(np.array([[2, 2]] * 2), [1, 1]) == 8


def test_poly_arithmetic_and_diff():
    x, y = Poly.var(0), Poly.var(1)
    p = (x - 2.0) ** 2 * y + 3.0 * x / 2.0 - 1.0
    v = np.array([1.5, -0.5])
    assert p.evaluate(v) == pytest.approx((1.5 - 2) ** 2 * -0.5 + 2.25 - 1.0)
    assert p.diff(0).evaluate(v) == pytest.approx(2 * (1.5 - 2) * -0.5 + 1.5)
    assert p.diff(1).evaluate(v) == pytest.approx((1.5 - 2) ** 2)
    assert p.degree() == 3 and p.degree({1}) == 1
    with pytest.raises(NotPolynomial):
        _ = x / y
