"""The synthesize → export → MuJoCo → compare job, end to end, on the paper's planar examples."""

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from natsynth.cli import main

EX = Path(__file__).resolve().parent.parent / "examples"


def _run(spec, out, *extra):
    return main(["run", str(EX / spec), "--out", str(out), "--steps", "121", *extra])


def _checks(out):
    return {c["name"]: c for c in json.loads((out / "validation.json").read_text())["checks"]}


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_wiper_runs_green_and_swings_as_specified(tmp_path, capsys):
    out = tmp_path / "w2"
    assert _run("wiper_linkage2.toml", out) == 0
    v = json.loads((out / "validation.json").read_text())
    assert v["ok"]
    # output angles measured by MuJoCo over a full crank turn: 100° (50/50) and 80° (20/60)
    assert v["swing"]["rocker_B"]["swing_deg"] == pytest.approx(100.0, abs=1e-6)
    assert v["swing"]["rocker_C"]["swing_deg"] == pytest.approx(80.0, abs=1e-6)
    assert v["swing"]["rocker_B"]["max_deg"] == pytest.approx(-40.0, abs=1e-6)
    assert v["swing"]["rocker_C"]["min_deg"] == pytest.approx(-150.0, abs=1e-6)
    checks = _checks(out)
    for name in ("rocker_B angle, solver vs MuJoCo", "rocker_C angle, solver vs MuJoCo"):
        assert checks[name]["value"] < 1e-6
    for f in ("result.json", "model.xml", "validation.json", "curves_mujoco.csv", "output_angles.png"):
        assert (out / f).stat().st_size > 0
    assert "RESULT: PASS" in capsys.readouterr().out


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_fourbar_branch_defect_reported_by_mujoco_and_solver(tmp_path, capsys):
    out = tmp_path / "fb"
    assert _run("fourbar_path.toml", out) == 1  # the defect is a failed requirement
    v = json.loads((out / "validation.json").read_text())
    mj, sv = v["branches_mujoco"], v["branches_solver"]
    assert mj["sequence"] == ["1", "2", "3", "4", "5"]
    assert [p["branch"] for p in mj["precision_points"]] == [0, 0, 0, 0, 1]
    assert [p["branch"] for p in sv["precision_points"]] == [0, 0, 0, 0, 1]
    np.testing.assert_allclose(mj["limit_positions_deg"], [lm["drive_deg"] for lm in sv["limit_positions"]],
                               atol=1e-6)
    for p in mj["precision_points"]:  # MuJoCo driven on the branch puts the coupler point there
        assert p["reached"] and p["distance_rel"] < 1e-6
        assert p["drive_deg"] == pytest.approx(p["solver_drive_deg"], abs=1e-6)
    text = capsys.readouterr().out
    assert "branch defect; P4→P5 passes limit position(s) at 72.2107" in text


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_perturbed_design_fails_naming_the_target(tmp_path, capsys):
    out = tmp_path / "w1"
    assert _run("wiper_linkage1.toml", out, "--perturb", "L2B=0.05") == 1
    text = capsys.readouterr().out
    assert "failed: targets: P1: rocker_angle: angle B→2 = -40 deg at input 0.0000 deg (MuJoCo -40.719961)" in text
    assert "RESULT: FAIL" in text


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_a_what_if_on_the_motion_strategy_judges_the_changed_design(tmp_path):
    """--perturb after a motion-strategy synthesis: the motion check's line and figures are the
    changed design's (they were the synthesised design's: an ok line in a run of another design)."""
    from natsynth.synth.synthesis import load_spec

    out = tmp_path / "what_if"
    assert main(["run", str(EX / "five_link_motion.toml"), "--out", str(out), "--perturb", "L1_6=0.01"]) == 1
    line = _checks(out)["motion check: the continuous sweep from equilibrium passes through every precision "
                        "pose and meets the targets"]
    assert not line["ok"] and "the reference pose is" in line["detail"]
    v = json.loads((out / "validation.json").read_text())
    mc = v["motion_check_solver"]
    synthesised = json.loads((out / "result.json").read_text())["design"]["L1_6"]   # m, as the spec
    loaded = load_spec(str(EX / "five_link_motion.toml")).design["L1_6"].value      # the rod as loaded
    assert mc["rod_length_ratio"]["rod_1_6"] == pytest.approx((synthesised + 0.01) / loaded, rel=1e-12)
    # the solver's sweep of the changed design and MuJoCo's agree on its camber (worst at +100 mm
    # here; the motion check's 5 mm stations and MuJoCo's 201 share both ends of the travel)
    assert mc["worst_camber_error_deg"] == pytest.approx(max(map(abs, v["wheel_mujoco"]["camber_deg"])), abs=1e-6)
    # its curves are named as the what-if's, never as the synthesised design's
    assert (out / "golden_perturbed.csv").is_file() and not (out / "golden_synthesised.csv").exists()
    note = ET.parse(out / "model.xml").getroot().find(".//custom/text[@name='natsynth:design_note']")
    assert note.get("data") == "not the synthesised design (result.json): --perturb L1_6=+0.01 after synthesis"
    html = (out / "report.html").read_text()       # the design table: the checked one beside result.json's
    assert f'<td>L1_6</td><td class="num">{synthesised + 0.01:.6g}</td><td class="num">{synthesised:.6g}</td>' in html


def test_failed_synthesis_keeps_an_existing_result(tmp_path):
    out = tmp_path / "x"
    out.mkdir()
    (out / "result.json").write_text("{\"keep\": true}")
    spec = tmp_path / "s.toml"
    spec.write_text((EX / "fourbar_path.toml").read_text().replace("line_search_points = 10",
                                                                 "line_search_points = 10\nmax_iter = 2"))
    assert main(["run", str(spec), "--out", str(out)]) == 1
    assert json.loads((out / "result.json").read_text()) == {"keep": True}
    assert json.loads((out / "result.failed.json").read_text())["solved"] is False


def test_export_validate_regress_commands(tmp_path, capsys):
    res = tmp_path / "r.json"
    assert main(["synthesize", str(EX / "wiper_linkage1.toml"), "-o", str(res)]) == 0
    xml = tmp_path / "m.xml"
    assert main(["export", str(res), "-o", str(xml)]) == 0
    csv_ = tmp_path / "c.csv"
    assert main(["validate", str(xml), "-o", str(tmp_path / "v.json"), "--csv", str(csv_)]) == 0
    assert json.loads((tmp_path / "v.json").read_text())["ok"] is True
    assert main(["regress", str(xml), str(csv_)]) == 0
    capsys.readouterr()
    assert main(["validate", str(tmp_path / "missing.xml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.xml: file not found" in err[0]


def test_a_failed_regression_says_what_failed(tmp_path, capsys):
    """regress's last line names a column it could not compare apart from the ones over tolerance
    (it counted both as "over tolerance")."""
    res, xml, csv_ = tmp_path / "r.json", tmp_path / "m.xml", tmp_path / "c.csv"
    assert main(["synthesize", str(EX / "wiper_linkage1.toml"), "-o", str(res)]) == 0
    assert main(["export", str(res), "-o", str(xml)]) == 0
    assert main(["validate", str(xml), "--csv", str(csv_)]) == 0
    head, *rows = csv_.read_text().splitlines()
    names = head.split(",")
    renamed = [n.replace("_deg", "_rad", 1) if i == 1 else n for i, n in enumerate(names)]
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([",".join(renamed), *rows]) + "\n")
    capsys.readouterr()
    assert main(["regress", str(xml), str(bad)]) == 1
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last == f"natsynth: {bad}: regression FAILED: {renamed[1]} not measured", last


def test_a_run_that_crashes_half_way_leaves_the_previous_outputs(tmp_path, monkeypatch):
    import natsynth.pipeline as pl

    out = tmp_path / "w1"
    assert _run("wiper_linkage1.toml", out) == 0
    before = {f.name: f.read_bytes() for f in out.iterdir()}

    def boom(*a, **k):
        raise RuntimeError("interrupted while plotting")

    monkeypatch.setattr(pl, "_plots", boom)
    assert _run("wiper_linkage1.toml", out, "--perturb", "L2B=0.05") == 3  # an internal error: one line, exit 3
    after = {f.name: f.read_bytes() for f in out.iterdir()}
    assert after == before  # nothing replaced, no staging folder left behind


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_paper_suspension_formulation_low_objective_but_mujoco_misses_the_targets(tmp_path, capsys):
    """The paper's trap: ΦᵀΦ → 1e-28, yet the top precision pose is a mirror image that the real
    motion never reaches; MuJoCo's continuous sweep measures the miss and the run fails."""
    out = tmp_path / "paper"
    assert main(["run", str(EX / "five_link_paper.toml"), "--out", str(out)]) == 1
    res = json.loads((out / "result.json").read_text())
    assert res["solved"] and res["objective"]["final"] < 1e-20
    checks = _checks(out)
    assert not checks["P3: MuJoCo sweep passes through the precision pose (max |Δ| / size)"]["ok"]
    camber = next(c for n, c in checks.items() if n.startswith("camber_deg at +100 mm"))
    assert not camber["ok"] and camber["value"] > 4.0  # −4.70° instead of 0
    assert "RESULT: FAIL" in capsys.readouterr().out


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_motion_valid_suspension_runs_green(tmp_path):
    out = tmp_path / "motion"
    assert main(["run", str(EX / "five_link_motion.toml"), "--out", str(out)]) == 0
    # one front for every command: synthesize gives the design run verified, to 1e-12
    assert main(["synthesize", str(EX / "five_link_motion.toml"), "-o", str(tmp_path / "r.json")]) == 0
    alone = json.loads((tmp_path / "r.json").read_text())
    in_run = json.loads((out / "result.json").read_text())
    assert alone["strategy"]["method"] == in_run["strategy"]["method"] == "motion"
    assert alone["design"].keys() == in_run["design"].keys()
    for k, v in alone["design"].items():
        assert abs(v - in_run["design"][k]) <= 1e-12 * max(1.0, abs(v)), k
    checks = _checks(out)
    for name, c in checks.items():
        assert c["ok"], name
    # the equilibrium pose's drive is zero to rounding: its lines read 0 in metres, the record keeps it
    pose = "MuJoCo sweep passes through the precision pose (max |Δ| / size)"
    assert [checks[f"P{k}: {pose}"]["detail"] for k in (1, 2, 3)] == ["drive -0.1 m", "drive 0 m", "drive 0.1 m"]
    (p2,) = [r for r in json.loads((out / "validation.json").read_text())["precision_points_mujoco"]
             if r["precision_point"] == "2"]
    assert abs(p2["drive"]) < 1e-12
    wm = json.loads((out / "validation.json").read_text())["wheel_mujoco"]
    assert abs(wm["camber_deg"][0]) < 0.05 and abs(wm["camber_deg"][-1]) < 0.05
    assert abs(wm["lateral_mm"][0] + 10) < 0.5 and abs(wm["lateral_mm"][-1] + 10) < 0.5
    for f in ("golden_original.csv", "golden_synthesised.csv", "model_original.xml", "suspension_curves.png"):
        assert (out / f).stat().st_size > 0
