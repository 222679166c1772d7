"""Mounts (springs, dampers, ARB drop links on any body), swing arms and anti-geometry, against
independent references: closed forms of constructed tables, central differences, the legacy
damper's own definition; and one error line per bad mount."""

from __future__ import annotations

import copy
import csv
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.core.errors import SpecError
from natsynth.synth.suspension.hardpoints import hardpoints_from_dict, load_hardpoints
from natsynth.synth.suspension.metrics import _sweep, solver_curves

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples" / "suspensions"
R_ARM = 300.0   # mm: every link of the parallelogram table below


def _parallelogram() -> dict:
    """Three equal (300 mm), parallel, lateral links with x-parallel hinge axes (both A-arms and the
    track rod): the upright translates on a circle, every upright point by (0, 300 (cos φ - 1),
    300 sin φ) mm, and the wheel travel is t = 300 sin φ. Each A-arm is a pure hinge about its
    x-parallel inboard axis (y 400), so a point on it turns by φ about that axis."""
    return {"architecture": "double_wishbone", "units": "mm", "side": "left",
            "hardpoints": {"upper_wishbone_inboard_front": [200, 400, 520],
                           "upper_wishbone_inboard_rear": [-200, 400, 520],
                           "upper_wishbone_outboard": [0, 700, 520], "lower_wishbone_inboard_front": [220, 400, 180],
                           "lower_wishbone_inboard_rear": [-220, 400, 180], "lower_wishbone_outboard": [0, 700, 180],
                           "trackrod_inboard": [120, 400, 250], "trackrod_outboard": [120, 700, 250],
                           "spring_top": [50, 560, 650], "spring_seat": [50, 600, 230],
                           "upper_top": [-60, 520, 700], "upper_seat": [-60, 600, 500],
                           "bump_top": [0, 640, 700], "bump_seat": [30, 650, 420],
                           "arb_end": [120, 550, 400], "arb_low": [120, 550, 250]},
            "spin_axis": {"inboard": [0, 720, 300], "outboard": [0, 820, 300]},
            "tyre": {"radius": 300.0},
            "mounts": {"spring": {"kind": "spring", "chassis": "spring_top", "body": "spring_seat",
                                  "on": "lower_wishbone"},
                       "upper": {"kind": "damper", "chassis": "upper_top", "body": "upper_seat",
                                 "on": "upper_wishbone"},
                       "bump": {"kind": "spring", "chassis": "bump_top", "body": "bump_seat", "on": "upright"},
                       "arb": {"kind": "arb_drop_link", "chassis": "arb_end", "body": "arb_low", "on": "trackrod"}}}


def _closed_form(t_mm: np.ndarray) -> dict[str, np.ndarray]:
    """Each mount's length (mm) at wheel travel t (mm) of the parallelogram, from the lever geometry."""
    phi = np.arcsin(t_mm / R_ARM)
    c, s = np.cos(phi), np.sin(phi)

    def turned(axis_yz, p):          # p turned by φ about the x-parallel axis through (y, z) = axis_yz
        dy, dz = p[1] - axis_yz[0], p[2] - axis_yz[1]
        return np.stack([np.full_like(c, p[0]), axis_yz[0] + dy * c - dz * s, axis_yz[1] + dy * s + dz * c], -1)

    moved = {"spring": turned((400, 180), (50, 600, 230)), "upper": turned((400, 520), (-60, 600, 500)),
             "bump": np.stack([np.full_like(c, 30), 650 + R_ARM * (c - 1), 420 + R_ARM * s], -1),
             "arb": turned((400, 250), (120, 550, 250))}
    tops = {"spring": (50, 560, 650), "upper": (-60, 520, 700), "bump": (0, 640, 700), "arb": (120, 550, 400)}
    return {n: np.linalg.norm(moved[n] - np.array(tops[n], float), axis=-1) for n in moved}


T_MM = np.array([-50.0, -20.0, 0.0, 30.0, 60.0])


@pytest.fixture(scope="module")
def para():
    h = hardpoints_from_dict(_parallelogram())
    return h, solver_curves(h, T_MM * 1e-3)


def test_mount_lengths_and_ratios_on_a_hinged_arm_match_the_lever_closed_form(para):
    _, c = para
    want = _closed_form(T_MM)
    # the finite difference the solver takes (wheel-centre z ± 1 mm), on the closed form
    d = 1.0
    for n, L in want.items():
        assert np.max(np.abs(c[f"{n}_length_mm"] - L)) < 1e-8, n          # the sweep's Newton tolerance
        fd = (_closed_form(T_MM + d)[n] - _closed_form(T_MM - d)[n]) / (2 * d)
        assert np.max(np.abs(c[f"{n}_motion_ratio"] - fd)) < 1e-8, n
        # and the exact derivative dL/dt = (dL/dφ) / (300 cos φ): the ±1 mm difference is O(δ²) off it
        h = 1e-4
        exact = (_closed_form(T_MM + h)[n] - _closed_form(T_MM - h)[n]) / (2 * h)
        assert np.max(np.abs(c[f"{n}_motion_ratio"] - exact)) < 1e-4, n
    # a spring above the lower arm, inboard of the ball joint: it shortens in bump (negative ratio)
    assert (c["spring_motion_ratio"] < 0).all()


def test_the_motion_ratio_is_the_central_difference_of_the_length_over_travel():
    """On the bundled double wishbone: the ratio column (± 1 mm stations) against the central
    difference of the length column over a 2 mm grid; both O(δ²) off the derivative, their
    difference (3/6) L''' δ² is far below 1e-5 for lengths that bend over hundreds of mm."""
    h = load_hardpoints(EX / "double_wishbone.toml")
    t = np.arange(-40.0, 40.1, 2.0) * 1e-3
    c = solver_curves(h, t)
    for n in ("spring", "arb_link"):
        L, z = c[f"{n}_length_mm"], c["wheel_centre_z_mm"]
        fd = (L[2:] - L[:-2]) / (z[2:] - z[:-2])
        assert np.max(np.abs(c[f"{n}_motion_ratio"][1:-1] - fd)) < 1e-5, n
    assert np.max(np.abs(np.abs((c["damper_length_mm"][2:] - c["damper_length_mm"][:-2])
                                / (c["wheel_centre_z_mm"][2:] - c["wheel_centre_z_mm"][:-2]))
                         - c["motion_ratio"][1:-1])) < 1e-5


@pytest.mark.parametrize("arch", ["multilink", "macpherson", "double_wishbone"])
def test_the_damper_table_keeps_its_definition(arch):
    """[damper]'s columns are its old definition, evaluated here from the sweep's coordinates: the
    distance top -> bottom, the bottom a named upright point or a + t (b - a) on the link whose line
    holds it (t at design), and |d length / d travel|."""
    h = load_hardpoints(EX / f"{arch}.toml")
    t = np.array([-0.04, 0.0, 0.04])
    c = solver_curves(h, t)
    top, bottom = h.damper
    co = _sweep(h, np.sort(np.concatenate([t, t - 1e-3, t + 1e-3])))
    if bottom in h.upright_points:
        bot = co[bottom]
    else:
        a, b = next((a, b) for _, a, b in h.rods
                    if np.linalg.norm(np.cross(h.points[b] - h.points[a], h.points[bottom] - h.points[a]))
                    / np.linalg.norm(h.points[b] - h.points[a]) < 1e-3)
        tt = (h.points[bottom] - h.points[a]) @ (h.points[b] - h.points[a]) / np.sum((h.points[b] - h.points[a]) ** 2)
        bot = co[a] + tt * (co[b] - co[a])
    L = np.linalg.norm(co[top] - bot, axis=-1) * 1000
    assert np.max(np.abs(c["damper_length_mm"] - L[1::3])) < 1e-8      # the continuation's Newton tolerance
    ratio = np.abs(L[2::3] - L[0::3]) / np.abs(co["wheel_centre"][2::3, 2] - co["wheel_centre"][0::3, 2]) / 1000
    assert np.max(np.abs(c["motion_ratio"] - ratio)) < 1e-6
    # the same two ends declared as a mount on the same body: the same length, the signed ratio
    doc = tomllib.loads((EX / f"{arch}.toml").read_text())
    on = "upright" if bottom in h.upright_points else next(r for r, a, b in h.rods if (a, b) == _link_of(h, bottom))
    doc.setdefault("mounts", {})["coil"] = {"kind": "damper", "chassis": top, "body": bottom, "on": on}
    c2 = solver_curves(hardpoints_from_dict(doc), t)
    assert np.array_equal(c2["coil_length_mm"], c["damper_length_mm"])
    assert np.array_equal(np.abs(c2["coil_motion_ratio"]), c["motion_ratio"])


def _link_of(h, p):
    for _, a, b in h.rods:
        A, B, P = h.points[a], h.points[b], h.points[p]
        if np.linalg.norm(np.cross(B - A, P - A)) / np.linalg.norm(B - A) < 1e-3:
            return a, b
    return None


def test_a_mirrored_corner_has_the_same_mount_columns(para):
    h, c = para
    m = solver_curves(h.mirrored(), T_MM * 1e-3)
    for n in ("spring", "upper", "bump", "arb"):
        assert np.max(np.abs(m[f"{n}_length_mm"] - c[f"{n}_length_mm"])) < 1e-8
        assert np.max(np.abs(m[f"{n}_motion_ratio"] - c[f"{n}_motion_ratio"])) < 1e-8


# ---- swing arms ----------------------------------------------------------------------------------
def _front_view_ic(ic=(-1500.0, 150.0)) -> dict:
    """Both A-arms hinged about x-parallel axes whose front-view lines meet at ``ic`` (y, z mm), the
    track rod along x (it resists steer, not the front-view motion): at design the upright turns
    about the x-parallel line through ``ic``, so the front-view instant centre is ``ic`` exactly."""
    def inboard_z(out_yz):                     # the arm's inboard axis height at y = 400 on the line to ic
        return ic[1] + (400 - ic[0]) * (out_yz[1] - ic[1]) / (out_yz[0] - ic[0])

    zl, zu = inboard_z((700, 200)), inboard_z((680, 500))
    return {"architecture": "double_wishbone", "units": "mm", "side": "left",
            "hardpoints": {"upper_wishbone_inboard_front": [200, 400, zu],
                           "upper_wishbone_inboard_rear": [-200, 400, zu],
                           "upper_wishbone_outboard": [0, 680, 500], "lower_wishbone_inboard_front": [220, 400, zl],
                           "lower_wishbone_inboard_rear": [-220, 400, zl], "lower_wishbone_outboard": [0, 700, 200],
                           "trackrod_inboard": [-180, 700, 260], "trackrod_outboard": [120, 700, 260]},
            "spin_axis": {"inboard": [0, 720, 300], "outboard": [0, 820, 300]}, "tyre": {"radius": 300.0}}


def test_front_view_swing_arm_of_arms_meeting_at_a_chosen_point():
    c = solver_curves(hardpoints_from_dict(_front_view_ic()), np.array([-0.01, 0.0, 0.01]))
    # contact point (0, 820, 0) at design (no camber); FVIC (-1500, 150): 2320 mm inboard, 150 up
    assert c["fvic_y_mm"][1] == pytest.approx(-1500.0, rel=5e-5) and c["fvic_z_mm"][1] == pytest.approx(150.0, rel=5e-5)
    assert c["fvsa_length_mm"][1] == pytest.approx(math.hypot(2320.0, 150.0), rel=5e-5)
    assert c["fvsa_angle_deg"][1] == pytest.approx(math.degrees(math.atan(150.0 / 2320.0)), rel=5e-5)
    # the IC beyond the wheel (outboard): negative length, the angle still the line's slope
    d = solver_curves(hardpoints_from_dict(_front_view_ic((3000.0, 400.0))), np.array([-0.01, 0.0, 0.01]))
    assert d["fvsa_length_mm"][1] == pytest.approx(-math.hypot(2180.0, 400.0), rel=5e-5)
    assert d["fvsa_angle_deg"][1] == pytest.approx(math.degrees(math.atan(400.0 / -2180.0)), rel=5e-5)


def _pitched(axle: str, **vehicle) -> dict:
    """tests/test_metrics.py's pitched-axis double wishbone: at design the upright only pitches and
    the side-view instant centre is (x, z) = (-3400, 180) mm; contact (0, 0), wheel centre (0, 300)."""
    from test_metrics import _pitched_axis_dw

    doc = copy.deepcopy(_pitched_axis_dw(axle))
    doc["vehicle"].update(vehicle)
    return doc


T3 = np.array([-0.01, 0.0, 0.01])
K = 2600.0 / 500.0          # wheelbase / CG height


def test_side_view_swing_arm_of_the_pitched_table():
    f = solver_curves(hardpoints_from_dict(_pitched("front")), T3)
    assert f["svsa_length_mm"][1] == pytest.approx(math.hypot(3400.0, 180.0), rel=5e-5)   # behind: toward the middle
    assert f["svsa_angle_deg"][1] == pytest.approx(math.degrees(math.atan(180.0 / 3400.0)), rel=5e-5)
    r = solver_curves(hardpoints_from_dict(_pitched("rear")), T3)
    assert r["svsa_length_mm"][1] == pytest.approx(-math.hypot(3400.0, 180.0), rel=5e-5)  # behind a rear wheel
    assert r["svsa_angle_deg"][1] == pytest.approx(math.degrees(math.atan(180.0 / -3400.0)), rel=5e-5)


# (axle, vehicle keys, column, closed form): tan θ from the contact point (0, 0) or the wheel centre
# (0, 300) to the SVIC (-3400, 180), toward the vehicle's middle (rearward on a front axle)
ANTI = [
    ("front", {}, "anti_dive_pct", 100 * 0.6 * (180 / 3400) * K),
    ("front", {"brakes": "inboard"}, "anti_dive_pct", 100 * 0.6 * (-120 / 3400) * K),
    ("front", {"drive_rear_fraction": 0.3, "drive": "outboard"}, "anti_lift_drive_pct", 100 * 0.7 * (180 / 3400) * K),
    ("front", {"drive_rear_fraction": 0.3}, "anti_lift_drive_pct", 100 * 0.7 * (-120 / 3400) * K),
    ("rear", {}, "anti_lift_brake_pct", 100 * 0.4 * (180 / -3400) * K),
    ("rear", {"brakes": "inboard"}, "anti_lift_brake_pct", 100 * 0.4 * (-120 / -3400) * K),
    ("rear", {"drive": "outboard"}, "anti_squat_pct", 100 * 1.0 * (180 / -3400) * K),
    ("rear", {}, "anti_squat_pct", 100 * 1.0 * (-120 / -3400) * K),
]


@pytest.mark.parametrize("axle,keys,col,want", ANTI, ids=[f"{a}-{c}-{k}" for a, k, c, _ in ANTI])
def test_anti_percentages_from_the_known_side_view_centre(axle, keys, col, want):
    c = solver_curves(hardpoints_from_dict(_pitched(axle, **keys)), T3)
    assert c[col][1] == pytest.approx(want, rel=1e-4)      # the SVIC's central difference: 5e-5


def test_defaults_are_outboard_brakes_and_inboard_drive_and_none_drops_the_drive_column():
    for axle in ("front", "rear"):
        base = solver_curves(hardpoints_from_dict(_pitched(axle)), T3)
        same = solver_curves(hardpoints_from_dict(_pitched(axle, brakes="outboard", drive="inboard")), T3)
        for k in base:
            assert np.array_equal(base[k], same[k]), (axle, k)
        none = solver_curves(hardpoints_from_dict(_pitched(axle, drive="none")), T3)
        assert ("anti_squat_pct" if axle == "rear" else "anti_lift_drive_pct") not in none


# ---- MuJoCo side -----------------------------------------------------------------------------
def _analyze(tmp_path, doc: dict, travel=("-50", "60"), steps="6") -> tuple[int, Path]:
    import tomli_w

    from natsynth.cli import main

    f = tmp_path / "hp.toml"
    f.write_text(tomli_w.dumps(doc))
    rc = main(["analyze", str(f), "--travel", *travel, "--steps", steps, "--out", str(tmp_path / "o")])
    return rc, tmp_path / "o"


def _column(path: Path, col: str) -> np.ndarray:
    rows = csv.DictReader(ln for ln in path.read_text().splitlines() if not ln.startswith("#"))
    return np.array([float(r[col]) for r in rows])


def test_mujoco_carries_every_mount_body_as_the_closed_form(tmp_path, capsys):
    """MuJoCo's own columns for mounts on both A-arms (a Kabsch fit of the arm's three sites), the
    upright (of its sites) and a link (its two sites), against the parallelogram's closed form.
    (The parallelogram translates: its instant centres are at infinity, NaN on both sides, so only
    the mount columns are compared here.)"""
    import json

    rc, out = _analyze(tmp_path, _parallelogram())
    capsys.readouterr()
    t = _column(out / "curves_mujoco.csv", "travel_mm")
    want = _closed_form(t)
    rep = json.loads((out / "agreement.json").read_text())["agreement_compared"]
    for n in want:
        assert np.max(np.abs(_column(out / "curves_mujoco.csv", f"{n}_length_mm") - want[n])) < 1e-6, n
        assert rep[f"{n}_length_mm"] <= 1e-6 and rep[f"{n}_motion_ratio"] <= 1e-6, n


@pytest.mark.slow  # two whole analyze runs, ~4 s each: the default suite's budget; the fast tests
# hold the same columns to closed forms on the solver side, the parallelogram the MuJoCo mounts, and
# tests/test_hardpoints.py's analyze of the example every column's agreement
@pytest.mark.parametrize("vehicle", [{"axle": "rear", "brakes": "inboard", "drive": "outboard"},
                                     {"axle": "front", "brakes": "outboard", "drive": "inboard"}])
def test_mujoco_agrees_on_swing_arms_antis_and_mounts(tmp_path, capsys, vehicle):
    """The bundled double wishbone (spring, ARB drop link, damper) with a vehicle: every column, the
    swing arms and the anti percentages of the brake / drive layout among them, agrees <= 1e-6."""
    import json

    doc = tomllib.loads((EX / "double_wishbone.toml").read_text())
    doc["vehicle"] = {"wheelbase": 2600.0, "cg_height": 500.0, "brake_front_fraction": 0.6,
                      "drive_rear_fraction": 0.7, **vehicle}
    rc, out = _analyze(tmp_path, doc, ("-80", "80"), "5")
    assert rc == 0 and "AGREE" in capsys.readouterr().out
    rep = json.loads((out / "agreement.json").read_text())["agreement_compared"]
    cols = ["anti_lift_brake_pct", "anti_squat_pct"] if vehicle["axle"] == "rear" else ["anti_dive_pct",
                                                                                         "anti_lift_drive_pct"]
    for col in cols + ["fvsa_length_mm", "fvsa_angle_deg", "svsa_length_mm", "svsa_angle_deg", "spring_length_mm",
                       "spring_motion_ratio", "arb_link_length_mm", "arb_link_motion_ratio", "damper_length_mm",
                       "motion_ratio"]:
        assert rep[col] <= 1e-6, col


# ---- bad mounts: one line naming the field -------------------------------------------------------
def _with(**mount) -> dict:
    doc = _parallelogram()
    doc["mounts"]["m"] = {"kind": "spring", "chassis": "spring_top", "body": "spring_seat", "on": "lower_wishbone",
                          **mount}
    return doc


BAD = [
    ({"kind": "coil"}, "mounts.m.kind", "expected"),
    ({"chassis": "nowhere"}, "mounts.m.chassis", "unknown hardpoint 'nowhere'"),
    ({"body": "nowhere"}, "mounts.m.body", "unknown hardpoint 'nowhere'"),
    ({"on": "strut"}, "mounts.m.on", "'strut' is not a body of a double_wishbone"),
    ({"on": "trackrod"}, "mounts.m.body", "off the line of the link trackrod"),
    ({"chassis": "lower_wishbone_outboard"}, "mounts.m.chassis", "moves with the upright"),
    ({"body": "spring_top"}, "mounts.m.body", "to itself"),
    ({"extra": 1}, "mounts.m.extra", "unknown field"),
]


@pytest.mark.parametrize("mount,field,words", BAD, ids=[b[1] + ":" + b[2][:20] for b in BAD])
def test_a_bad_mount_is_one_line_naming_its_field(mount, field, words):
    with pytest.raises(SpecError) as e:
        hardpoints_from_dict(_with(**mount))
    assert e.value.field == field and words in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_bad_mount_tables():
    doc = _with()
    del doc["mounts"]["m"]["on"]
    with pytest.raises(SpecError, match="mounts.m.on: missing"):
        hardpoints_from_dict(doc)
    doc = _with()
    doc["mounts"]["Big"] = doc["mounts"].pop("m")
    with pytest.raises(SpecError, match="mounts.Big: a mount name is lowercase"):
        hardpoints_from_dict(doc)
    doc = _with()
    doc["mounts"]["damper"] = doc["mounts"].pop("m")
    doc["damper"] = {"top": "upper_top", "bottom": "lower_wishbone_outboard"}
    with pytest.raises(SpecError, match="mounts.damper: the .damper. table is the mount named damper"):
        hardpoints_from_dict(doc)
    # an A-arm on a MacPherson has no upper wishbone; a multilink has no A-arm at all
    mp = tomllib.loads((EX / "macpherson.toml").read_text())
    mp["mounts"]["spring"]["on"] = "upper_wishbone"
    with pytest.raises(SpecError, match="not a body of a macpherson; one of upright, lower_wishbone"):
        hardpoints_from_dict(mp)


def test_the_cli_says_a_bad_mount_in_one_line_and_exits_2(tmp_path, capsys):
    import tomli_w

    from natsynth.cli import main

    f = tmp_path / "bad.toml"
    f.write_text(tomli_w.dumps(_with(on="trackrod")))
    rc = main(["analyze", str(f), "--travel", "-10", "10", "--steps", "3", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert f"{f}: mounts.m.body:" in err
