"""The axle (synth.suspension.axle): roll camber, roll steer and steer angles against hand-derived
closed forms on simple geometries, wheel rate and roll stiffness against finite differences of
the elastic energy (virtual work), and the roll centre against the single-corner roll sweep."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.core.errors import SpecError
from natsynth.synth.suspension.axle import axle_from_dict, axle_stations, energy, load_axle, spring_length
from natsynth.synth.suspension.axle_metrics import (
    heave_curves,
    kingpin_track,
    roll_curves,
    roll_stiffness,
    steer_curves,
)

EX = Path(__file__).resolve().parent.parent / "examples" / "suspensions"


def _doc(lower_in_z=150.0, upper_in_z=450.0, upper_out=(0, 750, 450), lower_out=(0, 750, 150),
         tr_in=(150, 300, 250), tr_out=(150, 740, 200), wheelbase=None) -> dict:
    """A left double wishbone (mm) whose arms turn about axes parallel to x (their inboard pivots
    at x = ±200), the wheel centre at (0, 800, 300), and an axle section (spring on the lower front
    leg, a bar behind the lower rear leg)."""
    lo, up = np.array(lower_out, float), np.array(upper_out, float)
    lf, lr = np.array([200, 300, lower_in_z]), np.array([-200, 300, lower_in_z])
    doc = {"architecture": "double_wishbone", "units": "mm", "side": "left",
           "hardpoints": {"lower_wishbone_inboard_front": lf.tolist(), "lower_wishbone_inboard_rear": lr.tolist(),
                          "lower_wishbone_outboard": lo.tolist(),
                          "upper_wishbone_inboard_front": [200, 400, upper_in_z],
                          "upper_wishbone_inboard_rear": [-200, 400, upper_in_z],
                          "upper_wishbone_outboard": up.tolist(),
                          "trackrod_inboard": list(tr_in), "trackrod_outboard": list(tr_out)},
           "spin_axis": {"inboard": [0, 700, 300], "outboard": [0, 800, 300]}, "tyre": {"radius": 300}}
    mid_f, mid_r = lf + 0.6 * (lo - lf), lr + 0.5 * (lo - lr)
    doc["axle"] = {"spring": {"chassis": [mid_f[0], mid_f[1] - 50, 600], "link": "lower_wishbone_front_leg",
                              "link_point": mid_f.tolist(), "rate": 30.0},
                   "anti_roll_bar": {"pivot": [-350, mid_r[1], mid_r[2] + 100], "arm_end": [mid_r[0], mid_r[1],
                                     mid_r[2] + 100], "link": "lower_wishbone_rear_leg",
                                     "link_point": mid_r.tolist(), "stiffness": 5.0}}
    if wheelbase:
        doc["vehicle"] = {"wheelbase": wheelbase}
    return doc


def test_roll_camber_from_the_instant_centre():
    # lower arm level at z = 150, upper arm from (y 400, z 420) to (750, 450): the arm lines meet
    # at the front-view instant centre y_ic = 400 - 270/0.3*... : z = 420 + (30/350)(y - 400) = 150
    # -> y_ic = 400 - 270 * 350 / 30 = -2750 mm. The upright turns about it: camber gain
    # -1/(y_wc - y_ic) rad/m; roll moves the wheel centre z = -y tan(phi): roll camber = y/(y - y_ic)
    ax = axle_from_dict(_doc(upper_in_z=420.0))
    y_ic = 400 - 270 * 350 / 30
    want = 800 / (800 - y_ic)
    r = roll_curves(ax, np.array([0.0]))
    # central differences at +-0.01 deg (and FVIC at +-1 mm): O(h^2) ~ 1e-8 relative, 1e-6 is room
    assert r["left_roll_camber_deg_per_deg"][0] == pytest.approx(want, rel=1e-6)
    assert r["right_roll_camber_deg_per_deg"][0] == pytest.approx(-want, rel=1e-6)


def test_roll_steer_of_a_parallel_arm_corner_from_the_track_rod():
    # equal parallel level arms: the upright translates (vertically, to first order) and turns
    # only about the vertical ball-joint line K = (0, 750). The track rod T0 = (150, 740, 200),
    # R = (150, 300, 250) keeps its length: (T0-R).dT = 0 with dT = (0, 0, dz) + d x (-(T0-K)_y,
    # (T0-K)_x, 0) -> d/dz = -(T0-R)_z / ((T0-K)_x (T0-R)_y - (T0-K)_y (T0-R)_x) = 50/66000 per mm;
    # roll: dz = -y dphi, y = 800 mm; the right wheel mirrors it: both steer alike
    ax = axle_from_dict(_doc())
    want = math.degrees(50 / 66000 * -800) / math.degrees(1.0)
    r = roll_curves(ax, np.array([0.0]))
    assert r["left_roll_steer_deg_per_deg"][0] == pytest.approx(want, rel=1e-6)
    assert r["right_roll_steer_deg_per_deg"][0] == pytest.approx(want, rel=1e-6)
    assert abs(r["left_roll_camber_deg_per_deg"][0]) < 1e-6      # a translating upright


def _trapezoid(L=2600.0, arm=150.0):
    """A planar steering trapezoid: vertical kingpins at y = ±750, steer arms pointing at the rear
    axle's centre (x = -L, y = 0), track rods along y at z = 250 (Jeantaud's layout)."""
    d = np.array([-L, -750.0]) / math.hypot(L, 750.0)
    t = np.array([0.0, 750.0]) + arm * d
    return _doc(tr_in=(t[0], 300, 250), tr_out=(t[0], t[1], 250), wheelbase=L), t


def _closed_form_steer(t0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Left wheel's steer (rad, about +z) of the planar four-bar: arm end K + Rz(d)(t0 - K) on a
    rod of fixed length from the rack point (t0_x, 300 + u): A cos d + B sin d = C."""
    K, R0 = np.array([0.0, 750.0]), np.array([t0[0], 300.0])
    w, L2 = t0 - K, float(np.sum((t0 - R0) ** 2))
    e = K[None, :] - (R0[None, :] + np.stack([0 * u, u], -1))
    A, B = e[:, 0] * w[0] + e[:, 1] * w[1], e[:, 1] * w[0] - e[:, 0] * w[1]
    C = (L2 - np.sum(e**2, -1) - w @ w) / 2
    base, half = np.arctan2(B, A), np.arccos(C / np.hypot(A, B))
    return np.where(np.abs(base + half) < np.abs(base - half), base + half, base - half)


def test_steer_angles_and_ackermann_against_the_planar_four_bar():
    doc, t0 = _trapezoid()
    ax = axle_from_dict(doc)
    u = np.linspace(-0.02, 0.02, 9)
    s = steer_curves(ax, u)
    left = np.degrees(_closed_form_steer(t0, u * 1000))
    right = -np.degrees(_closed_form_steer(t0, -u * 1000))     # the mirror image of the left
    # Newton to 1e-12 relative residual: angles to ~1e-10 deg
    assert np.max(np.abs(s["left_steer_deg"] - left)) < 1e-8
    assert np.max(np.abs(s["right_steer_deg"] - right)) < 1e-8
    assert kingpin_track(ax) == pytest.approx(1.5, abs=1e-12)
    # Ackermann from the closed-form angles and the turn centre built by hand: for a left turn the
    # outer (right) wheel's axle line, from its kingpin (0, -T/2) square to its heading, meets the
    # rear axle x = -L at O; the ideal inner angle points the left wheel's axle line at O too
    T, L = 1.5, 2.6
    for k in (6, 7, 8):                      # rack +y: a right turn (left wheel outer)
        do, di = math.radians(-left[k]), math.radians(-right[k])
        oy = T / 2 - L / math.tan(do)        # O = (-L, oy): the turn centre, right of the car
        ideal = math.atan2(L, -T / 2 - oy)
        assert s["ackermann_pct"][k] == pytest.approx(100 * (di - do) / (ideal - do), abs=1e-6)
    for k in (0, 1, 2):                      # rack -y: a left turn (right wheel outer)
        do, di = math.radians(right[k]), math.radians(left[k])
        oy = -T / 2 + L / math.tan(do)
        ideal = math.atan2(L, oy - T / 2)
        assert s["ackermann_pct"][k] == pytest.approx(100 * (di - do) / (ideal - do), abs=1e-6)
    assert np.isnan(s["ackermann_pct"][4])


def test_wheel_rate_is_the_second_derivative_of_the_spring_energy():
    ax = load_axle(EX / "double_wishbone_axle.toml")
    h = heave_curves(ax, np.array([0.0]))
    hs = np.array([-4e-3, -2e-3, 0.0, 2e-3, 4e-3])
    c = axle_stations(ax, hs, hs)
    ell = spring_length(ax, c, "left")
    E = 0.5 * ax.spring_rate * (ell - ell[2]) ** 2

    def second(k):   # second difference at step hs[2 + k]
        hh = hs[2 + k]
        return (E[2 + k] + E[2 - k] - 2 * E[2]) / hh**2
    rich = (4 * second(1) - second(2)) / 3       # Richardson: error O(h^4), h = 2 mm: ~1e-8 relative
    assert h["left_wheel_rate_n_per_mm"][0] * 1000 == pytest.approx(rich, rel=1e-6)
    assert h["right_wheel_rate_n_per_mm"][0] == pytest.approx(h["left_wheel_rate_n_per_mm"][0], rel=1e-12)
    assert abs(h["bar_twist_deg"][0]) < 1e-12


def test_roll_stiffness_is_the_second_derivative_of_the_axle_energy():
    ax = load_axle(EX / "double_wishbone_axle.toml")
    k = roll_stiffness(ax)
    phi = np.array([-0.4, -0.2, 0.0, 0.2, 0.4])
    E = roll_curves(ax, phi)["elastic_energy_j"]
    h1, h2 = math.radians(0.2), math.radians(0.4)
    d1, d2 = (E[3] + E[1] - 2 * E[2]) / h1**2, (E[4] + E[0] - 2 * E[2]) / h2**2
    rich = (4 * d1 - d2) / 3                      # Nm/rad; O(h^4) in 0.2 deg
    # the reported stiffness takes its motion ratios from +-1 mm differences: O(1e-6) relative
    assert k["roll_stiffness_nm_per_deg"] * 180 / math.pi == pytest.approx(rich, rel=1e-5)
    assert k["roll_stiffness_nm_per_deg"] > k["roll_stiffness_springs_nm_per_deg"] > 0


def test_heave_energy_has_no_bar_term():
    ax = load_axle(EX / "double_wishbone_axle.toml")
    t = np.array([-0.03, 0.0, 0.03])
    c = axle_stations(ax, t, t)
    d0 = {n: v[1:2] for n, v in c.items()}
    springs = sum(0.5 * ax.spring_rate * (spring_length(ax, c, s) - spring_length(ax, d0, s)[0]) ** 2
                  for s in ("left", "right"))
    assert np.allclose(energy(ax, c, d0), springs, rtol=0, atol=1e-12)


def test_roll_centre_matches_the_single_corner_roll_sweep():
    from natsynth.synth.suspension.metrics import roll_curves as corner_roll

    ax = load_axle(EX / "double_wishbone_axle.toml")
    phi = np.array([-1.0, 0.0, 1.0])
    a, b = roll_curves(ax, phi), corner_roll(ax.left, phi)
    # two models (axle vs separate corners), each to a 1e-12 relative residual, same difference
    # stations: the roll centre agrees to round-off amplified by the line crossing, < 1e-6 mm
    for k in ("roll_centre_y_mm", "roll_centre_z_mm"):
        assert np.max(np.abs(a[k] - b[k])) < 1e-6


@pytest.mark.parametrize("change, field", [
    (lambda d: d["axle"]["spring"].update(link_point=[0, 0, 0]), "axle.spring.link_point"),
    (lambda d: d["axle"]["spring"].update(link="wishbone"), "axle.spring.link"),
    (lambda d: d["axle"]["anti_roll_bar"].update(link="trackrod"), "axle.anti_roll_bar.link"),
    (lambda d: d["axle"]["anti_roll_bar"].update(arm_end=[0, 1000, 400]), "axle.anti_roll_bar.arm_end"),
    (lambda d: d["axle"]["spring"].update(rate=-1), "axle.spring.rate"),
    (lambda d: d["axle"]["spring"].pop("rate"), "axle.spring.rate"),
    (lambda d: d["axle"].update(sprung=1), "axle.sprung"),
    (lambda d: d.pop("axle"), "axle"),
])
def test_bad_axle_tables_name_the_field(change, field):
    d = _doc()
    change(d)
    with pytest.raises(SpecError) as e:
        axle_from_dict(d)
    assert e.value.field == field


def test_example_reads_as_toml():
    with open(EX / "double_wishbone_axle.toml", "rb") as f:
        assert "axle" in tomllib.load(f)


def test_axle_command_sweeps_solver_and_mujoco_and_they_agree(tmp_path):
    import csv
    import json

    import mujoco

    from natsynth.cli import main

    out = tmp_path / "ax"
    assert main(["axle", str(EX / "double_wishbone_axle.toml"), "--steps", "5", "--out", str(out)]) == 0
    for stem in ("heave", "roll", "steer"):
        heads = []
        for who in ("solver", "mujoco"):
            with open(out / f"{stem}_{who}.csv") as f:
                heads.append(next(csv.reader(f)))
        # every column carries its unit, or is a ratio / percentage by name; MuJoCo has every one
        units = ("_mm", "_deg", "_j", "_per_deg", "_per_m", "_per_mm", "ratio", "_pct")
        assert all(h.endswith(units) for h in heads[0])
        assert sorted(heads[0]) == sorted(heads[1])
    rep = json.loads((out / "axle.json").read_text())
    assert rep["agree"] and not rep["mujoco_problems"] and rep["agreement_tol"] == 1e-6
    assert all(d <= 1e-6 for dd in rep["agreement_compared"].values() for d in dd.values())
    assert rep["roll_stiffness_nm_per_deg"] == pytest.approx(roll_stiffness(load_axle(EX / "double_wishbone_axle.toml"))
                                                             ["roll_stiffness_nm_per_deg"], rel=1e-12)
    m = mujoco.MjModel.from_xml_path(str(out / "model_axle.xml"))      # one MJCF, both wheels and the bar
    for site in ("left_wheel_centre", "r:right_wheel_centre", "left_arb_arm_end", "r:right_arb_arm_end"):
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site) >= 0
    assert (out / "axle.png").stat().st_size > 10_000


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_a_jittered_table_still_agrees(tmp_path):
    from natsynth.cli import main

    # hardpoints with all their digits (1e-9 relative jitter): the two-wheel MJCF must carry them
    # unrounded (MjSpec.to_xml rounded positions by ~1e-9 m: 1e-6 mm differences, a FAIL)
    assert main(["axle", str(EX / "double_wishbone_axle.toml"), "--steps", "3", "--jitter", "1e-9:3",
                 "--out", str(tmp_path / "o")]) == 0


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_a_tolerance_below_the_agreement_is_a_fail(tmp_path, capsys):
    from natsynth.cli import main

    # MuJoCo settles to 1e-13 and the solver to 1e-12 relative: 1e-15 (deg, mm) is below both
    assert main(["axle", str(EX / "double_wishbone_axle.toml"), "--steps", "3", "--tol", "1e-15",
                 "--out", str(tmp_path / "o")]) == 1
    assert "DIFFER" in capsys.readouterr().out


def test_axle_command_bad_table_is_one_line_exit_2(tmp_path, capsys):
    from natsynth.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text((EX / "double_wishbone_axle.toml").read_text().replace("rate = 35.0", "rate = -35.0"))
    assert main(["axle", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.toml" in err[0] and "axle.spring.rate" in err[0]


def test_a_right_table_of_its_own_gives_the_mirrored_axle(tmp_path):
    from natsynth.synth.suspension.hardpoints import to_toml

    ax = load_axle(EX / "double_wishbone_axle.toml")
    (tmp_path / "right.toml").write_text(to_toml(ax.left.mirrored()))
    with open(EX / "double_wishbone_axle.toml", "rb") as f:
        doc = tomllib.load(f)
    doc["axle"]["right"] = "right.toml"
    two = axle_from_dict(doc, base=tmp_path)
    a, b = roll_curves(ax, np.array([-1.0, 1.0])), roll_curves(two, np.array([-1.0, 1.0]))
    # the same corner, once mirrored in memory and once through a table written in mm at 9 decimals
    for k in ("right_camber_deg", "right_toe_deg", "roll_centre_z_mm", "elastic_energy_j"):
        assert np.max(np.abs(a[k] - b[k])) < 1e-6
    doc["axle"]["right"] = str(EX / "double_wishbone.toml")        # a left corner
    with pytest.raises(SpecError) as e:
        axle_from_dict(doc)
    assert e.value.field == "axle.right"
