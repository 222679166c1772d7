"""Metric catalogue against closed forms (not the code's own output), mirror symmetry, screw axis."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.suspension.hardpoints import hardpoints_from_dict, load_hardpoints
from natsynth.synth.suspension.metrics import solver_curves

EX = Path(__file__).resolve().parent.parent / "examples" / "suspensions"
T = np.array([-0.05, 0.0, 0.05])


@pytest.fixture(scope="module")
def dw():
    return load_hardpoints(EX / "double_wishbone.toml")


@pytest.fixture(scope="module")
def dw_curves(dw):
    return solver_curves(dw, T)


def test_caster_kpi_at_design_from_the_ball_joints(dw_curves):
    # lower ball joint (0, 900, 200), upper (-25, 750, 500) mm: axis (-25, -150, 300)
    assert dw_curves["caster_deg"][1] == pytest.approx(math.degrees(math.atan2(25, 300)), abs=1e-9)
    assert dw_curves["kpi_deg"][1] == pytest.approx(math.degrees(math.atan2(150, 300)), abs=1e-9)


def test_scrub_and_trail_from_the_axis_and_the_contact_point(dw_curves):
    # the fixture's own design contact centre (-20, 960.4475307609554, 7.7e-5) mm; the axis meets that
    # ground plane at lbj + (200 - zc)/300 * (25, 150, -300)
    zc = 7.717133718188052e-05
    f = (200 - zc) / 300
    gx, gy = 0 + 25 * f, 900 + 150 * f
    assert dw_curves["contact_y_mm"][1] == pytest.approx(960.4475307609554, abs=1e-6)
    assert dw_curves["scrub_radius_mm"][1] == pytest.approx(960.4475307609554 - gy, abs=1e-6)
    assert dw_curves["trail_mm"][1] == pytest.approx(gx - (-20.0), abs=1e-6)


def test_kingpin_and_caster_offset_at_the_wheel_centre_from_the_ball_joints(dw_curves):
    # wheel centre (-20, 950, 313.426) mm; the axis lbj + f (-25, -150, 300) reaches its height at
    # f = 113.426 / 300
    f = 113.426 / 300
    assert dw_curves["kingpin_offset_wc_mm"][1] == pytest.approx(950 - (900 - 150 * f), abs=1e-6)
    assert dw_curves["caster_offset_wc_mm"][1] == pytest.approx(-25 * f - (-20), abs=1e-6)


def test_design_camber_is_the_fixtures(dw_curves):
    assert dw_curves["camber_deg"][1] == pytest.approx(-1.909, abs=1e-3)
    assert dw_curves["travel_mm"].tolist() == pytest.approx([-50, 0, 50], abs=1e-9)


def _parallel_axis_dw() -> dict:
    # inboard axes parallel to x: the front-view instant centre is where the arm lines meet in y-z
    return {"architecture": "double_wishbone", "units": "mm", "side": "left",
            "hardpoints": {"upper_wishbone_inboard_front": [200, 400, 520],
                           "upper_wishbone_inboard_rear": [-200, 400, 520],
                           "upper_wishbone_outboard": [0, 700, 470], "lower_wishbone_inboard_front": [220, 300, 180],
                           "lower_wishbone_inboard_rear": [-220, 300, 180], "lower_wishbone_outboard": [0, 760, 160],
                           "trackrod_inboard": [120, 300, 250], "trackrod_outboard": [130, 730, 250]},
            "spin_axis": {"inboard": [0, 720, 300], "outboard": [0, 820, 300]},
            "tyre": {"radius": 300.0}}


def test_roll_centre_of_a_symmetric_axle_by_the_front_view_construction():
    h = hardpoints_from_dict(_parallel_axis_dw())
    c = solver_curves(h, T)
    # arm lines in the front view: (400, 520) -> (700, 470) and (300, 180) -> (760, 160)
    (y1, z1), (y2, z2) = (400, 520), (700, 470)
    (y3, z3), (y4, z4) = (300, 180), (760, 160)
    A = np.array([[y2 - y1, -(y4 - y3)], [z2 - z1, -(z4 - z3)]])
    s, _ = np.linalg.solve(A, [y3 - y1, z3 - z1])
    icy, icz = y1 + s * (y2 - y1), z1 + s * (z2 - z1)
    # central differences over +-1 mm: O(delta^2) error, 1.2e-5 relative on this IC 3.2 m away
    assert c["fvic_y_mm"][1] == pytest.approx(icy, rel=5e-5)
    assert c["fvic_z_mm"][1] == pytest.approx(icz, rel=5e-5)
    # contact point straight below the centre (no camber), ground z = 0: line to the IC meets y = 0
    yc = 820.0
    rc = 0 + (icz - 0) * (0 - yc) / (icy - yc)
    assert c["roll_centre_z_mm"][1] == pytest.approx(rc, abs=1e-3)
    # the other side of the axle (mirrored) puts its roll centre at the same height: a symmetric axle's
    d = _parallel_axis_dw()
    d["mirror"] = True
    cr = solver_curves(hardpoints_from_dict(d), T)
    assert cr["roll_centre_z_mm"][1] == pytest.approx(rc, abs=1e-3)


def test_screw_axis_equals_the_ball_joint_line_on_a_five_rod_double_wishbone(dw, dw_curves):
    s = solver_curves(dw, T, screw_axis_steering=True)
    for k in ("caster_deg", "kpi_deg"):
        np.testing.assert_allclose(s[k], dw_curves[k], atol=1e-5)
    for k in ("scrub_radius_mm", "trail_mm"):
        np.testing.assert_allclose(s[k], dw_curves[k], atol=1e-3)


@pytest.mark.parametrize("arch", ["double_wishbone", "multilink", "macpherson"])
def test_mirrored_side_gives_mirrored_curves(arch):
    with open(EX / f"{arch}.toml", "rb") as f:
        d = tomllib.load(f)
    left = solver_curves(hardpoints_from_dict(d), T)
    d["mirror"] = True
    right = solver_curves(hardpoints_from_dict(d), T)
    same = ["camber_deg", "toe_deg", "caster_deg", "kpi_deg", "scrub_radius_mm", "trail_mm", "half_track_change_mm",
            "roll_centre_z_mm", "fvic_z_mm", "bump_steer_deg_per_m", "camber_gain_deg_per_m", "wheel_centre_x_mm"]
    for k in same:
        np.testing.assert_allclose(right[k], left[k], atol=1e-6, rtol=1e-9, err_msg=k)
    for k in ("wheel_centre_y_mm", "contact_y_mm", "fvic_y_mm", "steer_deg"):
        np.testing.assert_allclose(right[k], -left[k], atol=1e-6, rtol=1e-9, err_msg=k)


def test_mujoco_side_measures_the_same_closed_forms(tmp_path, dw):
    """validate.metrics on MuJoCo's sites of the exported double wishbone: the same closed forms."""
    from natsynth.mjcf_export import export_mjcf
    from natsynth.synth.suspension.hardpoints import build_model, design_pose
    from natsynth.validate.metrics import mujoco_curves

    from natsynth.corner_checks import corner_spec

    m = build_model(dw)
    z0 = float(dw.points["wheel_centre"][2])
    xml = tmp_path / "m.xml"
    xml.write_text(export_mjcf(m, {k: v.value for k, v in m.design.items()}, design_pose(m),
                               drive_range=(z0 - 0.06, z0 + 0.06)))
    c, problems = mujoco_curves(str(xml), corner_spec(dw), z0, T)
    assert problems == ""
    assert c["caster_deg"][1] == pytest.approx(math.degrees(math.atan2(25, 300)), abs=1e-9)
    assert c["kpi_deg"][1] == pytest.approx(math.degrees(math.atan2(150, 300)), abs=1e-9)
    gx = 25 * (200 - 7.717133718188052e-05) / 300
    assert c["trail_mm"][1] == pytest.approx(gx + 20.0, abs=1e-6)


def test_steer_sweep_sign_and_mirror(dw):
    from natsynth.synth.suspension.metrics import steer_curves

    r = np.array([-0.01, 0.0, 0.01])
    left = steer_curves(dw, r)
    # track rod ahead of the axis: pushing the rack outboard (+y on the left) turns the wheel left
    assert left["steer_deg"][2] > 0 > left["steer_deg"][0] and left["steer_deg"][1] == 0
    right = steer_curves(dw.mirrored(), -r)
    np.testing.assert_allclose(right["steer_deg"], -left["steer_deg"], atol=1e-9)
    np.testing.assert_allclose(right["toe_deg"], left["toe_deg"], atol=1e-9)


def test_axle_roll_sweep_starts_at_the_corner_roll_centre_and_is_symmetric(dw, dw_curves):
    from natsynth.synth.suspension.metrics import roll_curves

    r = roll_curves(dw, np.array([-2.0, 0.0, 2.0]))
    assert r["roll_centre_y_mm"][1] == pytest.approx(0.0, abs=1e-6)
    # the corner value is above its contact point (z = 7.7e-5 mm here), the axle one in body axes
    assert r["roll_centre_z_mm"][1] == pytest.approx(dw_curves["roll_centre_z_mm"][1] + dw_curves["contact_z_mm"][1],
                                                     abs=1e-9)
    assert r["roll_centre_y_mm"][0] == pytest.approx(-r["roll_centre_y_mm"][2], rel=1e-9)
    assert r["roll_centre_z_mm"][0] == pytest.approx(r["roll_centre_z_mm"][2], rel=1e-9)
    assert r["left_travel_mm"][2] < 0 < r["right_travel_mm"][2]      # + roll: right side down (bump)


def _pitched_axis_dw(axle: str) -> dict:
    """Equal, parallel arms in the front view (300 mm, lateral, ball joints straight outboard of a
    point of their axes), the track rod a third such arm: at design the upright only pitches
    (ω = (0, ω_y, 0)), so the side view is a planar motion. The upper axis is pitched (side-view
    slope 0.1), the lower one level, so each ball joint moves normal to its own axis line and the
    side-view instant centre is where those lines meet: z = 520 + 0.1 x = 180, x = -3400 mm."""
    return {"architecture": "double_wishbone", "units": "mm", "side": "left",
            "hardpoints": {"upper_wishbone_inboard_front": [200, 400, 540],
                           "upper_wishbone_inboard_rear": [-200, 400, 500],
                           "upper_wishbone_outboard": [0, 700, 520],
                           "lower_wishbone_inboard_front": [220, 400, 180],
                           "lower_wishbone_inboard_rear": [-220, 400, 180],
                           "lower_wishbone_outboard": [0, 700, 180],
                           "trackrod_inboard": [120, 400, 250], "trackrod_outboard": [120, 700, 250]},
            "spin_axis": {"inboard": [0, 720, 300], "outboard": [0, 820, 300]},
            "tyre": {"radius": 300.0},
            "vehicle": {"wheelbase": 2600.0, "cg_height": 500.0, "brake_front_fraction": 0.6,
                        "drive_rear_fraction": 1.0, "axle": axle}}


def test_anti_dive_from_the_side_view_instant_centre():
    c = solver_curves(hardpoints_from_dict(_pitched_axis_dw("front")), T)
    assert c["svic_x_mm"][1] == pytest.approx(-3400.0, rel=5e-5)
    assert c["svic_z_mm"][1] == pytest.approx(180.0, rel=5e-5)
    assert c["camber_deg"][1] == pytest.approx(0.0, abs=1e-9) and c["contact_x_mm"][1] == pytest.approx(0.0, abs=1e-9)
    # contact point straight below the centre at design (no camber, no caster offset): (0, ., 0);
    # anti-dive % = front brake fraction x tan(theta) x wheelbase / CG height, tan = 180 / 3400
    want = 100 * 0.6 * (180.0 / 3400.0) * 2600.0 / 500.0
    assert c["anti_dive_pct"][1] == pytest.approx(want, rel=1e-4)
    assert "anti_squat_pct" not in c  # a front axle brakes; it does not squat


def test_anti_squat_from_the_wheel_centre_line():
    c = solver_curves(hardpoints_from_dict(_pitched_axis_dw("rear")), T)
    # inboard drive: the line from the wheel centre (0, 300) to the instant centre (-3400, 180)
    want = 100 * 1.0 * ((180.0 - 300.0) / (-3400.0 - 0.0)) * 2600.0 / 500.0
    assert c["anti_squat_pct"][1] == pytest.approx(want, rel=1e-4)
    assert "anti_dive_pct" not in c
