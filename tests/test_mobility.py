"""Mobility with the drive held: a missing constraint is named before any sweep."""

import glob
from pathlib import Path

import pytest
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.analysis.mobility import mobility
from natsynth.synth.core.problem import Problem
from natsynth.synth.synthesis import load_spec, synthesize

from natsynth.cli import main

EX = Path(__file__).resolve().parent.parent / "examples"
GUIDANCE = (EX / "fourbar_guidance.toml").read_text()


def _forget(tmp_path, *labels):
    """The guidance spec without the constraints ``labels`` (and their design variables)."""
    text = GUIDANCE
    for label in labels:
        block = next(b for b in text.split("[[constraint]]") if f'label = "{label}"' in b)
        var = block.split('length = "')[1].split('"')[0]
        text = text.replace("[[constraint]]" + block, "").replace(f"{var} = {{ value", f"# {var} = {{ value")
        text = "\n".join(ln for ln in text.splitlines() if not ln.startswith(f"# {var} = "))
    p = tmp_path / "g.toml"
    p.write_text(text + "\n")
    return p


def _mobility_of(spec):
    m = load_spec(spec)
    r = synthesize(m)
    an = Analysis(m, r.design, r.coordinates["1"], Drive.from_meta(m.meta["drive"]))
    return mobility(an, [r.coordinates[p] for p in m.precision_points])


def test_forgotten_coupler_distance_leaves_one_free_point(tmp_path):
    mob = _mobility_of(_forget(tmp_path, "coupler_CD"))
    assert mob.dof == 1 and mob.free_points == [["D"]]
    assert mob.message == ("with the drive held the mechanism still has 1 degree of freedom: point D moves "
                           "freely — add a constraint between D and 1 or D and C")


def test_two_forgotten_distances_leave_two_degrees_of_freedom(tmp_path):
    mob = _mobility_of(_forget(tmp_path, "coupler_CD", "coupler_2D"))
    assert mob.dof == 2 and all(f == ["D"] for f in mob.free_points)
    assert "still has 2 degrees of freedom: point D moves freely" in mob.message


def test_complete_guidance_is_rigid_with_the_drive_held():
    assert _mobility_of(EX / "fourbar_guidance.toml").dof == 0


def test_run_stops_before_any_sweep_with_one_line(tmp_path, capsys):
    spec = _forget(tmp_path, "coupler_CD")
    out = tmp_path / "o"
    assert main(["run", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].endswith(f"{spec}: constraint: with the drive held the mechanism still has 1 degree of "
                           "freedom: point D moves freely — add a constraint between D and 1 or D and C")
    assert not (out / "validation.json").exists() and not (out / "model.xml").exists()


@pytest.mark.parametrize("spec", sorted(glob.glob(str(EX / "*.toml"))), ids=lambda s: Path(s).stem)
def test_every_example_is_rigid_with_its_drive_held(spec):
    """At the spec's own starting design and poses (no synthesis needed: the rank of the
    Jacobian is generic), the drive alone moves every example."""
    m = load_spec(spec)
    p = Problem.from_model(m)
    coords = p.coordinates(p.x0)
    an = Analysis(m, p.design_values(p.x0), coords[m.precision_points[0]], Drive.from_meta(m.meta["drive"]))
    mob = mobility(an)
    assert mob.dof == 0, mob.message
