"""Least squares that keeps the mechanism exact (issue 22 item 6): the two textbook fits of
examples/ against independent solutions of the same objective, the geometric rows exact with
every method, joint weights, angle-unit joint_angle rows, the exit code of a missed tolerance and
a run's target on a unit vector."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.core.problem import Problem
from natsynth.synth.spec.load import model_from_dict, read_toml
from natsynth.synth.synthesis import load_spec, synthesize

from natsynth.cli_synthesize import main as synth_main

EX = Path(__file__).resolve().parent.parent / "examples"
FOURBAR6 = EX / "fourbar_function_ls6.toml"
RSSR5 = EX / "rssr_function_ls5.toml"


def _pairs(doc: dict) -> tuple[np.ndarray, np.ndarray]:
    j_in, j_out = doc["joint"][:2]
    pps = doc["mechanism"]["precision_points"]
    return (np.radians([j_in["angle_deg"][p] for p in pps]), np.radians([j_out["angle_deg"][p] for p in pps]))


def _chord(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    """The structural error as the angle rows measure it: the chord 2 sin(Δ/2) of each pair."""
    return 2 * np.sin((got - want) / 2)


def fourbar_output(a: float, b: float, c: float, theta: np.ndarray, d: float = 1.0) -> np.ndarray:
    """Rocker angle of the four-bar A = 0, B = (d, 0), crank a, coupler b, rocker c, on the branch
    with the coupler above the rocker pivot: |B + c e(φ) − a e(θ)| = b solved for φ."""
    dx, dy = d - a * np.cos(theta), -a * np.sin(theta)
    A, B, C = 2 * c * dx, 2 * c * dy, b * b - c * c - dx * dx - dy * dy
    return np.arctan2(B, A) + np.arccos(np.clip(C / np.hypot(A, B), -1, 1))


def freudenstein(theta: np.ndarray, phi: np.ndarray, d: float = 1.0) -> tuple[float, float, float]:
    """Freudenstein's linear least squares: K1 cos φ − K2 cos θ + K3 = cos(θ − φ), K1 = d/a,
    K2 = d/c, K3 = (a² + c² + d² − b²)/(2ac)."""
    M = np.column_stack([np.cos(phi), -np.cos(theta), np.ones_like(theta)])
    K = np.linalg.lstsq(M, np.cos(theta - phi), rcond=None)[0]
    a, c = d / K[0], d / K[1]
    return a, math.sqrt(a * a + c * c + d * d - 2 * a * c * K[2]), c


def rssr_output(a: float, b: float, s: float, L: float, theta: np.ndarray, near: np.ndarray,
                d: float, h: float) -> np.ndarray:
    """Rocker angle of the RSSR of tests/test_rssr.py's closed form (input axis z through the
    origin, output axis x through (0, d, h)): the loop equation is A cos φ + B sin φ = C; of its
    two roots the one nearer ``near``."""
    K0 = s * s + a * a + b * b + d * d + h * h - L * L
    A, B = 2 * d * b - 2 * a * b * np.sin(theta), np.full_like(theta, 2 * h * b)
    C = -K0 + 2 * s * a * np.cos(theta) + 2 * d * a * np.sin(theta)
    base, dl = np.arctan2(B, A), np.arccos(np.clip(C / np.hypot(A, B), -1, 1))
    r1, r2 = base + dl, base - dl
    off = lambda r: np.abs(np.angle(np.exp(1j * (r - near))))  # noqa: E731
    return np.where(off(r1) < off(r2), r1, r2)


@pytest.fixture(scope="module")
def fourbar6():
    model = load_spec(FOURBAR6)
    return model, synthesize(model)


@pytest.fixture(scope="module")
def rssr5():
    model = load_spec(RSSR5)
    return model, synthesize(model)


def test_six_point_fourbar_equals_an_independent_fit(fourbar6):
    """The same objective (the chord of each output angle missed, inputs exact) minimised by scipy
    on the closed-form output, from Freudenstein's linear least squares."""
    from scipy.optimize import least_squares

    _, res = fourbar6
    theta, phi = _pairs(read_toml(FOURBAR6))
    start = freudenstein(theta, phi)
    ref = least_squares(lambda p: _chord(fourbar_output(*p, theta), phi), start,
                        xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    assert res.accepted and res.assessment.hard_ok
    for k, v in zip("abc", ref):
        assert res.design[k] == pytest.approx(v, rel=1e-6), k
    err = np.degrees(fourbar_output(*ref, theta) - phi)
    assert 0.3 < np.max(np.abs(err)) < 0.5  # a real compromise, within the spec's 0.5 deg
    offs = [t["off"] for t in res.assessment.targets if t["label"] == "output:angle"]
    np.testing.assert_allclose(offs, err, atol=1e-5)
    # Freudenstein's own design minimises the equation error, not the angles: it misses 0.5 deg
    assert np.max(np.abs(np.degrees(fourbar_output(*start, theta) - phi))) > 0.5


def test_five_pair_rssr_equals_an_independent_fit(rssr5):
    from scipy.optimize import least_squares

    model, res = rssr5
    doc = read_toml(RSSR5)
    theta, phi = _pairs(doc)
    d, h = doc["points"]["D"]["fixed"][1:]
    ref = least_squares(lambda p: _chord(rssr_output(*p, theta, phi, d, h), phi), [0.33, 0.45, 0.35, 1.05],
                        xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    assert res.accepted and res.assessment.hard_ok
    for k, v in zip("absL", ref):
        assert res.design[k] == pytest.approx(v, rel=1e-6), k
    # the radii are fitted, not shrunk to their bounds (joint_angle rows in angle units)
    assert res.design["a"] > 0.2 and res.design["b"] > 0.3
    assert 0.3 < np.max(np.abs(np.degrees(rssr_output(*ref, theta, phi, d, h) - phi))) < 0.5


@pytest.mark.parametrize("method", ["gn", "lm", "trf"])
@pytest.mark.parametrize("which", ["fourbar6", "rssr5"])
def test_geometric_rows_and_inputs_are_exact_with_every_method(request, which, method):
    """Every geometric row to rounding (below 1e-4 of the 1e-8 relative tolerance), the inputs
    exact, the same design from gn, lm and trf."""
    model, base = request.getfixturevalue(which)
    res = base if method == "gn" else synthesize(model, method=method)
    a = res.assessment
    assert res.accepted and a.hard_ok and a.worst_hard["scaled"] < 1e-4, a.worst_hard
    inputs = [t for t in a.targets if t["label"] == "input:angle"]
    assert inputs and max(abs(t["off"]) for t in inputs) < 1e-9
    for k, v in base.design.items():
        assert res.design[k] == pytest.approx(v, rel=1e-6), k


def test_the_weighted_form_gave_geometry_away():
    """Why the split: the same six pairs as one weighted ΦᵀΦ (every row fitted, the old least
    squares) trade the coupler's length for the angles, so the design does not assemble."""
    from natsynth.synth.solvers.front import solve

    problem = Problem.from_model(load_spec(FOURBAR6))
    res = solve(problem, goal="exact", max_iter=200)
    assert not res.assessment.hard_ok  # the exact goal minimises every row alike: no mechanism
    fitted = solve(problem, goal="least_squares")
    assert fitted.assessment.hard_ok and fitted.accepted


def test_joint_weight_reaches_the_row_and_a_bad_weight_is_one_line(tmp_path, capsys):
    doc = read_toml(RSSR5)
    doc["joint"][1]["weight"] = 3.0
    model = model_from_dict(doc)
    assert {c.label: c.weight for c in model.constraints}["output:angle"] == 3.0
    text = RSSR5.read_text().replace('tolerance = 0.5 ', 'weight = -2.0\ntolerance = 0.5 ')
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    assert synth_main(["synthesize", str(spec)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "joint[1].weight: expected a positive number, got -2.0" in err[0]
    doc = read_toml(RSSR5)
    del doc["joint"][1]["angle_deg"], doc["joint"][1]["tolerance"]
    doc["joint"][1]["weight"] = 2.0
    with pytest.raises(Exception, match=r"joint\[1\]\.weight: there is no angle target"):
        model_from_dict(doc)


def test_joint_angle_rows_are_dimensionless():
    """On an arm of radius ρ the rows are the chord of the angle missed, whatever ρ: a fit cannot
    make them small by shrinking the radius (they were ρ × the chord)."""
    from natsynth.synth.core.constraints import JointAngle

    k = JointAngle(3)
    u, r = np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]])
    for rho in (0.01, 1.0, 100.0):
        p = rho * np.array([[math.cos(0.3), math.sin(0.3), 0.0]])
        e = k.compute_error([p, np.zeros((1, 3)), u, r, np.array([[rho]]), np.array([[0.2]])])
        assert np.linalg.norm(e) == pytest.approx(2 * math.sin(0.05), rel=1e-12)


def test_synthesize_exits_1_when_a_tolerance_is_missed(tmp_path, capsys):
    spec = tmp_path / "tight.toml"
    spec.write_text(FOURBAR6.read_text().replace("tolerance = 0.5 ", "tolerance = 0.05 "))
    assert synth_main(["synthesize", str(spec), "-o", str(tmp_path / "r.json")]) == 1
    out = capsys.readouterr().out
    # the fit's errors are 0.14-0.39 deg (test above): every pair misses 0.05
    assert "status: NOT ACCEPTED (6 of 6 target rows with a tolerance outside it;" in out
    assert "fitted" not in out  # the inputs hold exactly: met, not a compromise
    assert out.count("— MISSED") == 6
    assert not (tmp_path / "r.json").exists() and (tmp_path / "r.failed.json").exists()


def test_run_measures_a_vector_target_on_the_solver(tmp_path):
    """examples/quick_return.toml with its rocker's angle given as a position target on the slot's
    unit vector u: a crank drive, so MuJoCo has no site for it; the run measures it on the
    solver's analysis at each input (it failed as 'MuJoCo has no site', inf > 0) and passes."""
    from natsynth.cli import main

    text = (EX / "quick_return.toml").read_text()
    line = 'angle_deg = { "1" = 63.43494882292201, "2" = 80.1039093610171, "3" = 109.1066053508691 }\n'
    assert line in text
    ang = {"1": 63.43494882292201, "2": 80.1039093610171, "3": 109.1066053508691}
    target = ", ".join(f'"{k}" = [{math.cos(math.radians(v))!r}, {math.sin(math.radians(v))!r}]'
                       for k, v in ang.items())
    text = text.replace(line, "").replace(
        "[drive]\n", f'[[constraint]]\nkind = "position"\nlabel = "slot_direction"\npoint = "u"\n'
                     f"target = {{ {target} }}\n\n[drive]\n")
    spec = tmp_path / "qr_vector.toml"
    spec.write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out)]) == 0
    import json

    checks = json.loads((out / "validation.json").read_text())["checks"]
    lines = [c for c in checks if "slot_direction" in c["name"]]
    assert len(lines) == 3 and all(c["ok"] and "(solver" in c["name"] for c in lines)
