"""Hardpoint files: reading, models that assemble, malformed files (one line, exit 2), the CLI."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import read_csv_with_defaults
from natsynth.synth.core.errors import SpecError
from natsynth.synth.core.problem import Problem
from natsynth.synth.suspension.hardpoints import (
    build_model,
    hardpoints_from_dict,
    load_hardpoints,
    tyre_radius_from_size,
)

from natsynth.cli import main

EX = Path(__file__).resolve().parent.parent / "examples" / "suspensions"
ARCHS = ["double_wishbone", "macpherson", "multilink"]


def doc(arch: str) -> dict:
    with open(EX / f"{arch}.toml", "rb") as f:
        return tomllib.load(f)


def test_tyre_size_gives_the_fixture_radius():
    # the fixtures' nominal radii (suspension-explorer-core): 313.6 and 315.95 mm
    assert tyre_radius_from_size("270/55 R13") == pytest.approx(313.6)
    assert tyre_radius_from_size("205/55 R16") == pytest.approx(315.95)


@pytest.mark.parametrize("arch", ARCHS)
def test_bundled_sets_assemble_in_metres(arch):
    h = load_hardpoints(EX / f"{arch}.toml")
    assert h.points["wheel_centre"][1] > 0.8          # mm converted to m at the boundary
    p = Problem.from_model(build_model(h))
    assert np.abs(p.residual(p.x0)).max() < 1e-12


def test_units_m_equal_units_mm():
    d = doc("double_wishbone")
    dm = json.loads(json.dumps(d))
    dm["units"] = "m"
    dm["hardpoints"] = {k: [x / 1000 for x in v] for k, v in d["hardpoints"].items()}
    dm["spin_axis"] = {k: [x / 1000 for x in v] for k, v in d["spin_axis"].items()}
    a, b = hardpoints_from_dict(d), hardpoints_from_dict(dm)
    for k in a.points:
        np.testing.assert_allclose(a.points[k], b.points[k], atol=1e-15)


def test_mirror_flips_y():
    d = doc("multilink")
    d["mirror"] = True
    h = hardpoints_from_dict(d)
    assert h.side == "right" and h.points["wheel_centre"][1] == pytest.approx(-0.875)


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["hardpoints"].pop("upper_wishbone_outboard"), "hardpoints.upper_wishbone_outboard"),
    (lambda d: d.__setitem__("architecture", "twist_beam"), "architecture"),
    (lambda d: d.__setitem__("units", "inch"), "units"),
    (lambda d: d.pop("tyre"), "tyre"),
    (lambda d: d["tyre"].__setitem__("size", "wide"), "tyre.size"),
    (lambda d: d["hardpoints"].__setitem__("trackrod_inboard", [1, 2]), "hardpoints.trackrod_inboard"),
])
def test_malformed_documents_name_the_field(edit, field):
    d = doc("double_wishbone")
    edit(d)
    with pytest.raises(SpecError) as e:
        hardpoints_from_dict(d)
    assert e.value.field == field


def _cli(tmp_path, capsys, text: str, *extra: str) -> tuple[int, str]:
    f = tmp_path / "hp.toml"
    f.write_text(text)
    rc = main(["analyze", str(f), "--travel", "-80", "80", "--steps", "5", "--out", str(tmp_path / "out"), *extra])
    err = capsys.readouterr().err.strip()
    return rc, err


def test_cli_missing_point_one_line(tmp_path, capsys):
    text = (EX / "double_wishbone.toml").read_text()
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("lower_wishbone_outboard"))
    rc, err = _cli(tmp_path, capsys, text)
    assert rc == 2 and len(err.splitlines()) == 1 and "hardpoints.lower_wishbone_outboard: missing" in err
    assert "hp.toml" in err and "Traceback" not in err


def test_cli_renamed_point_is_unknown_with_the_missing_name(tmp_path, capsys):
    # a name not close to any (difflib finds none) but one name missing: that one is suggested
    text = (EX / "double_wishbone.toml").read_text().replace("lower_wishbone_outboard", "lower_ball_joint")
    rc, err = _cli(tmp_path, capsys, text)
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
    assert "hp.toml: hardpoints.lower_ball_joint: unknown hardpoint name 'lower_ball_joint': did you mean " \
           "'lower_wishbone_outboard'?" in err


def test_cli_unknown_architecture(tmp_path, capsys):
    text = (EX / "multilink.toml").read_text().replace('"multilink"', '"de_dion"', 1)
    rc, err = _cli(tmp_path, capsys, text)
    assert rc == 2 and len(err.splitlines()) == 1 and "architecture" in err


def test_top_mount_off_the_kingpin_line_is_an_offset_strut(tmp_path):
    # the MacPherson top mount moved 20 mm off the line lower ball joint -> clamp: refused before
    # offset struts, now a strut axis strut_bottom -> strut_top that misses the ball joint; the
    # design pose satisfies every constraint (the strut is on its own axis by construction)
    f = tmp_path / "hp.toml"
    f.write_text((EX / "macpherson.toml").read_text().replace("[-40, 700, 850]", "[-40, 720, 850]"))
    h = load_hardpoints(f)
    assert h.strut_axis[0] == "strut_axis_foot"
    p = Problem.from_model(build_model(h))
    assert float(np.abs(p.residual(p.x0)).max()) < 1e-15   # m²: rounding of the design offsets


def test_cli_travel_that_folds_a_link(tmp_path, capsys):
    f = tmp_path / "hp.toml"
    f.write_text((EX / "double_wishbone.toml").read_text())
    # this double wishbone folds (a limit position) near -270 mm of rebound
    rc = main(["analyze", str(f), "--travel", "-300", "250", "--steps", "3", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "cannot reach travel -300 mm" in err and "limit position" in err
    assert not (tmp_path / "o").exists()


def test_cli_analyze_double_wishbone_agrees_with_mujoco(tmp_path, capsys):
    out = tmp_path / "dw"
    rc = main(["analyze", str(EX / "double_wishbone.toml"), "--travel", "-80", "80", "--steps", "5",
               "--rack", "-20", "20", "--out", str(out)])
    assert rc == 0, capsys.readouterr()
    for f in ("curves_solver.csv", "curves_mujoco.csv", "model.xml", "curves.png", "agreement.json",
              "steer_solver.csv", "steer_mujoco.csv"):
        assert (out / f).is_file()
    head = (out / "curves_solver.csv").read_text().splitlines()[0].split(",")
    for f in ("curves_solver.csv", "curves_mujoco.csv"):
        assert len(read_csv_with_defaults(out / f)) == 5
    assert head[:4] == ["travel_mm", "camber_deg", "camber_yz_deg", "toe_deg"]
    rep = json.loads((out / "agreement.json").read_text())
    assert rep["agree"] and max(rep["agreement_compared"].values()) <= 1e-6
    assert max(rep["steer_agreement_max_abs"].values()) <= 1e-6
    # the example's mounts (docs/hardpoints.md): solver and MuJoCo columns for each, compared above
    mj_head = (out / "curves_mujoco.csv").read_text().splitlines()[0].split(",")
    for c in ("damper_length_mm", "motion_ratio", "spring_length_mm", "spring_motion_ratio", "arb_link_length_mm",
              "arb_link_motion_ratio", "fvsa_length_mm", "fvsa_angle_deg", "svsa_length_mm", "svsa_angle_deg"):
        assert c in head and c in mj_head and c in rep["agreement_compared"], c


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_cli_analyze_macpherson_agrees_with_mujoco(tmp_path, capsys):
    """The strut exports (mjcf_export.strut): the MacPherson's MuJoCo half runs and agrees on every column."""
    out = tmp_path / "mp"
    rc = main(["analyze", str(EX / "macpherson.toml"), "--travel", "-80", "80", "--steps", "5", "--out", str(out)])
    assert rc == 0, capsys.readouterr()
    rep = json.loads((out / "agreement.json").read_text())
    assert rep["mujoco"] == "ran" and rep["agree"] and not rep["mujoco_problems"]
    assert {"damper_length_mm", "spring_length_mm", "spring_motion_ratio"} <= set(rep["agreement_compared"])
    assert max(rep["agreement_compared"].values()) <= 1e-6
    assert 'joint name="strut@strut_top:slide"' in (out / "model.xml").read_text()


@pytest.mark.parametrize("arch", ARCHS)
def test_written_hardpoint_file_reads_back(tmp_path, arch):
    from natsynth.synth.suspension.hardpoints import to_toml

    h = load_hardpoints(EX / f"{arch}.toml")
    f = tmp_path / "w.toml"
    f.write_text(to_toml(h.moved({"trackrod_inboard": np.array([0.001, 0.0, 0.0])}), "moved 1 mm"))
    g = load_hardpoints(f)
    assert g.architecture == h.architecture and g.tyre_radius == pytest.approx(h.tyre_radius)
    for k, p in h.points.items():
        np.testing.assert_allclose(g.points[k], p + (k == "trackrod_inboard") * np.array([0.001, 0, 0]), atol=1e-12)


def test_tune_task_reads_the_bump_steer_example():
    from natsynth.synth.suspension.tuning import load_task, residuals

    t = load_task(EX / "double_wishbone_bump_steer.toml")
    assert [(p, i) for p, i, _ in t.variables] == [("trackrod_inboard", i) for i in range(3)] + [
        ("trackrod_outboard", i) for i in range(3)]
    r = residuals(t, np.zeros(6))
    # the baseline's bump steer: toe -1.871 deg at -80 mm (17 stations; the 6 move rows are zero)
    assert r[0] == pytest.approx(-1.871, abs=1e-3) and np.all(r[17:] == 0)


def test_tune_through_the_motion_strategy_meets_bump_steer():
    """The bump-steer task as a natural-coordinate synthesis (synth.solvers.front, method 'motion'): the moved
    hardpoints, rebuilt and swept continuously by the trf route's own code, hold toe 0 at the target's
    stations (three stations, six moves: met exactly; the baseline has -1.87 deg at -80 mm), and the
    design position rows put the rods where the moved points say."""
    from natsynth.synth.suspension.tuning import _angle_curve, load_task, solve_motion

    t = load_task(EX / "double_wishbone_bump_steer.toml")
    t.targets[0]["travel"] = np.linspace(-0.08, 0.08, 3)  # fewer stations: a fast test
    r = solve_motion(t)
    assert r["method"] == "motion" and r["pin_residual_mm"] < 1e-3
    toe = _angle_curve(r["hardpoints"], t.targets[0]["travel"], "toe_deg")
    assert np.max(np.abs(toe)) < 1e-3
    assert np.max(np.abs(_angle_curve(t.base, t.targets[0]["travel"], "toe_deg"))) > 1.0


def test_tune_motion_refuses_a_gradient_target_in_one_line(tmp_path, capsys):
    """The motion route writes toe / camber rows; a camber-gain target goes by the scipy route."""
    rc = main(["tune", str(EX / "macpherson_camber_gain.toml"), "--method", "motion", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "camber_gain_deg_per_m" in err


def test_tune_through_the_motion_strategy_meets_macpherson_bump_steer():
    """The MacPherson's strut is a two-row point-on-line, so its pose equations are square and the
    motion strategy takes it: three stations, six moves, toe 0 met on the rebuilt hardpoints."""
    from natsynth.synth.suspension.tuning import _angle_curve, load_task, motion_refusal, solve_motion

    t = load_task(EX / "macpherson_bump_steer.toml")
    assert motion_refusal(t) is None
    t.targets[0]["travel"] = np.linspace(-0.08, 0.08, 3)
    r = solve_motion(t)
    assert r["method"] == "motion" and r["pin_residual_mm"] < 1e-3
    toe = _angle_curve(r["hardpoints"], t.targets[0]["travel"], "toe_deg")
    assert np.max(np.abs(toe)) < 1e-3
    assert np.max(np.abs(_angle_curve(t.base, t.targets[0]["travel"], "toe_deg"))) > 0.5


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_tune_judges_every_target_on_mujoco(tmp_path, capsys):
    """A task of two targets: toe (met) and an unreachable camber value (the track-rod points do not
    move camber): each target gets its own line on MuJoCo's sweep over its own travel, and the
    unmet second one makes the run FAIL (exit 1); tune.json lists both."""
    base = (EX / "double_wishbone_bump_steer.toml").read_text()
    base = base.replace('hardpoints = "double_wishbone.toml"', f'hardpoints = "{EX / "double_wishbone.toml"}"')
    base = base.replace("steps = 17", "steps = 9")
    task = tmp_path / "two_targets.toml"
    task.write_text(base + '\n[[target]]\nmetric = "camber_deg"\ntravel_mm = [-20.0, 20.0]\nsteps = 3\n'
                    'value = -10.0\ntolerance = 0.01\nweight = 1e-3\n')
    rc = main(["tune", str(task), "--steps", "9", "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert rc == 1 and "RESULT: FAIL" in out
    lines = [ln for ln in out.splitlines() if ln.startswith("MuJoCo sweep, target[")]
    assert len(lines) == 2 and lines[0].endswith(": MET") and lines[1].endswith(": NOT MET")
    assert "-20..20 mm" in lines[1]
    rep = json.loads((tmp_path / "o" / "tune.json").read_text())
    assert [t["met"] for t in rep["targets"]] == [True, False]
    assert rep["targets"][1]["stations"] == 3 and not rep["target_met_on_mujoco"]
    # report.html: the FAIL first, one row per target (the camber one failed), the figures embedded
    page = (tmp_path / "o" / "report.html").read_text()
    assert 'class="verdict fail"' in page and page.count('<tr class="bad">') == 1
    assert "target[1]: camber_deg = -10 over -20..20 mm" in page
    assert page.count("data:image/png;base64,") == 2      # tune.png and the analysis' curves.png
    assert (tmp_path / "o" / "tune.png").stat().st_size > 10_000


def _bump_steer_task(tmp_path, target: str, name: str):
    """The bundled bump-steer task with its toe target's travel and station count replaced."""
    base = (EX / "double_wishbone_bump_steer.toml").read_text()
    base = base.replace('hardpoints = "double_wishbone.toml"', f'hardpoints = "{EX / "double_wishbone.toml"}"')
    assert "travel_mm = [-80.0, 80.0]\nsteps = 17" in base
    task = tmp_path / name
    task.write_text(base.replace("travel_mm = [-80.0, 80.0]\nsteps = 17", target))
    return task


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_tune_target_on_one_side_of_the_design_position(tmp_path, capsys):
    """A toe target over 10..60 mm only (and one written high to low): MuJoCo's analysis still sweeps
    through the design position, one station spacing below it, and judges the target on its own
    stations. Before, tune asked `analyze` for --travel 10 60 and stopped on "--travel: expected
    LO < 0 < HI", an option the user never gave."""
    for travel, stations in (("[10.0, 60.0]", 6), ("[60.0, 10.0]", 6)):
        task = _bump_steer_task(tmp_path, f"travel_mm = {travel}\nsteps = 6", "one_side.toml")
        out_dir = tmp_path / f"o{travel[1:3]}"
        rc = main(["tune", str(task), "--steps", "9", "--out", str(out_dir)])
        out = capsys.readouterr().out
        assert rc == 0 and "RESULT: PASS" in out, out
        rep = json.loads((out_dir / "tune.json").read_text())
        assert rep["targets"][0]["travel_mm"] == [10.0, 60.0]
        assert rep["targets"][0]["stations"] == stations and rep["targets"][0]["met"]


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_tune_target_between_stations_is_not_checked_and_fails(tmp_path, capsys):
    """A point target at 33 mm beside a ±80 mm one: with 9 analysis stations (every 20 mm) none lies at
    33 mm, so that target is not checked, says so, and the run FAILs (before: a traceback from the
    maximum of no stations)."""
    task = _bump_steer_task(tmp_path, "travel_mm = [-80.0, 80.0]\nsteps = 9", "point.toml")
    task.write_text(task.read_text() + '\n[[target]]\nmetric = "toe_deg"\ntravel_mm = [33.0, 33.0]\nsteps = 1\n'
                    'value = 0.0\ntolerance = 0.02\n')
    rc = main(["tune", str(task), "--steps", "9", "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert rc == 1 and "RESULT: FAIL" in out
    assert "target[1] (0 stations, 33..33 mm): NOT CHECKED" in out
    rep = json.loads((tmp_path / "o" / "tune.json").read_text())
    assert rep["targets"][1] == {**rep["targets"][1], "stations": 0, "max_abs_error": None, "met": False}
    assert not rep["target_met_on_mujoco"]
