"""MuJoCo sweeps that never jump (issue 22 item 5), on hand-written four-bars with limit positions.

The four-bar of ``tests/fourbar_mjcf.py`` (crank 0.3, coupler 0.25, rocker 0.15, ground 0.35) has
crank limit positions at 15.3589° and 75.5225° (closed form), where its two assembly modes meet.
Every measured station is compared with the closed form of the mode the file was written in.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fourbar_mjcf import closed_form, fourbar_xml, limits_deg
from natsynth.validate import Sweeper, SweepWarning, detect_branch_jumps, read_curves, sweep

from natsynth.cli import main
from natsynth.sweeps import mujoco_sweep

LINKS = (0.3, 0.25, 0.15, 0.35)
LO, HI = limits_deg(*LINKS)


def _write(tmp_path, phi0_deg: float, sigma: float = 1.0, range_deg: tuple[float, float] | None = None) -> str:
    rng = None if range_deg is None else tuple(math.radians(v) for v in range_deg)
    p = tmp_path / "fourbar.xml"
    p.write_text(fourbar_xml(*LINKS, math.radians(phi0_deg), sigma, rng))
    return str(p)


def _off_branch(meas, sigma: float = 1.0) -> np.ndarray:
    """Distance of site 2 from the closed form of the written mode, per station (nan: not measured)."""
    _, p2 = closed_form(meas.values, *LINKS, sigma)
    return np.linalg.norm(meas.path("2")[:, :2] - p2, axis=1)


def test_limit_positions_of_the_test_linkage():
    assert LO == pytest.approx(15.358885580822765) and HI == pytest.approx(75.52248781407009)


@pytest.mark.parametrize("phi0, hi", [(30.0, 75.0), (60.0, 70.0)])
def test_validate_points_3_stays_on_the_written_assembly(tmp_path, capsys, phi0, hi):
    # three stations over the range are 27° apart: a single settle (seeded by the secant of the
    # first two) used to land on the other assembly at one station and print OK
    xml = _write(tmp_path, phi0, range_deg=(20.0, hi))
    code = main(["validate", xml, "--points", "3", "--csv", str(tmp_path / "c.csv")])
    out = capsys.readouterr().out
    assert code == 0 and out.startswith("OK"), out
    rocker = read_curves(tmp_path / "c.csv").columns["rocker_deg"]
    _, p2 = closed_form(np.radians([20.0, 0.5 * (20.0 + hi), hi]), *LINKS, 1.0)
    want = np.degrees(np.unwrap(np.arctan2(p2[:, 1], p2[:, 0] - LINKS[3])))
    np.testing.assert_allclose(rocker, want, atol=1e-6)
    r = sweep(xml, points=3, warn=False)
    assert r.ok and _off_branch(r).max() < 1e-9


def test_two_stations_0_0046_deg_apart_next_to_a_limit_are_no_false_fail(tmp_path):
    # the false FAIL: a 2° grid towards the upper limit, then a station 0.03° before it with
    # another 0.0046° beside it; the sites' rate per unit drive between those two is ~5x their
    # neighbours' (the sqrt-shaped approach to the fold), which the rate heuristic called a branch
    # jump on a sweep that followed its branch to 1e-12
    xml = _write(tmp_path, 0.5 * (LO + HI))
    near = HI - 0.03
    grid = np.arange(0.5 * (LO + HI), near - 0.5, 2.0)
    vals = np.radians(np.concatenate([grid, [near - 0.0046, near, near + 0.0046 * 2]]))
    r = sweep(xml, values=vals, warn=False)
    assert r.ok, r.messages
    assert not r.branch_jumps and _off_branch(r).max() < 1e-9
    # the same measured paths do trip the rate heuristic: this is the false FAIL case, not a tame one
    assert detect_branch_jumps(r.values, r.paths)


def test_a_range_across_a_limit_position_says_where_in_degrees(tmp_path):
    xml = _write(tmp_path, 45.0, range_deg=(20.0, 80.0))
    with pytest.warns(SweepWarning, match="the input range contains a limit position at 75.52"):
        r = sweep(xml, points=61)
    beyond = np.degrees(r.values) > HI
    assert not r.ok and r.reached is not None
    assert not r.reached[beyond].any() and r.settled[~beyond].all() and not r.settled[beyond].any()
    assert _off_branch(r)[~beyond].max() < 1e-9 and np.isnan(r.paths[beyond]).all()
    (line,) = [m for m in r.messages if "limit position" in m]
    where = float(line.split("limit position at ")[1].split("°")[0])
    # located from the tangents of the last good states (MuJoCo stops settling ~1e-3° short of it)
    assert abs(where - HI) < 1e-4
    assert "5 stations (76° to 80°) beyond it not reached" in line, line
    assert not any("not settled" in m or "rad" in m for m in r.messages), r.messages
    # the tables carry the settled stations only; the JSON says which stations were reached
    assert r.csv_text().count("\n") == 1 + int((~beyond).sum())
    assert r.to_dict()["reached"] == (~beyond).tolist()


def test_a_slide_drive_reports_its_limit_position_in_the_file_length_unit(tmp_path):
    # y = -3x + 100x³ with the slide y driven: the branch through x = 0 ends at y = 0.2 m (x = -0.1)
    p = tmp_path / "cubic.xml"
    p.write_text(CUBIC_M)
    vals = np.linspace(0.0, 0.285, 31)
    r = sweep(str(p), values=vals, sites=["P"], warn=False)
    (line,) = [m for m in r.messages if "limit position" in m]
    assert line.startswith("the input range contains a limit position at 200"), line
    where = float(line.split("limit position at ")[1].split(" mm")[0])
    assert abs(where - 200.0) < 0.01 and "9 stations (209 mm to 285 mm)" in line, line


CUBIC_M = """<mujoco model="cubic"><option timestep="0.01" gravity="0 0 0" integrator="discrete"
 solver="Newton" iterations="50" tolerance="1e-12"><flag contact="disable"/></option>
<default><joint damping="50" armature="0.01"/><geom contype="0" conaffinity="0"/>
<equality solref="0.0001 1" solimp="0.99 0.9999 0.001 0.5 2"/></default><worldbody>
<body name="p"><joint name="sx" type="slide" axis="1 0 0"/><joint name="drive" type="slide" axis="0 1 0"/>
<geom type="sphere" size="0.01" mass="1"/><site name="P"/></body></worldbody>
<equality><joint name="drive" joint1="drive"/>
<joint name="cubic" joint1="drive" joint2="sx" polycoef="0 -3 0 100 0"/></equality>
<custom><text name="natsynth:length_unit" data="m"/></custom></mujoco>"""


def test_the_cli_reports_the_limit_position_and_writes_no_curves(tmp_path, capsys):
    xml = _write(tmp_path, 45.0, range_deg=(10.0, 80.0))
    code = main(["validate", xml, "--points", "3", "--csv", str(tmp_path / "c.csv")])
    cap = capsys.readouterr()
    assert code == 1 and not (tmp_path / "c.csv").exists()
    assert "the input range contains a limit position at 15.3589°" in cap.out
    assert "the input range contains a limit position at 75.5225°" in cap.out
    assert "validate FAILED: the input range contains a limit position" in cap.err


def test_run_arrays_keep_only_the_settled_stations(tmp_path):
    xml = _write(tmp_path, 45.0)
    vals = np.radians(np.linspace(20.0, 80.0, 31))
    mj = mujoco_sweep(xml, vals, ["1", "2"])
    keep = np.degrees(vals) < HI
    assert not mj["ok"] and np.array_equal(mj["settled"], keep)
    assert len(mj["drive"]) == len(mj["stations"]) == len(mj["sites"]["2"]) == keep.sum()
    assert np.isfinite(mj["sites"]["2"]).all()
    # the swing a run reports comes from these rows: the true rocker swing up to the last station
    _, p2 = closed_form(vals[keep], *LINKS, 1.0)
    rocker = np.degrees(np.arctan2(mj["sites"]["2"][:, 1], mj["sites"]["2"][:, 0] - LINKS[3]))
    want = np.degrees(np.arctan2(p2[:, 1], p2[:, 0] - LINKS[3]))
    assert np.ptp(rocker) == pytest.approx(np.ptp(want), abs=1e-7)


def test_the_walk_sub_steps_and_reports_only_the_requested_stations(tmp_path):
    xml = _write(tmp_path, 45.0, sigma=-1.0)
    sw = Sweeper(xml)
    r = sw.run(np.radians([20.0, 70.0]), warn=False)
    assert r.ok and r.values.size == 2 and _off_branch(r, -1.0).max() < 1e-9
    # 50° in steps of at most 2°: at least 25 settles (the steps of those are counted per station)
    assert r.steps.sum() >= 25


def test_max_step_is_the_walks_step(tmp_path):
    from natsynth.validate import SettleOptions

    xml = _write(tmp_path, 45.0)
    coarse = sweep(xml, values=np.radians([30.0, 60.0]), warn=False)
    fine = sweep(xml, values=np.radians([30.0, 60.0]), settle=SettleOptions(max_step=math.radians(0.5)), warn=False)
    assert coarse.ok and fine.ok and fine.steps.sum() > coarse.steps.sum()
    np.testing.assert_allclose(fine.paths, coarse.paths, atol=1e-9)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="max_step"):
            sweep(xml, values=[0.5], settle=SettleOptions(max_step=bad))
