"""Implicit-function-theorem sensitivities against central finite differences of re-solved
kinematic analyses (five-link, camber / toe / wheel-centre y at ±100 mm travel)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import read_csv_with_defaults
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.analysis.sensitivity import parameter_slots, wheel_sensitivity
from natsynth.synth.core.problem import Problem
from natsynth.synth.suspension.wheel import wheel_angles
from natsynth.synth.synthesis import load_spec

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "five_link.toml"


@pytest.fixture(scope="module")
def nominal():
    from natsynth.synth.synthesis import synthesize

    model = load_spec(SPEC)
    r = synthesize(model)
    drive = Drive.from_meta(model.meta["drive"])
    pose = r.coordinates["2"]
    values = drive.value(pose) + np.array([-0.1, 0.0, 0.1])
    ws = wheel_sensitivity(model, r.design, pose, drive, values, "11", "12", "left")
    return model, r.design, pose, drive, values, ws


def _solve_tight(an: Analysis, v: float, q: np.ndarray) -> np.ndarray:
    q, _ = an.solve(v, q)
    q, _ = an.solve(v, q, tol=1e-30, max_iter=4)  # Newton to round-off: FD needs every digit
    return q


def _metrics(model, design, pose, drive, values, qs, change: tuple[str, float], centre: str = "11",
             axis_point: str = "12") -> np.ndarray:
    """Camber, toe, y11 at ``values`` of the model with one parameter changed, re-solved from the
    nominal configurations."""
    name, dv = change
    m = model.copy()
    d = dict(design)
    if "." in name:
        p, ax = name.split(".")
        m.entities[p].value["xyz".index(ax)] += dv
    else:
        d[name] += dv
    an = Analysis(m, d, pose, drive)
    out = []
    for v, q in zip(values, qs):
        z = an.problem.z(_solve_tight(an, v, q))
        c = z[an.problem.layout.entity_index[centre][0]]
        a = z[an.problem.layout.entity_index[axis_point][0]]
        cam, toe = wheel_angles(c, a, "left")
        out.append([float(cam), float(toe), c[1]])
    return np.array(out)


@pytest.mark.parametrize("param", ["1.x", "3.z", "5.y", "L3_8", "c7_2", "D6_9"])
def test_ift_matches_central_differences(nominal, param):
    model, design, pose, drive, values, ws = nominal
    j = ws.parameters.index(param)
    # lengths: 10 µm; dot products (m²) and coefficients: 1e-6 of their value
    # (FD truncation ~ h²: the knuckle dot products curve hard)
    h = 1e-5 if "." in param or param.startswith("L") else 1e-6 * abs(design[param])
    fd = (_metrics(model, design, pose, drive, values, ws.q, (param, h))
          - _metrics(model, design, pose, drive, values, ws.q, (param, -h))) / (2 * h)
    ift = np.stack([ws.d_camber[:, j], ws.d_toe[:, j], ws.d_lateral[:, j]], axis=1)
    scale = np.abs(ift).max(axis=0)
    # 1e-6 relative to the largest derivative of that metric over the travel
    assert np.all(np.abs(fd - ift) <= 1e-6 * scale), (param, fd, ift)


def test_nominal_curves_match_the_wheel_module(nominal):
    model, design, pose, drive, values, ws = nominal
    an = Analysis(model, design, pose, drive)
    z = an.problem.z(ws.q[-1])
    cam, toe = wheel_angles(z[an.problem.layout.entity_index["11"][0]], z[an.problem.layout.entity_index["12"][0]])
    assert abs(cam - ws.camber[-1]) < 1e-12 and abs(toe - ws.toe[-1]) < 1e-12


def test_every_hardpoint_coordinate_is_a_parameter(nominal):
    model, design, pose, drive, values, ws = nominal
    an = Analysis(model, design, pose, drive)
    slots = parameter_slots(an)
    assert {f"{p}.{a}" for p in "12345" for a in "xyz"} <= set(slots)
    with pytest.raises(KeyError):
        parameter_slots(an, ["nope.x"])


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_cli_ranks_and_writes(tmp_path):
    r = subprocess.run([sys.executable, "-m", "natsynth.cli", "sensitivity", str(SPEC), "--points", "5",
                        "--out", str(tmp_path / "s")], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "camber at full bump" in r.stdout
    lines = (tmp_path / "s" / "sensitivity.csv").read_text().splitlines()
    assert lines[0].startswith("parameter,")
    assert len(lines) > 15
    df = read_csv_with_defaults(tmp_path / "s" / "sensitivity.csv", numeric=False)  # parameter, unit: text
    assert df["camber_deg_bump"].dtype.kind == "f" and len(df) == len(lines) - 1
    assert (tmp_path / "s" / "sensitivity_camber.png").stat().st_size > 1000


# -- tolerance Monte Carlo --------------------------------------------------------------------
def test_small_perturbations_follow_the_linearisation(nominal):
    """A 0.01 mm hardpoint move changes camber / toe / y11 as the IFT derivatives say (to 1e-3 of
    the change itself: the remainder is second order)."""
    from natsynth.explore.montecarlo import draw, evaluate

    model, design, pose, drive, values, ws = nominal
    names = ["1.x", "3.z", "5.y"]
    tol = {n: 1e-5 for n in names}
    deltas = draw(tol, "uniform", 3, seed=1)
    recs = evaluate(model, design, pose, drive, values, ("11", "12", "left"), names, deltas, 0)
    jj = [ws.parameters.index(n) for n in names]
    for r, d in zip(recs, deltas):
        assert r["ok"], r
        for key, nom, der in (("camber", ws.camber, ws.d_camber), ("toe", ws.toe, ws.d_toe),
                              ("y", ws.lateral, ws.d_lateral)):
            change = der[:, jj] @ d
            assert np.all(np.abs(np.array(r[key]) - nom - change) <= 1e-3 * np.abs(change).max()), key


def test_a_sample_that_does_not_assemble_is_counted(nominal):
    from natsynth.explore.montecarlo import evaluate

    model, design, pose, drive, values, ws = nominal
    recs = evaluate(model, design, pose, drive, values, ("11", "12", "left"), ["3.y"],
                    np.array([[0.0], [0.5]]), 10)  # 0.5 m: rod 3-8 cannot reach the knuckle
    assert recs[0]["ok"] and not recs[1]["ok"]
    assert recs[1]["sample"] == 11 and recs[1]["reason"]


@pytest.mark.parametrize("items, word", [
    (["9=1"], "not a fixed point"), (["1.q=1"], "axis"), (["1=-2"], "positive"), (["1=abc"], "number"),
    (["1=nan"], "positive"), ([], "at least one"),
])
def test_bad_tolerances_are_one_line(items, word):
    from natsynth.errors import CLIError
    from natsynth.explore.montecarlo import parse_tolerances

    with pytest.raises(CLIError) as e:
        parse_tolerances(load_spec(SPEC), items, None)
    assert word in str(e.value) and "\n" not in str(e.value)


def test_tolerances_per_point_and_per_coordinate(tmp_path):
    from natsynth.explore.montecarlo import parse_tolerances

    t = parse_tolerances(load_spec(SPEC), ["1=0.5", "3.z=2"], None)
    assert t == {"1.x": 0.0005, "1.y": 0.0005, "1.z": 0.0005, "3.z": 0.002}
    f = tmp_path / "tol.toml"
    f.write_text('[tolerance]\n"2" = 1.0\n')
    assert parse_tolerances(load_spec(SPEC), None, str(f)) == {"2.x": 0.001, "2.y": 0.001, "2.z": 0.001}


# -- a bundled hardpoint suspension (double wishbone, examples/suspensions) -------------------------
@pytest.fixture(scope="module")
def double_wishbone():
    from natsynth.synth.suspension.hardpoints import build_model, design_pose, load_hardpoints

    model = build_model(load_hardpoints(ROOT / "examples" / "suspensions" / "double_wishbone.toml"))
    p = Problem.from_model(model)
    design, pose = p.design_values(p.x0), design_pose(model)
    drive = Drive.from_meta(model.meta["drive"])
    w = model.meta["wheel"]
    values = drive.value(pose) + np.array([-0.08, 0.0, 0.08])
    ws = wheel_sensitivity(model, design, pose, drive, values, w["centre"], w["axis_point"], w["side"])
    return model, design, pose, drive, values, ws, w


@pytest.mark.parametrize("param", ["trackrod_inboard.y", "upper_wishbone_inboard_front.z",
                                   "lower_wishbone_inboard_rear.x", "trackrod_outboard_z"])
def test_ift_matches_central_differences_on_a_hardpoint_table(double_wishbone, param):
    """The same check on a model natsynth built itself from a hardpoint table (mm → m at the file
    boundary): chassis hardpoint coordinates and an upright (local) coordinate."""
    model, design, pose, drive, values, ws, w = double_wishbone
    j = ws.parameters.index(param)
    h = 1e-5
    fd = (_metrics(model, design, pose, drive, values, ws.q, (param, h), w["centre"], w["axis_point"])
          - _metrics(model, design, pose, drive, values, ws.q, (param, -h), w["centre"], w["axis_point"])) / (2 * h)
    ift = np.stack([ws.d_camber[:, j], ws.d_toe[:, j], ws.d_lateral[:, j]], axis=1)
    scale = np.abs(ift).max(axis=0)
    assert np.all(np.abs(fd - ift) <= 1e-6 * scale), (param, fd, ift)
