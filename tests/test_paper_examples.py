"""The paper's planar examples, from the paper's starting points (Tables 2-6)."""

import math
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.analysis.branches import branch_report
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.core.problem import Problem
from natsynth.synth.spec.load import solver_options
from natsynth.synth.synthesis import load_spec, synthesize

EX = Path(__file__).resolve().parent.parent / "examples"


def _solve(name):
    m = load_spec(EX / name)
    return m, synthesize(m, **solver_options(m))


@pytest.fixture(scope="module")
def fourbar():
    return _solve("fourbar_path.toml")


def test_example1_reproduces_table3(fourbar):
    m, r = fourbar
    p = Problem.from_model(m)
    assert (p.m, p.nx) == (30, 26)  # paper: 30 equations, 26 unknowns
    assert r.solved and r.outcome == "solved" and r.objective_final < 1e-10
    d = r.design
    expected = {"L1A": 9.225, "L12": 2.502, "L2B": 8.844, "L13": 3.397, "L23": 3.712}
    for k, v in expected.items():
        assert d[k] == pytest.approx(v, abs=1.5e-3), k  # the issue quotes 3 decimals
    # W printed 8.23 is a slip: it must equal twice the coupler triangle's area (8.26)
    a, b, c = d["L12"], d["L13"], d["L23"]
    s = (a + b + c) / 2
    assert d["W"] == pytest.approx(2 * math.sqrt(s * (s - a) * (s - b) * (s - c)), rel=1e-9)
    assert d["W"] == pytest.approx(8.26, abs=0.005)
    # Table 2 final natural coordinates to the printed digits
    t2 = {"1": [6.86, 6.17, 7.67, 8.53], "2": [6.04, 6.97, 7.94, 8.60],
          "3": [4.25, 8.19, 6.75, 8.23], "4": [2.97, 8.73, 5.03, 7.32], "5": [2.83, 8.78, 4.25, 6.72]}
    for pp, row in t2.items():
        got = r.coordinates[pp]["1"] + r.coordinates[pp]["2"]
        np.testing.assert_allclose(got, row, atol=0.0051)


def test_example1_crank_sweep_passes_through_every_precision_point(fourbar):
    """Kinematic analysis of the result: the coupler point meets P1..P5 (tolerance 1e-9 of the
    linkage size), reaching P5 only after the crank's limit position."""
    m, r = fourbar
    drive = Drive.from_meta(m.meta["drive"])
    rep = branch_report(m, r.design, r.coordinates, drive)
    assert [p["reached"] for p in rep["precision_points"]] == [True] * 5
    assert rep["sequence"] == ["1", "2", "3", "4", "5"]
    assert rep["defects"] == ["branch"]
    # limit positions of the crank: coupler and rocker collinear, |r1 − B| = L12 ± L2B
    d = r.design
    exact = [math.degrees(math.acos((d["L1A"] ** 2 + 100 - s**2) / (20 * d["L1A"])))
             for s in (d["L12"] + d["L2B"], abs(d["L12"] - d["L2B"]))]
    got = [lm["drive_deg"] for lm in rep["limit_positions"]]
    np.testing.assert_allclose(got, exact, atol=1e-8)
    # and a plain crank sweep from P1 meets P2..P4 on its way to the limit
    an = Analysis(m, r.design, r.coordinates["1"], drive)
    angles = [drive.value(r.coordinates[p]) for p in m.precision_points[:4]]
    sw = an.sweep(np.array(angles))
    assert sw.complete
    for pp, c in zip(m.precision_points[:4], sw.coordinates):
        np.testing.assert_allclose(c["3"], r.coordinates[pp]["3"], atol=1e-9 * 10)


def test_example2_stage1_reproduces_table5():
    m, r = _solve("wiper_linkage1.toml")
    p = Problem.from_model(m)
    assert (p.m, p.nx) == (15, 11)
    # regression pin: 41666.113 was copied from this code's output (the paper prints 41666.0)
    assert r.objective_initial == pytest.approx(41666.113, abs=1e-3)
    assert r.solved and r.objective_final < 1e-20
    assert r.rank.redundant_equations == 4  # the paper's four sin/cos redundancies
    assert [round(r.design[k], 2) for k in ("LA", "L12", "L2B")] == [3.58, 36.00, 4.67]
    assert r.design["L2B"] == pytest.approx(3 / math.cos(math.radians(50)), rel=1e-9)


def test_example2_stage2_reproduces_table6():
    m, r = _solve("wiper_linkage2.toml")
    assert r.solved and r.objective_final < 1e-20
    assert r.design["L2B"] == pytest.approx(4.6672, abs=1e-4)  # taken from stage 1, held
    assert round(r.design["L23"], 2) == 57.29 and round(r.design["LC"], 2) == 5.87


def test_methods_agree_on_example1(fourbar):
    _, ref = fourbar
    m = load_spec(EX / "fourbar_path.toml")
    for method in ("lm", "trf"):
        r = synthesize(m, method=method)
        assert r.solved, method
        for k in ("L1A", "L12", "L2B", "L13", "L23"):
            # squared-distance form: a length is defined up to its sign
            assert abs(r.design[k]) == pytest.approx(ref.design[k], rel=1e-6), (method, k)


def test_not_converged_is_reported_honestly():
    m = load_spec(EX / "fourbar_path.toml")
    r = synthesize(m, max_iter=2)
    assert not r.solved and r.outcome == "not_solved" and not r.accepted
    assert r.stop_reason == "max_iter" and r.status_name == "max_iterations"
    assert "not converged" in r.message
    # the same spec asked for a least-squares compromise is still not accepted at max_iter
    assert synthesize(m, max_iter=2, goal="least_squares").outcome == "not_solved"
