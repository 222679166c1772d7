"""Offset MacPherson struts (issue 25, build item 4): the strut axis strut_bottom -> strut_top is a line
of the upright that need not pass through the lower ball joint; the top mount lies on it and slides
along it; the steering axis stays lower ball joint -> top mount.

References, none of them the natural-coordinate model: (i) an independent rigid-body sweep (upright
pose = wheel centre + rotation vector, scipy least_squares on rod lengths, the top mount's distance
from the rotated strut axis and the wheel-centre height) and the invariants of the solved poses;
(ii) hand-built equivalences derived below; (iii) the MJCF read back by MuJoCo. Plus the table
errors of the strut and of a misspelt point name (one line, the field, exit 2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.suspension import hardpoints as hp
from natsynth.synth.suspension.hardpoints import CENTRE, hardpoints_from_dict, load_hardpoints
from natsynth.synth.suspension.metrics import _sweep, solver_curves

from natsynth.cli import main

EX = Path(__file__).resolve().parent.parent / "examples" / "suspensions"
DATA = Path(__file__).resolve().parent / "data" / "suspensions"
TRAVEL = np.linspace(-0.08, 0.08, 9)   # m from design
LBJ = "lower_wishbone_outboard"


@pytest.fixture(scope="module")
def off():
    return load_hardpoints(EX / "macpherson_offset.toml")


def _line_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points p from the lines a-b (row-wise)."""
    u = (b - a) / np.linalg.norm(b - a, axis=-1, keepdims=True)
    return np.linalg.norm(np.cross(p - a, u), axis=-1)


def test_the_example_is_an_offset_strut_as_its_comment_says(off):
    P = {k: v * 1000 for k, v in off.points.items()}
    T, B = P["strut_top"], P["strut_bottom"]
    at_lbj = B + (T - B) * (P[LBJ][2] - B[2]) / (T[2] - B[2])   # the strut axis at the ball joint's height
    np.testing.assert_allclose(at_lbj - P[LBJ], [5.0, -20.0, 0.0], atol=1e-12)  # 20 mm in, 5 mm ahead
    kp, st = T - P[LBJ], T - B
    for d, front, side in ((kp, 17.1, 3.5), (st, 15.5, 4.0)):   # the comment's one-decimal angles
        assert abs(np.degrees(np.arctan2(-d[1], d[2])) - front) < 0.05
        assert abs(np.degrees(np.arctan2(-d[0], d[2])) - side) < 0.05
    assert off.strut_axis[0] == hp.STRUT_FOOT
    foot = off.strut_axis[1][hp.STRUT_FOOT]
    assert _line_distance(foot, off.points["strut_bottom"], off.points["strut_top"]) < 1e-15


# -- (i) kinematics independent of the natural-coordinate model ----------------------------------
def _rigid_sweep(h, travel: np.ndarray) -> dict[str, np.ndarray]:
    """Upright points per station from an independent model: unknowns = wheel centre and rotation
    vector of the upright; residuals = rod lengths minus design, the top mount's offset from the
    rotated strut axis (its cross product with the axis direction: 3 rows), wheel-centre height."""
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    P = h.points
    wc0 = P[CENTRE]
    names = h.upright_points
    local = {n: P[n] - wc0 for n in names}
    rods = [(P[c], local[u], np.linalg.norm(P[u] - P[c])) for _, c, u in h.rods]
    u0 = (P["strut_top"] - P["strut_bottom"]) / np.linalg.norm(P["strut_top"] - P["strut_bottom"])

    def res(x, z):
        R, c = Rotation.from_rotvec(x[3:]).as_matrix(), x[:3]
        r = [np.linalg.norm(c + R @ lu - pc) - L for pc, lu, L in rods]
        r += list(np.cross(P["strut_top"] - (c + R @ local["strut_bottom"]), R @ u0))
        return np.array(r + [c[2] - z])

    out = {n: [] for n in names}
    for order in (np.flatnonzero(travel >= 0), np.flatnonzero(travel < 0)[::-1]):
        x = np.concatenate([wc0, np.zeros(3)])
        for k in order:
            x = least_squares(res, x, args=(wc0[2] + travel[k],), xtol=1e-15, ftol=1e-15, gtol=1e-15).x
            R = Rotation.from_rotvec(x[3:]).as_matrix()
            for n in names:
                out[n].append((k, x[:3] + R @ local[n]))
    return {n: np.array([p for _, p in sorted(v, key=lambda e: e[0])]) for n, v in out.items()}


@pytest.mark.parametrize("mirror", [False, True])
def test_solver_poses_match_an_independent_rigid_body_sweep(off, tmp_path, mirror):
    if mirror:   # the right corner, built from the left table mirrored through y = 0
        f = tmp_path / "r.toml"
        text = (EX / "macpherson_offset.toml").read_text()
        f.write_text(text.replace('side = "left"', 'side = "left"\nmirror = true'))
        off = load_hardpoints(f)
        assert off.side == "right" and off.strut_axis[0] == hp.STRUT_FOOT
    c = _sweep(off, TRAVEL)
    ref = _rigid_sweep(off, TRAVEL)
    worst = max(float(np.abs(c[n] - ref[n]).max()) for n in off.upright_points)
    # least_squares stops at ~1e-13 m here (tolerances 1e-15 on metre-sized residuals)
    assert worst < 1e-9, worst   # m: 1e-6 mm


def test_invariants_of_the_offset_strut_along_the_sweep(off):
    c = _sweep(off, TRAVEL)
    top, bot, foot, lbj = c["strut_top"], c["strut_bottom"], c[hp.STRUT_FOOT], c[LBJ]
    # the top mount on the strut axis (strut_bottom -> its derived second point) at every station
    assert float(_line_distance(top, bot, foot).max()) < 1e-12   # m
    # the axis misses the ball joint by the design offset at every station (it is fixed in the upright)
    off0 = float(np.linalg.norm(off.points[LBJ] - off.strut_axis[1][hp.STRUT_FOOT]))
    assert off0 > 0.015
    np.testing.assert_allclose(_line_distance(lbj, bot, foot), off0, atol=1e-12)
    # the strut slides: the ball joint - top mount distance changes over the travel ...
    kp = np.linalg.norm(top - lbj, axis=1)
    assert kp.max() - kp.min() > 0.02
    # ... while the upright stays rigid: every pair of its points keeps its design distance
    names = off.upright_points + [hp.STRUT_FOOT]
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            d = np.linalg.norm(c[a] - c[b], axis=1)
            assert float(np.abs(d - d[0]).max()) < 1e-12, (a, b)
    # the steering axis is the ball joint -> top mount line, not the strut axis
    cur = solver_curves(off, TRAVEL)
    u = top - lbj
    np.testing.assert_allclose(cur["caster_deg"], np.degrees(np.arctan2(-u[:, 0], u[:, 2])), atol=1e-9)
    np.testing.assert_allclose(cur["kpi_deg"], np.degrees(np.arctan2(-u[:, 1], u[:, 2])), atol=1e-9)
    # scrub and trail: where the ball joint -> top mount line meets the ground plane at the contact
    # point's height (a line-plane intersection written here), measured from the contact point; the
    # strut axis meets the ground elsewhere (so the check tells the two axes apart)
    contact = np.stack([cur[f"contact_{a}_mm"] for a in "xyz"], axis=1) / 1000

    def ground(p, q):   # the line p -> q at z = the contact's height
        return p + (q - p) * ((contact[:, 2] - p[:, 2]) / (q[:, 2] - p[:, 2]))[:, None]

    g = ground(lbj, top)
    np.testing.assert_allclose(cur["scrub_radius_mm"], (contact[:, 1] - g[:, 1]) * 1000, atol=1e-9)
    np.testing.assert_allclose(cur["trail_mm"], (g[:, 0] - contact[:, 0]) * 1000, atol=1e-9)
    assert float(np.abs(ground(bot, top) - g).max()) > 0.010   # m: the strut axis is not the kingpin
    # the damper (top mount -> clamp) lies along the strut axis: its length is the slide along it
    np.testing.assert_allclose(cur["damper_length_mm"], np.linalg.norm(top - bot, axis=1) * 1000, atol=1e-9)


@pytest.mark.parametrize("suffix", [".yaml", ".csv", ".toml"])
def test_an_offset_table_round_trips_through_every_form(off, tmp_path, suffix):
    """The derived axis point is never written: each form reads back to the same points and model."""
    from natsynth.synth.suspension.hardpoints import model_dict, table_text

    f = tmp_path / f"t{suffix}"
    f.write_text(table_text(off, suffix))
    assert hp.STRUT_FOOT not in f.read_text()
    back = load_hardpoints(f)
    assert set(back.points) == set(off.points)
    for k, v in off.points.items():
        assert float(np.abs(back.points[k] - v).max()) < 1e-12, k   # m: the writers round to 1e-9 mm
    a, b = model_dict(off), model_dict(back)
    assert a["constraint"] == b["constraint"] and set(a["points"]) == set(b["points"])


# -- (ii) hand-built equivalences -----------------------------------------------------------------
def test_zero_offset_through_the_derived_point_equals_the_coincident_model(monkeypatch):
    """The bundled (coincident) strut built the offset way, its second axis point derived (the foot
    of the ball joint on the axis: the ball joint's own place, up to rounding), gives the coincident
    model's metrics: the two models hold the same line, so they have the same poses."""
    h = load_hardpoints(EX / "macpherson.toml")
    assert h.strut_axis == (LBJ, {})
    today = solver_curves(h, TRAVEL)
    monkeypatch.setattr(hp, "STRUT_COINCIDENT_M", -1.0)    # every strut derived its second point
    assert h.strut_axis[0] == hp.STRUT_FOOT
    derived = solver_curves(h, TRAVEL)
    for k, v in today.items():
        # 1e-12 (mm, deg) on the positions and angles; the instant centres, far from the wheel,
        # amplify rounding by their lever (as analyze's agreement scales them: IC_NOTE)
        # (the swing arms run from the contact point to those centres: their lengths with them)
        tol = 1e-12 if not k.startswith(("fvic", "svic", "fvsa", "svsa", "roll_centre")) and "per_m" not in k else 1e-9
        assert float(np.max(np.abs(derived[k] - v))) <= tol * max(1.0, float(np.max(np.abs(v)))), k


def _planar(strut_shift_y: float) -> dict:
    """A MacPherson whose upright turns about vehicle y only: the A-arm's pivot axis is along y
    (x 300, z 200), the track rod's inboard end on that axis and its outboard end on the upright's
    line through the ball joint along y, the strut vertical. Rods about one y axis and a vertical line
    admit the motion in the x-z plane, and the corner has one degree of freedom, so that is its motion
    (camber and toe stay constant: the spin axis is along y; the upright pitches).

    Derivation of the equivalence: the strut constraint is (T - g(b)) x R u = 0 (top mount T on the
    line through the clamp b along u, g the upright pose with rotation R). Shift the line in the
    upright by d and the top mount by the same d: (T + d - g(b) - R d) x R u = 0, which is the
    original one when R d = d, i.e. d along the rotation axis. Here that axis is y: a pure lateral
    offset of the vertical strut, top mount moved with it, gives the same upright poses (wheel path,
    camber, toe), exactly; the steering axis (ball joint -> moved top mount) is a different line."""
    s = strut_shift_y
    return {"architecture": "macpherson", "name": "planar",
            "hardpoints": {"lower_wishbone_inboard_front": [300, 400, 200],
                           "lower_wishbone_inboard_rear": [300, 600, 200],
                           LBJ: [0, 900, 200], "trackrod_inboard": [300, 200, 200],
                           "trackrod_outboard": [0, 800, 200],
                           "strut_top": [0, 900 + s, 850], "strut_bottom": [0, 900 + s, 450]},
            "spin_axis": {"inboard": [10, 800, 300], "outboard": [10, 950, 300]},
            "tyre": {"radius": 300}, "damper": {"top": "strut_top", "bottom": "strut_bottom"}}


def test_lateral_offset_of_a_vertical_strut_keeps_the_wheel_path():
    base = hardpoints_from_dict(_planar(0.0))
    shifted = hardpoints_from_dict(_planar(-20.0))
    assert base.strut_axis[0] == LBJ and shifted.strut_axis[0] == hp.STRUT_FOOT
    ca, cb = _sweep(base, TRAVEL), _sweep(shifted, TRAVEL)
    # the upright turns (about y) relative to its arm: the case is not a translation
    pitch = np.degrees(np.arctan2(ca["kx"][:, 2], ca["kx"][:, 0]))
    assert float(np.ptp(pitch)) > 1.0
    for n in base.upright_points + ["kx", "ky", "kz"]:
        shift = np.array([0.0, -0.020, 0.0]) if n == "strut_bottom" else 0.0   # R d = d: it stays shifted
        assert float(np.abs(ca[n] + shift - cb[n]).max()) < 1e-12, n    # m: the same poses
    a, b = solver_curves(base, TRAVEL), solver_curves(shifted, TRAVEL)
    same = ["camber_deg", "toe_deg", "wheel_centre_x_mm", "wheel_centre_y_mm", "wheel_centre_z_mm",
            "contact_x_mm", "contact_y_mm", "contact_z_mm", "half_track_change_mm", "damper_length_mm"]
    for k in same:
        assert float(np.max(np.abs(a[k] - b[k]))) < 1e-9, k   # mm, deg: two solves, each to ~1e-12
    assert float(np.max(np.abs(a["kpi_deg"] - b["kpi_deg"]))) > 1.0   # the steering axis moved


def test_moving_the_clamp_along_its_axis_changes_no_pose(off):
    """The axis is a line: strut_bottom anywhere on it gives the same kinematics (only the damper
    length shifts by the move)."""
    P = off.points
    u = (P["strut_top"] - P["strut_bottom"]) / np.linalg.norm(P["strut_top"] - P["strut_bottom"])
    moved = off.moved({"strut_bottom": -0.05 * u})
    a, b = solver_curves(off, TRAVEL), solver_curves(moved, TRAVEL)
    for k in ("camber_deg", "toe_deg", "wheel_centre_y_mm", "contact_y_mm", "caster_deg", "kpi_deg"):
        assert float(np.max(np.abs(a[k] - b[k]))) < 1e-9, k
    np.testing.assert_allclose(b["damper_length_mm"] - a["damper_length_mm"], 50.0, atol=1e-9)


# -- (iii) MJCF: the slide axis is the strut axis -------------------------------------------------
def test_mjcf_slides_along_the_strut_axis_and_mujoco_follows(off, tmp_path):
    import mujoco
    from natsynth.mjcf_export import export_mjcf
    from natsynth.synth.analysis.kinematics import Analysis, Drive
    from natsynth.synth.suspension.hardpoints import build_model, design_pose
    from natsynth.validate import sweep
    from natsynth.validate.settle import SettleOptions

    model = build_model(off)
    design, pose = {k: v.value for k, v in model.design.items()}, design_pose(model)
    f = tmp_path / "m.xml"
    f.write_text(export_mjcf(model, design, pose))
    m = mujoco.MjModel.from_xml_path(str(f))
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "strut@strut_top")
    slide = m.body_jntadr[b] + 1
    assert m.jnt_type[slide] == mujoco.mjtJoint.mjJNT_SLIDE
    P = off.points
    strut = (P["strut_bottom"] - P["strut_top"]) / np.linalg.norm(P["strut_bottom"] - P["strut_top"])
    kingpin = (P[LBJ] - P["strut_top"]) / np.linalg.norm(P[LBJ] - P["strut_top"])
    np.testing.assert_allclose(m.jnt_axis[slide], strut, atol=1e-12)   # read back from MuJoCo's model
    assert np.degrees(np.arccos(kingpin @ strut)) > 1.0                 # ... which is not the kingpin
    z0 = pose[CENTRE][2]
    meas = sweep(f, values=z0 + TRAVEL, sites=["strut_bottom", LBJ], warn=False, settle=SettleOptions(tol=1e-13))
    assert meas.ok, meas.messages
    sw = Analysis(model, design, pose, Drive.from_meta(model.meta["drive"])).sweep(z0 + TRAVEL)
    for n in ("strut_bottom", LBJ):
        assert float(np.abs(meas.path(n) - np.array([q[n] for q in sw.coordinates])).max()) < 1e-9
    # the slide is the damper's length change along the strut axis
    length = np.linalg.norm(meas.path("strut_bottom") - P["strut_top"], axis=1)
    change = length - np.linalg.norm(P["strut_bottom"] - P["strut_top"])
    assert float(np.abs(meas.qpos[:, m.jnt_qposadr[slide]] - change).max()) < 1e-9


# -- table errors: one line naming the field ----------------------------------------------------
def _run(tmp_path, capsys, name: str, text: str) -> str:
    f = tmp_path / name
    f.write_text(text)
    rc = main(["analyze", str(f), "--travel", "-50", "50", "--steps", "3", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and "Traceback" not in err, err
    assert err.startswith(f"natsynth: error: {f}: "), err
    return err


MISSPELT = "unknown hardpoint name 'lower_wishbone_outbord': did you mean 'lower_wishbone_outboard'?"


@pytest.mark.parametrize("src,field", [
    (EX / "macpherson.toml", "hardpoints.lower_wishbone_outbord"),
    (DATA / "macpherson.csv", "line 18, lower_wishbone_outbord"),
    (DATA / "macpherson.yaml", "rods[0].upright_point_name"),
])
def test_a_misspelt_point_is_unknown_with_the_nearest_name(tmp_path, capsys, src, field):
    text = src.read_text()
    assert "lower_wishbone_outboard" in text
    text = text.replace("lower_wishbone_outboard", "lower_wishbone_outbord", 1)
    err = _run(tmp_path, capsys, f"hp{src.suffix}", text)
    assert f"{field}: {MISSPELT}" in err and "missing" not in err, err


def test_a_yaml_extra_point_misspelt_is_named_under_points(tmp_path, capsys):
    text = (DATA / "macpherson.yaml").read_text().replace("\npoints:\n", "\npoints:\n  trackrod_outbord: [1, 2, 3]\n")
    assert "trackrod_outbord" in text
    err = _run(tmp_path, capsys, "hp.yaml", text)
    assert ("points.trackrod_outbord: unknown hardpoint name 'trackrod_outbord': did you mean "
            "'trackrod_outboard'?") in err


@pytest.mark.parametrize("old,new,want", [
    ("strut_bottom                 = [-10.75, 817, 427.5]", "strut_bottom = [-40, 700, 850.5]",
     "hardpoints.strut_bottom: is 0.5 mm from strut_top"),
    ("strut_bottom                 = [-10.75, 817, 427.5]", "strut_bottom = [-10.75, 817, 900]",
     "hardpoints.strut_top: (z 850 mm) is not above strut_bottom (z 900 mm)"),
    ("strut_bottom", "strut_axis_foot", "hardpoints.strut_axis_foot: is derived"),
])
def test_strut_errors_name_the_wrong_field(tmp_path, capsys, old, new, want):
    text = (EX / "macpherson_offset.toml").read_text()
    assert old in text
    err = _run(tmp_path, capsys, "hp.toml", text.replace(old, new))
    assert want in err, err


def test_a_clamp_at_the_ball_joints_level_on_its_axis_is_refused(tmp_path, capsys, off):
    """The strut axis' two upright points are the clamp and the ball joint's foot on the axis: a
    clamp 0.5 mm from that foot leaves the axis without a direction in the upright."""
    P = off.points
    u = (P["strut_top"] - P["strut_bottom"]) / np.linalg.norm(P["strut_top"] - P["strut_bottom"])
    b = (off.strut_axis[1][hp.STRUT_FOOT] + 0.0005 * u) * 1000
    text = (EX / "macpherson_offset.toml").read_text().replace(
        "[-10.75, 817, 427.5]", "[" + ", ".join(repr(float(x)) for x in b) + "]")
    err = _run(tmp_path, capsys, "hp.toml", text)
    assert "hardpoints.strut_bottom: is 0.5 mm along the strut axis from the lower ball joint's level" in err, err


def test_a_coincident_table_builds_the_model_it_built_before():
    """The strut constraint of a coincident table is the one written before offset struts (the ball
    joint as the axis' second point, no derived point): the same model, so the same numbers bit for
    bit (the bundled analyze CSVs were compared byte for byte when this changed)."""
    from natsynth.synth.suspension.hardpoints import model_dict

    doc = model_dict(load_hardpoints(EX / "macpherson.toml"))
    (strut,) = [c for c in doc["constraint"] if c["label"] == "strut_axis"]
    assert strut == {"kind": "collinear", "label": "strut_axis", "a": [LBJ, "strut_bottom"],
                     "b": [LBJ, "strut_top"], "rows": ["x", "y"]}
    assert hp.STRUT_FOOT not in doc["points"]


@pytest.mark.slow   # a whole analyze run (~4 s); the fast MuJoCo check is test_mjcf_slides_along_...
def test_analyze_the_offset_example_agrees_with_mujoco_on_every_column(tmp_path, capsys):
    import json

    out = tmp_path / "o"
    rc = main(["analyze", str(EX / "macpherson_offset.toml"), "--travel", "-80", "80", "--steps", "9",
               "--rack", "-20", "20", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    a = json.loads((out / "agreement.json").read_text())
    assert a["agree"] and {"damper_length_mm", "motion_ratio"} <= set(a["agreement_max_abs"])
    # every column within 1e-6 (mm, deg) as compared (the verdict); every one but the instant centres
    # also as measured: an instant centre d away (tens to hundreds of metres here, in the side view)
    # moves by d^2 x the angular-velocity difference, so it is compared at a 1 m lever (IC_NOTE)
    assert max(a["agreement_compared"].values()) <= 1e-6
    # (the swing arms end at those centres: their lengths with them)
    raw = {k: v for k, v in a["agreement_max_abs"].items() if not k.startswith(("fvic", "svic", "fvsa", "svsa"))}
    worst = max(raw.items(), key=lambda kv: kv[1])
    assert worst[1] <= 1e-6, worst
    assert max(a["steer_agreement_max_abs"].values()) <= 1e-6
