"""Every target checked or the run fails: each precision point's drive value is a sweep station and
each functional target (prescribed point, position row, angle2d row) has its own check line, for a
crank drive and for a coordinate drive. The slider-crank's stroke targets are its closed form
x = a cos θ + sqrt(b² − a² sin² θ) with a = 1, b = 3 at θ = 30°, 70°, 120°."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.analysis.kinematics import Drive
from natsynth.synth.synthesis import load_spec

from natsynth.cli import main
from natsynth.pipeline import with_precision_points

SPECS = Path(__file__).parent / "specs"


def _run(spec: Path, out: Path, *extra: str) -> tuple[int, dict]:
    code = main(["run", str(spec), "--out", str(out), *extra])
    return code, json.loads((out / "validation.json").read_text())


def _target_lines(report: dict, pp: str) -> list[dict]:
    return [c for c in report["checks"] if c["group"] == "targets" and c["name"].startswith(f"P{pp}:")]


def test_stroke_targets_are_the_closed_form():
    m = load_spec(SPECS / "slider_crank.toml")
    stroke = next(c for c in m.constraints if c.label == "stroke").fields["target"]
    for pp, deg in (("1", 30.0), ("2", 70.0), ("3", 120.0)):
        th = math.radians(deg)
        assert stroke[pp][0] == pytest.approx(math.cos(th) + math.sqrt(9.0 - math.sin(th) ** 2), abs=1e-12)


@pytest.mark.parametrize("spec", ["slider_crank.toml", "slider_driven.toml"])
def test_every_precision_point_has_its_own_target_lines(spec, tmp_path):
    code, rep = _run(SPECS / spec, tmp_path / "out")
    assert code == 0 and rep["ok"]
    for pp in ("1", "2", "3"):
        lines = _target_lines(rep, pp)
        names = " | ".join(c["name"] for c in lines)
        assert any("stroke: 2.x" in c["name"] for c in lines), names
        assert all(c["requirement"] and c["ok"] for c in lines), names


def test_a_changed_design_fails_the_target_lines(tmp_path):
    out = tmp_path / "out"
    code, rep = _run(SPECS / "slider_driven.toml", out, "--perturb", "LA=0.01")
    assert code == 1 and not rep["ok"]
    failed = [c["name"] for c in rep["checks"] if not c["ok"]]
    assert any("crank_angle" in n for n in failed), failed
    # result.json stays the synthesised design; the what-if is recorded beside it
    res = json.loads((out / "result.json").read_text())
    pert = json.loads((out / "result.perturbed.json").read_text())
    assert res["design"]["LA"] == pytest.approx(1.0, abs=1e-9)
    assert pert["design"]["LA"] == pytest.approx(1.01, abs=1e-9) and pert["perturbation"] == {"LA": 0.01}
    assert pert["outcome"] == "perturbed"


def test_precision_point_drive_values_become_stations():
    m = load_spec(SPECS / "slider_driven.toml")
    drive = Drive.from_meta(m.meta["drive"])

    class R:  # the coordinates a result carries
        coordinates = {pp: {"2": [x, 0.0]} for pp, x in (("1", 3.1234567), ("2", 2.5), ("3", 9.0))}

    vals = with_precision_points(np.linspace(2.1, 3.95, 11), m, drive, R)
    assert np.all(np.diff(vals) > 0)
    assert np.any(vals == 3.1234567) and np.any(vals == 2.5)
    assert not np.any(vals == 9.0)  # outside the range: left to the precision-point check to fail
