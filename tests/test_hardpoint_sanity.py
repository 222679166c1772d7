"""Hardpoint tables as an engineer mistypes them (issue 22): each mistake one line naming the
points, exit 2 before any analysis, or a WARNING on stderr for what is legal but unusual; near
lock-up a reachable travel is analysed with one-sided differences at its end."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.suspension.hardpoints import load_hardpoints
from natsynth.synth.suspension.metrics import TravelNotReached, reachable_curves, solver_curves

from natsynth.cli import main

EX = Path(__file__).resolve().parent.parent / "examples" / "suspensions"
DW = (EX / "double_wishbone.toml").read_text()


def _analyze(tmp_path, capsys, text: str, travel=("-50", "50"), name="hp.toml", steps=5) -> tuple[int, str, str]:
    f = tmp_path / name
    f.write_text(text)
    rc = main(["analyze", str(f), "--travel", *travel, "--steps", str(steps), "--out", str(tmp_path / "out")])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err.strip()


def _one_line_exit_2(rc: int, err: str, *words: str) -> None:
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err and "hp.toml" in err, err
    for w in words:
        assert w in err, err


def _swap_upper_lower(text: str) -> str:
    swapped = text.replace("lower_wishbone", "TMP").replace("upper_wishbone", "lower_wishbone")
    return swapped.replace("TMP", "upper_wishbone")


def _scaled(text: str, factor: float) -> str:
    """Every [x, y, z] of the table multiplied by ``factor`` (a table converted to another unit)."""
    def conv(m: re.Match) -> str:
        return "[" + ", ".join(repr(float(x) * factor) for x in m.group(1).split(",")) + "]"
    return re.sub(r"\[([-0-9., ]+)\]", conv, text)


def test_upper_and_lower_points_swapped(tmp_path, capsys):
    # today's code analysed it: caster -178 deg, KPI -173 deg, exit 0, no warning
    rc, _, err = _analyze(tmp_path, capsys, _swap_upper_lower(DW))
    _one_line_exit_2(rc, err, "upper_wishbone_outboard", "not above", "swapped")
    assert not (tmp_path / "out").exists()


def test_coincident_inboard_pivots_of_one_arm(tmp_path, capsys):
    # today: exit 1 "DIFFER" with two curve sets written and no diagnosis
    text = DW.replace("upper_wishbone_inboard_rear  = [-275, 350, 500]",
                      "upper_wishbone_inboard_rear  = [225, 350, 500]")
    rc, _, err = _analyze(tmp_path, capsys, text)
    _one_line_exit_2(rc, err, "upper_wishbone_inboard_front", "upper_wishbone_inboard_rear", "no pivot axis")
    assert not (tmp_path / "out").exists()


def test_arm_axis_through_its_ball_joint_fails_the_mobility_check(tmp_path, capsys):
    # the pivots are distinct but the rear one lies on the line front pivot -> ball joint: the arm
    # is a single line, the ball joint circles it, the upright is free with the travel held
    o, fr = np.array([-25.0, 750, 500]), np.array([225.0, 350, 500])
    rear = o + 1.6 * (fr - o)
    text = DW.replace("upper_wishbone_inboard_rear  = [-275, 350, 500]",
                      "upper_wishbone_inboard_rear  = [" + ", ".join(repr(float(v)) for v in rear) + "]")
    rc, _, err = _analyze(tmp_path, capsys, text)
    _one_line_exit_2(rc, err, "hardpoints:", "1 degree of freedom")


def test_a_point_typed_twice(tmp_path, capsys):
    text = DW.replace("trackrod_outboard            = [150, 800, 275]", "trackrod_outboard            = [0, 900, 200]")
    rc, _, err = _analyze(tmp_path, capsys, text)
    _one_line_exit_2(rc, err, "lower_wishbone_outboard", "trackrod_outboard", "same place")


def test_table_in_metres_declared_mm(tmp_path, capsys):
    # today: "cannot reach -10 mm ... limit position" with no hint about units
    rc, _, err = _analyze(tmp_path, capsys, _scaled(DW, 1e-3))
    _one_line_exit_2(rc, err, "units", "metres", 'units = "m"')


def test_table_in_mm_declared_metres(tmp_path, capsys):
    rc, _, err = _analyze(tmp_path, capsys, DW.replace('units = "mm"', 'units = "m"'))
    _one_line_exit_2(rc, err, "units", "in mm")


def test_the_same_table_in_metres_declared_metres_is_accepted(tmp_path):
    h_mm = load_hardpoints(EX / "double_wishbone.toml")
    h_m = load_hardpoints(_write(tmp_path, _scaled(DW, 1e-3).replace('units = "mm"', 'units = "m"')))
    assert h_m.warnings == []
    for n, p in h_mm.points.items():
        assert np.allclose(h_m.points[n], p, rtol=0, atol=1e-15)


def test_damper_off_its_link_is_exit_2(tmp_path, capsys):
    # today: exit 3 "internal error: ValueError"
    text = (EX / "multilink.toml").read_text().replace("strut_bottom              = [-4.7, 754.45, 200.85]",
                                                       "strut_bottom              = [-4.7, 754.45, 230.85]")
    rc, _, err = _analyze(tmp_path, capsys, text)
    _one_line_exit_2(rc, err, "damper.bottom", "strut_bottom", "lower_rear_link", "30 mm")


def test_crossed_arms_warn_and_run(tmp_path, capsys):
    text = DW.replace("upper_wishbone_inboard_front = [225, 350, 500]",
                      "upper_wishbone_inboard_front = [225, 500, 150]")
    text = text.replace("upper_wishbone_inboard_rear  = [-275, 350, 500]",
                        "upper_wishbone_inboard_rear  = [-275, 500, 150]")
    h = load_hardpoints(_write(tmp_path, text))
    assert len(h.warnings) == 1 and "cross in the front view" in h.warnings[0]


def test_tyre_radius_in_the_wrong_unit_warns(tmp_path, capsys):
    text = DW.replace('size = "270/55 R13"   # unloaded radius 313.6 mm', "radius = 0.3136")
    rc, _, err = _analyze(tmp_path, capsys, text)
    assert rc == 0, err
    assert "WARNING: tyre: radius 0.3136 mm" in err and "wrong unit" in err


def _write(tmp_path, text: str) -> Path:
    f = tmp_path / "hp.toml"
    f.write_text(text)
    return f


def test_bundled_tables_pass_every_check():
    for f in ("double_wishbone", "macpherson", "multilink"):
        assert load_hardpoints(EX / f"{f}.toml").warnings == []


# -- near lock-up: the +-1 mm difference stations clipped to the reachable travel -----------------
def test_reachable_travel_next_to_a_limit_position(tmp_path, capsys):
    # this double wishbone folds at about -270.4 mm: -270 is reachable, -271 (its difference
    # station) is not; today: "cannot reach travel -271 mm"
    h = load_hardpoints(EX / "double_wishbone.toml")
    t = np.array([-270.0, -200.0, 0.0, 50.0]) / 1000
    with pytest.raises(TravelNotReached):
        solver_curves(h, t)
    cols, one_sided = reachable_curves(h, t)
    assert one_sided
    # interior stations keep the central +-1 mm differences: equal to an ordinary analysis there
    inner = solver_curves(h, t[1:])
    for c in ("camber_gain_deg_per_m", "bump_steer_deg_per_m", "fvic_z_mm"):
        assert np.allclose(cols[c][1:-1], inner[c][:-1], rtol=1e-12, atol=1e-9)
    # the end station's gain is the forward difference over [-270, -269] mm
    pair = solver_curves(h, np.array([-270.0, -269.0]) / 1000, delta_inside=True)
    dz = (pair["wheel_centre_z_mm"][1] - pair["wheel_centre_z_mm"][0]) / 1000
    fd = (pair["camber_deg"][1] - pair["camber_deg"][0]) / dz
    assert cols["camber_gain_deg_per_m"][0] == pytest.approx(fd, rel=1e-9)


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_cli_analyses_up_to_the_limit_and_mujoco_agrees(tmp_path, capsys):
    rc, out, err = _analyze(tmp_path, capsys, DW, travel=("-270", "50"), steps=11)
    assert rc == 0, out + err
    assert "one-sided at the ends" in out and "AGREE" in out
    rows = list(csv.DictReader(open(tmp_path / "out" / "curves_mujoco.csv")))
    assert float(rows[0]["travel_mm"]) == pytest.approx(-270, abs=1e-6)


def test_unreachable_requested_travel_is_still_refused(tmp_path, capsys):
    rc, _, err = _analyze(tmp_path, capsys, DW, travel=("-272", "50"))
    _one_line_exit_2(rc, err, "cannot reach travel -272 mm", "limit position")


# the MuJoCo sweep's old rate-based jump test read the 1 mm step beside the fold (site speed 6.85
# vs 1.26 per unit drive over 80 mm stations: it grows like 1/sqrt(distance) there) as a jump
@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_coarse_stations_next_to_the_limit_are_not_a_branch_jump(tmp_path, capsys):
    rc, out, err = _analyze(tmp_path, capsys, DW, travel=("-270", "50"), steps=5)
    assert "branch jump" not in out + err
    # position columns agree; the roll centre at the fold is ill-conditioned (its front-view line
    # through the instant centre turns as the arm folds: a settle error of 1e-10 m in the 1 mm
    # one-sided difference moves it by ~1e-6 mm), so it alone may exceed the 1e-6 agreement
    differ = re.search(r"DIFFER: (.*)", out)
    assert differ is None or {c.split()[0] for c in differ.group(1).split(", ")} <= {"roll_centre_z_mm"}, out
