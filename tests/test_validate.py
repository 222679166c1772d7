"""validate: MuJoCo sweeps measured against numbers computed here independently of MuJoCo.

Every model is hand-written MJCF (no mjcf_export, no synth; the four-bar's template is
tests/fourbar_mjcf.py's, shared with the sweep-continuation tests): a planar four-bar
(crank hinge drive, connect loop closure) checked against the closed-form position analysis, a
five-rod suspension knuckle (slides + ball joint, rods as tendon equalities) checked against a
scipy solve of the rod equations, plus crafted failures (conflicting equalities, a branch jump).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest
from fourbar_mjcf import OPTION, ROCKER_OUTPUT, _f, four_bar_mjcf
from natsynth.validate import (
    SettleOptions,
    SweepFailure,
    SweepWarning,
    WheelSpec,
    assert_matches_golden,
    camber_toe_deg,
    compare_to_golden,
    read_curves,
    sweep,
    write_curves,
)
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from natsynth import validate

# ---- planar four-bar ---------------------------------------------------------------------------

A = np.array([0.0, 0.0])             # at the origin, B on +x: the frame of fourbar_mjcf.four_bar_mjcf
B = np.array([0.4, 0.0])
LA, LB, LC = 0.1, 0.35, 0.3          # crank, coupler, rocker (Grashof crank-rocker: 0.1+0.4 < 0.35+0.3)
XI, ETA = 0.15, 0.08                 # coupler point 3 in the coupler frame (along 1->2, left normal)
TH0 = math.radians(60.0)             # design crank angle


def fourbar_closed_form(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points 1, 2, 3 for crank angles ``theta`` (rad), upper (open) assembly."""
    th = np.asarray(theta, float)
    p1 = A + LA * np.stack([np.cos(th), np.sin(th)], -1)
    d = B - p1
    dn = np.linalg.norm(d, axis=-1, keepdims=True)
    u = d / dn
    along = (LB**2 - LC**2 + dn**2) / (2 * dn)
    h = np.sqrt(LB**2 - along**2)
    perp = np.stack([-u[..., 1], u[..., 0]], -1)
    p2 = p1 + along * u + h * perp
    e = (p2 - p1) / LB
    en = np.stack([-e[..., 1], e[..., 0]], -1)
    p3 = p1 + XI * e + ETA * en
    return p1, p2, p3


def fourbar_xml(drive_range: tuple[float, float] | None = None) -> str:
    p1, p2, p3 = fourbar_closed_form(TH0)
    custom = ""
    if drive_range is not None:
        custom = (f'<numeric name="natsynth:drive_range" data="{_f(drive_range)}"/>'
                  '<text name="natsynth:format" data="natsynth-mjcf 1"/>' + ROCKER_OUTPUT)
    return four_bar_mjcf(p1, p2, float(B[0]), TH0, coupler_sites=f'<site name="3" pos="{_f(np.append(p3 - p1, 0))}"/>',
                         custom=custom)


@pytest.fixture
def fourbar_path(tmp_path):
    p = tmp_path / "fourbar.xml"
    p.write_text(fourbar_xml())
    return p


def test_fourbar_full_turn_matches_closed_form(fourbar_path):
    vals = TH0 + np.linspace(0.0, 2 * math.pi, 181)
    r = sweep(fourbar_path, values=vals, sites=["1", "2", "3"], angles={"rocker": ("B", "2")})
    assert r.ok, r.summary()
    assert r.settled.all() and r.steps.max() <= 20
    p1, p2, p3 = fourbar_closed_form(vals)
    for name, p in (("1", p1), ("2", p2), ("3", p3)):
        got = r.path(name)
        assert np.max(np.abs(got[:, :2] - p)) < 1e-9, name
        assert np.max(np.abs(got[:, 2])) < 1e-12
    # the drive's actual value is qpos, absolute (ref = design angle)
    assert np.max(np.abs(r.drive_actual - vals)) < 1e-9
    assert r.eq_violation.max() < 1e-9
    want = np.degrees(np.unwrap(np.arctan2(p2[:, 1] - B[1], p2[:, 0] - B[0])))
    assert np.max(np.abs(r.angles["rocker"] - want)) < 1e-7
    c = r.curves(1.0, "m")
    assert list(c)[:2] == ["drive_deg", "rocker_deg"]
    assert np.allclose(c["drive_deg"], np.degrees(vals))
    assert np.allclose(c["3_y_m"], p3[:, 1], atol=1e-9)


def test_fourbar_default_range_and_outputs_from_metadata(tmp_path):
    p = tmp_path / "fb.xml"
    p.write_text(fourbar_xml(drive_range=(0.0, math.pi)))
    r = sweep(p)
    assert r.ok, r.summary()
    assert r.values[0] == 0.0 and r.values[-1] == pytest.approx(math.pi)
    assert len(r.values) == 91                      # 2° per point for a crank
    assert "rocker" in r.angles and r.angle_segments["rocker"] == ("B", "2")
    # the design pose (60°) is inside the range: the sweep runs outward from it, no approach
    assert r.approach_steps == 0
    # a range that does not contain the design pose is reached by continuation from it
    r2 = sweep(p, values=np.linspace(math.pi, 1.5 * math.pi, 10))
    assert r2.ok and r2.approach_steps > 0
    _, p2b, _ = fourbar_closed_form(r2.values)
    assert np.max(np.abs(r2.path("2")[:, :2] - p2b)) < 1e-9
    _, p2, _ = fourbar_closed_form(r.values)
    assert np.max(np.abs(r.path("2")[:, :2] - p2)) < 1e-9
    # every named site is measured when no list is given and there is no natsynth:points
    assert set(r.sites) >= {"A", "B", "1", "2", "3", "2:coupler"}


def test_mjmodel_input_is_not_modified(fourbar_path):
    m = mujoco.MjModel.from_xml_path(str(fourbar_path))
    before = (m.eq_data.copy(), m.opt.timestep, m.eq_solref.copy())
    r = sweep(m, values=TH0 + np.linspace(0, 0.5, 6), sites=["3"])
    assert r.ok
    assert np.array_equal(m.eq_data, before[0]) and m.opt.timestep == before[1]
    assert r.source == "<MjModel>"


# ---- spatial suspension knuckle -----------------------------------------------------------------

C0 = np.array([0.0, 0.75, 0.30])      # wheel centre, design pose (m)
RODS = [((0.10, 0.35, 0.50), (0.02, 0.65, 0.48)),
        ((-0.15, 0.38, 0.48), (-0.02, 0.66, 0.47)),
        ((0.20, 0.30, 0.15), (0.03, 0.70, 0.12)),
        ((-0.25, 0.32, 0.16), (-0.03, 0.71, 0.13)),
        ((0.15, 0.30, 0.25), (0.14, 0.68, 0.22))]
W0 = C0 - np.array([0.0, 0.1, 0.0])  # axis point, inboard


def suspension_xml(drive_eq: bool = True, extra_eq: str = "", metadata: bool = True,
                   mirror: bool = False) -> str:
    s = np.array([1.0, -1.0, 1.0]) if mirror else np.ones(3)
    c0, w0 = C0 * s, W0 * s
    rods = [(np.array(h) * s, np.array(k) * s) for h, k in RODS]
    ch = "".join(f'<site name="H{i}" pos="{_f(h)}"/>' for i, (h, _) in enumerate(rods))
    kn = "".join(f'<site name="K{i}" pos="{_f(k - c0)}"/>' for i, (_, k) in enumerate(rods))
    ten = "".join(f'<spatial name="rod{i}"><site site="H{i}"/><site site="K{i}"/></spatial>'
                  for i in range(5))
    eqs = "".join(f'<tendon name="rod:{i}" tendon1="rod{i}"/>' for i in range(5))
    dr = '<joint name="drive" joint1="drive"/>' if drive_eq else ""
    md = ""
    if metadata:
        md = ('<custom><text name="natsynth:length_unit" data="m"/>'
              '<text name="natsynth:wheel" data="{}"/><tuple name="natsynth:wheel">'
              '<element objtype="site" objname="C"/><element objtype="site" objname="W"/></tuple>'
              '<tuple name="natsynth:points"><element objtype="site" objname="C"/>'
              '<element objtype="site" objname="K0"/></tuple></custom>').format("right" if mirror else "left")
    return f"""<mujoco model="knuckle"><compiler angle="radian"/>{OPTION}
<worldbody>{ch}
  <body name="knuckle" pos="{_f(c0)}">
    <joint name="knuckle:slide_x" type="slide" axis="1 0 0"/>
    <joint name="knuckle:slide_y" type="slide" axis="0 1 0"/>
    <joint name="drive" type="slide" axis="0 0 1" ref="{float(c0[2])!r}"/>
    <joint name="knuckle:ball" type="ball"/>
    <geom type="sphere" size="0.05" mass="5"/>{kn}
    <site name="C" pos="0 0 0"/><site name="W" pos="{_f(w0 - c0)}"/>
  </body>
</worldbody>
<tendon>{ten}</tendon>
<equality>{eqs}{dr}{extra_eq}</equality>{md}
</mujoco>"""


def knuckle_independent(z_values: np.ndarray, mirror: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Wheel centre and axis point solved from the five rod lengths with scipy (not MuJoCo)."""
    s = np.array([1.0, -1.0, 1.0]) if mirror else np.ones(3)
    c0, w0 = C0 * s, W0 * s
    h = np.array([r[0] for r in RODS]) * s
    k = np.array([r[1] for r in RODS]) * s
    lengths = np.linalg.norm(k - h, axis=1)
    x = np.zeros(6)
    cs, ws = [], []

    def res(x, z):
        R = Rotation.from_rotvec(x[3:]).as_matrix()
        c = c0 + x[:3]
        kk = c + (k - c0) @ R.T
        return np.append(np.linalg.norm(kk - h, axis=1) - lengths, c[2] - z)

    for z in z_values:
        x = least_squares(res, x, args=(z,), xtol=1e-15, ftol=1e-15, gtol=1e-15).x
        R = Rotation.from_rotvec(x[3:]).as_matrix()
        cs.append(c0 + x[:3])
        ws.append(c0 + x[:3] + R @ (w0 - c0))
    return np.array(cs), np.array(ws)


@pytest.fixture
def susp_path(tmp_path):
    p = tmp_path / "knuckle.xml"
    p.write_text(suspension_xml())
    return p


def test_suspension_default_travel_matches_independent_solution(susp_path):
    r = sweep(susp_path)                       # wheel from metadata, ±100 mm default travel
    assert r.ok, r.summary()
    assert r.wheel is not None and r.wheel.side == "left"
    assert r.values[0] == pytest.approx(0.2) and r.values[-1] == pytest.approx(0.4) and len(r.values) == 41
    assert r.sites[:2] == ["C", "K0"] and "W" in r.sites          # natsynth:points, then the wheel sites
    c, w = knuckle_independent(r.values)
    assert np.max(np.abs(r.path("C") - c)) < 1e-9
    assert np.max(np.abs(r.path("W") - w)) < 1e-9
    cam, toe = camber_toe_deg(c, w, "left")
    assert np.max(np.abs(r.wheel.camber_deg - cam)) < 1e-6
    assert np.max(np.abs(r.wheel.toe_deg - toe)) < 1e-6
    assert np.max(np.abs(r.wheel.vertical - (r.values - 0.3))) < 1e-9
    assert np.max(np.abs(r.wheel.lateral - (c[:, 1] - C0[1]))) < 1e-9
    assert np.max(np.abs(r.wheel.longitudinal - c[:, 0])) < 1e-9
    # design pose: zero camber, zero toe, zero displacement
    i0 = int(np.argmin(np.abs(r.values - 0.3)))
    assert abs(r.wheel.camber_deg[i0]) < 1e-9 and abs(r.wheel.toe_deg[i0]) < 1e-9
    assert r.eq_violation.max() < 1e-9 and np.abs(r.drive_error).max() < 1e-9
    assert r.steps.max() <= 12                 # notes: 6-8 steps a point; predictor makes it fewer
    cols = list(r.curves())
    assert cols[:6] == ["travel_mm", "camber_deg", "toe_deg", "lateral_mm", "longitudinal_mm", "vertical_mm"]
    d = r.to_dict()
    import json
    json.dumps(d)
    assert d["ok"] and d["wheel"]["side"] == "left" and len(d["steps"]) == 41


def test_right_wheel_mirror_gives_same_camber_and_toe(tmp_path):
    pl, pr = tmp_path / "l.xml", tmp_path / "r.xml"
    pl.write_text(suspension_xml())
    pr.write_text(suspension_xml(mirror=True))
    rl, rr = sweep(pl), sweep(pr)
    assert rl.ok and rr.ok and rr.wheel.side == "right"
    # the mirror image has the same camber and toe (signs are defined outboard / toe-in)
    assert np.max(np.abs(rl.wheel.camber_deg - rr.wheel.camber_deg)) < 1e-7
    assert np.max(np.abs(rl.wheel.toe_deg - rr.wheel.toe_deg)) < 1e-7
    assert np.max(np.abs(rl.wheel.lateral + rr.wheel.lateral)) < 1e-9       # plain ISO y
    assert np.max(np.abs(rl.wheel.camber_deg)) > 0.3                         # not a trivial comparison


def test_bare_joint_drive_gets_an_equality(tmp_path, susp_path):
    p = tmp_path / "bare.xml"
    p.write_text(suspension_xml(drive_eq=False))
    vals = 0.3 + np.linspace(-0.05, 0.05, 11)
    r = sweep(p, drive="drive", values=vals)
    assert r.ok and r.drive.added
    ref = sweep(susp_path, values=vals)
    assert np.max(np.abs(r.paths[:, :2] - ref.paths[:, :2])) < 1e-10
    with pytest.raises(ValueError, match="no joint equality"):
        sweep(mujoco.MjModel.from_xml_path(str(p)), drive="drive", values=vals)
    with pytest.raises(ValueError, match="no equality or joint"):
        sweep(susp_path, drive="nope", values=vals)


# ---- sign conventions on a known tilted axis ------------------------------------------------------

def tilted_xml(side: str, camber_deg: float, toe_deg: float) -> tuple[str, dict]:
    """A wheel on a driven z slide with a known axis; also 'top' and 'front' sites on the wheel."""
    sy = 1.0 if side == "left" else -1.0
    cb, tb = math.radians(camber_deg), math.radians(toe_deg)
    # outboard axis: tilted down by camber, turned forward by toe-in (both sides)
    a = np.array([math.sin(tb) * math.cos(cb), sy * math.cos(tb) * math.cos(cb), -math.sin(cb)])
    up = np.array([0.0, 0.0, 1.0])
    top = up - (up @ a) * a
    top /= np.linalg.norm(top)
    front = np.cross(a, top) * sy      # in the wheel plane, towards +x
    c = np.array([0.1, 0.8 * sy, 0.3])
    sites = {"C": c, "W": c - 0.1 * a, "top": c + 0.3 * top, "front": c + 0.3 * front}
    body = "".join(f'<site name="{k}" pos="{_f(v - c)}"/>' for k, v in sites.items())
    xml = f"""<mujoco>{OPTION}<worldbody><body pos="{_f(c)}">
<joint name="z" type="slide" axis="0 0 1"/><geom type="sphere" size="0.05" mass="1"/>{body}</body>
</worldbody><equality><joint name="lift" joint1="z"/></equality></mujoco>"""
    return xml, sites


@pytest.mark.parametrize("side", ["left", "right"])
def test_camber_and_toe_signs_on_a_known_axis(tmp_path, side):
    xml, sites = tilted_xml(side, camber_deg=2.0, toe_deg=0.5)
    p = tmp_path / "tilt.xml"
    p.write_text(xml)
    r = sweep(p, drive="lift", values=[-0.01, 0.0, 0.01], sites=["top", "front"], wheel=WheelSpec("C", "W"))
    assert r.ok and r.wheel.side == side
    assert np.allclose(r.wheel.camber_deg, 2.0, atol=1e-9)
    assert np.allclose(r.wheel.toe_deg, 0.5, atol=1e-9)
    # independent meaning of the signs: the top leans outboard, the front points inboard
    c = r.path("C")[1]
    outboard = 1.0 if side == "left" else -1.0
    assert (r.path("top")[1, 1] - c[1]) * outboard > 0
    assert (r.path("front")[1, 1] - c[1]) * outboard < 0
    assert r.path("front")[1, 0] > c[0]
    assert np.allclose(r.wheel.vertical, [-0.01, 0.0, 0.01], atol=1e-12)


def test_camber_toe_formula_direct():
    c = np.array([0.0, 1.0, 0.0])
    cam, toe = camber_toe_deg(c, c - [0.0, 1.0, math.tan(math.radians(-3.0))], "left")
    assert cam == pytest.approx(3.0) and toe == pytest.approx(0.0)
    cam, toe = camber_toe_deg(-c, -c + [0.0, 1.0, math.tan(math.radians(3.0))], "right")
    assert cam == pytest.approx(3.0)
    with pytest.raises(ValueError):
        camber_toe_deg(c, c, "middle")


# ---- loud failures ---------------------------------------------------------------------------

def test_impossible_equality_is_reported_not_settled(tmp_path):
    p = tmp_path / "bad.xml"
    # a second equality holds the drive joint 10 mm away from the drive's own target: impossible
    p.write_text(suspension_xml(extra_eq='<joint name="conflict" joint1="drive" polycoef="0.01 0 0 0 0"/>'))
    opt = SettleOptions(max_steps=60)
    with pytest.warns(SweepWarning, match="not settled"):
        r = sweep(p, values=[0.3, 0.29], settle=opt)
    assert not r.ok and not r.settled.any()
    assert (r.steps == 60).all()
    assert any("not settled" in m for m in r.messages)
    with pytest.raises(SweepFailure, match="not settled"):
        sweep(p, values=[0.3, 0.29], settle=opt, strict=True)
    with pytest.raises(SweepFailure):
        r.raise_if_failed()
    import json
    d = r.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["ok"] is False and d["messages"] and d["settled"] == [False, False]


def test_past_the_limit_of_the_rods_is_not_settled(susp_path):
    # the rods cannot lift the knuckle 0.25 m: MuJoCo cannot satisfy them, which must not pass silently
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SweepWarning)
        r = sweep(susp_path, values=0.3 + np.linspace(0.0, 0.6, 25), settle=SettleOptions(max_steps=80))
    assert r.settled[0] and not r.settled[-1] and not r.ok


CUBIC = f"""<mujoco model="cubic">{OPTION}<worldbody>
<body name="p"><joint name="sx" type="slide" axis="1 0 0"/><joint name="drive" type="slide" axis="0 1 0"/>
<geom type="sphere" size="0.01" mass="1"/><site name="P"/></body></worldbody>
<equality><joint name="drive" joint1="drive"/>
<joint name="cubic" joint1="drive" joint2="sx" polycoef="0 -3 0 100 0"/></equality></mujoco>"""


def test_the_end_of_a_branch_is_a_limit_position_not_a_jump(tmp_path):
    # y = -3x + 100x³ with y driven: the middle branch (through x = 0) ends at y = 0.2, x = -0.1;
    # beyond it MuJoCo could only settle on the right branch (x ≈ 0.2), a jump of ~0.3 m. The walk
    # refuses that step, locates the fold and leaves the stations beyond it unreached
    p = tmp_path / "cubic.xml"
    p.write_text(CUBIC)
    vals = np.linspace(0.0, 0.285, 31)
    with pytest.warns(SweepWarning, match="limit position at 0.2"):
        r = sweep(p, values=vals, sites=["P"])
    assert not r.ok and not r.branch_jumps
    beyond = vals > 0.2
    assert not r.reached[beyond].any() and r.reached[~beyond].all() and r.settled[~beyond].all()
    assert np.isnan(r.path("P")[beyond]).all()
    x = r.path("P")[~beyond, 0]
    assert (x > -0.1 - 1e-6).all() and (x < 1e-9).all()        # the middle branch throughout
    assert sum("limit position" in m for m in r.messages) == 1, r.messages
    # before the end of the branch the same model is a clean sweep
    r2 = sweep(p, values=np.linspace(0.0, 0.19, 31), sites=["P"])
    assert r2.ok and not r2.branch_jumps
    assert np.allclose(-3 * r2.path("P")[:, 0] + 100 * r2.path("P")[:, 0] ** 3, r2.values, atol=1e-9)


def test_branch_jump_detector_on_synthetic_paths():
    v = np.linspace(0, 1, 21)
    smooth = np.stack([np.cos(v), np.sin(v), 0 * v], -1)[:, None, :]
    assert validate.detect_branch_jumps(v, smooth) == []
    jumped = smooth.copy()
    jumped[12:, 0, 1] += 0.5
    assert validate.detect_branch_jumps(v, jumped) == [12]
    # a non-uniform drive grid is not a jump: the rate per unit drive is what is compared
    v2 = np.concatenate([np.linspace(0, 0.5, 11), np.linspace(0.6, 1.0, 3)])
    p2 = np.stack([v2, 0 * v2, 0 * v2], -1)[:, None, :]
    assert validate.detect_branch_jumps(v2, p2) == []
    # stationary sites with rounding noise are never jumps
    noise = 1e-13 * np.random.default_rng(0).standard_normal((21, 1, 3))
    assert validate.detect_branch_jumps(v, noise) == []


# ---- golden curves -----------------------------------------------------------------------------

TOL = {"camber_deg": 1e-6, "toe_deg": 1e-6, "lateral_mm": 1e-6, "longitudinal_mm": 1e-6}
GOLD_COLS = ["travel_mm", "camber_deg", "toe_deg", "lateral_mm", "longitudinal_mm"]


def test_golden_round_trip_and_moved_curve(tmp_path, susp_path):
    r = sweep(susp_path)
    g = tmp_path / "golden" / "knuckle.csv"
    r.to_csv(g, columns=GOLD_COLS)
    text = g.read_text().splitlines()
    assert text[0] == ",".join(GOLD_COLS)    # the header row first: no comment line (pandas, genfromtxt)
    side = validate.tables.read_sidecar(g)   # what made it: in knuckle.csv.json
    assert side["about"].startswith("natsynth validate curves; source=") and "mujoco=" in side["about"]
    assert side["columns"] == GOLD_COLS and side["rows"] == len(text) - 1
    back = read_curves(g)
    assert list(back.columns) == GOLD_COLS and back.abscissa == "travel_mm"
    c = r.curves()
    for k in GOLD_COLS:
        assert np.allclose(back[k], c[k], rtol=1e-14, atol=1e-12)
    rep = assert_matches_golden(r, g, TOL)
    assert rep.passed and not rep.interpolated
    assert "PASS" in rep.text()

    # move toe by +0.05° over travel > 50 mm: fails, says where and by how much
    moved = {k: back[k].copy() for k in GOLD_COLS}
    moved["toe_deg"][moved["travel_mm"] > 50] += 0.05
    gm = tmp_path / "moved.csv"
    write_curves(gm, moved, provenance="test: toe moved")
    rep = compare_to_golden(r, gm, TOL)
    assert not rep.passed
    (toe,) = rep.failed()
    assert toe.name == "toe_deg" and toe.max_abs_diff == pytest.approx(0.05, abs=1e-9)
    assert toe.at > 50 and toe.n_over == int(np.sum(moved["travel_mm"] > 50))
    txt = rep.text()
    assert "FAIL" in txt and "toe_deg" in txt and "camber_deg" in txt and "0.05" in txt
    with pytest.raises(AssertionError) as ei:
        assert_matches_golden(r, gm, TOL)
    assert "toe_deg" in str(ei.value) and "worst points" in str(ei.value)
    assert rep.to_dict()["quantities"][1]["passed"] is False


def test_golden_on_other_grid_missing_columns_and_failed_sweep(tmp_path, susp_path):
    r = sweep(susp_path)
    c = r.curves()
    g = tmp_path / "coarse.csv"
    write_curves(g, {k: c[k][::4] for k in GOLD_COLS})
    rep = compare_to_golden(r, g, {"*": 1e-9})
    assert rep.passed and rep.interpolated and {q.name for q in rep.quantities} == set(GOLD_COLS[1:])
    # a tolerance for a quantity the golden lacks is a mistake in the call, not a pass or a FAIL
    with pytest.raises(validate.ToleranceError, match="bump_steer_deg.*not a column of the golden"):
        compare_to_golden(r, g, {"camber_deg": 1e-6, "bump_steer_deg": 1.0})
    # a quantity the measurement lacks fails
    rep = compare_to_golden({k: c[k] for k in GOLD_COLS if k != "toe_deg"}, g, {"toe_deg": 1.0})
    assert not rep.passed and "not measured" in rep.text()
    # a sweep that failed fails the comparison whatever its numbers
    r.messages.append("point 3: not settled (test)")
    rep = compare_to_golden(r, g, {"camber_deg": 1.0})
    assert not rep.passed and "not settled" in rep.text()
    # a golden range that the measurement does not cover
    wide = {k: c[k].copy() for k in GOLD_COLS}
    wide["travel_mm"] = wide["travel_mm"] * 2
    gw = tmp_path / "wide.csv"
    write_curves(gw, wide)
    r.messages.clear()
    rep = compare_to_golden(r, gw, {"camber_deg": 1.0})
    assert not rep.passed and "outside the measured range" in rep.text()


def test_throughput_is_reported(susp_path):
    r = sweep(susp_path, values=0.3 + np.linspace(-0.1, 0.1, 401))
    # reported, not timed: a speed threshold in a unit test fails on a shared, busy machine (the
    # throughput targets live in benchmarks/)
    assert r.ok and np.isfinite(r.points_per_s) and r.points_per_s > 0
    assert "points/s" in r.summary()


# ---- robustness of the API -----------------------------------------------------------------------

def test_non_monotonic_sweep_and_reused_sweeper(susp_path):
    vals = np.concatenate([np.linspace(0.3, 0.35, 11), np.linspace(0.35, 0.25, 21)[1:]])
    r = sweep(susp_path, values=vals)
    assert r.ok, r.summary()
    c, _ = knuckle_independent(vals)
    assert np.max(np.abs(r.path("C") - c)) < 1e-9
    sw = validate.Sweeper(susp_path)
    a, b = sw.run(vals), sw.run(vals)
    assert np.array_equal(a.paths, b.paths) and np.array_equal(a.steps, b.steps)   # runs are independent


# validate's imports (never synth, the exporter or the app; no cycle) are the contract of
# pyproject's [tool.importlinter], checked by tests/test_layers.py and by lint-imports in CI


# ---- our exported files (mjcf_export + synth used only to make the files and reference sweeps) -----

def _exporter():
    mjcf = pytest.importorskip("natsynth.mjcf_export")
    kin = pytest.importorskip("natsynth.synth.analysis.kinematics")
    model_mod = pytest.importorskip("natsynth.synth.core.model")
    return mjcf, kin, model_mod


# Five-link suspension of Jiménez et al. 1997 §4.3 at the equilibrium precision point (Tables 7, 8).
from suspension_pp2 import KNUCKLE as SUSP_KNUCKLE  # noqa: E402
from suspension_pp2 import build as paper_suspension  # noqa: E402


@pytest.mark.parametrize("rods", ["auto", "body"])
def test_exported_suspension_against_synth_analysis(rods, tmp_path):
    mjcf, kin, model_mod = _exporter()
    model, design, pose = paper_suspension(travel=0.1)
    path = tmp_path / "five_link.xml"
    mjcf.write_mjcf(path, mjcf.export_mjcf(model, design, pose, rods=rods))
    r = sweep(path)                                   # everything from the file's metadata
    assert r.ok, r.summary()
    assert r.wheel.side == "left" and len(r.values) == 41
    assert r.values[0] == pytest.approx(-0.1) and r.values[-1] == pytest.approx(0.1)
    assert "toe_arm" in r.angles
    ref = kin.Analysis(model, design, pose, kin.Drive.from_meta(model.meta["drive"])).sweep(r.values)
    assert ref.complete, ref.message
    for p in SUSP_KNUCKLE:
        want = np.array([c[p] for c in ref.coordinates])
        assert np.max(np.abs(r.path(p) - want)) < 1e-10, p
    c11 = np.array([c["11"] for c in ref.coordinates])
    c12 = np.array([c["12"] for c in ref.coordinates])
    cam, toe = camber_toe_deg(c11, c12, "left")
    assert np.max(np.abs(r.wheel.camber_deg - cam)) < 1e-7
    assert np.max(np.abs(r.wheel.toe_deg - toe)) < 1e-7
    assert np.max(np.abs(r.wheel.vertical - r.values)) < 1e-10     # drive = wheel-centre height, design 0
    assert r.eq_violation.max() < 1e-10 and r.steps.max() <= 10


def test_exported_planar_crank_against_synth_analysis(tmp_path):
    mjcf, kin, _ = _exporter()
    spec = pytest.importorskip("natsynth.synth.spec.load")
    solve = pytest.importorskip("natsynth.synth.synthesis")
    from pathlib import Path
    model = spec.load_spec(Path(__file__).parent.parent / "examples" / "wiper_linkage1.toml")
    res = solve.synthesize(model, **spec.solver_options(model))
    assert res.solved
    pose = res.coordinates["1"]
    path = tmp_path / "wiper1.xml"
    mjcf.write_mjcf(path, mjcf.export_mjcf(model, res.design, pose))
    r = sweep(path)                                   # range_deg [0, 360] from the metadata
    assert r.ok, r.summary()
    assert r.values[0] == 0.0 and r.values[-1] == pytest.approx(2 * math.pi)
    drive = kin.Drive.from_meta(model.meta["drive"])
    ref = kin.Analysis(model, res.design, pose, drive).sweep(r.values)
    assert ref.complete, ref.message
    moving = [p for p in pose if model.entities[p].kind != "fixed"]
    for p in moving:
        want = np.array([np.pad(np.asarray(c[p], float), (0, 1)) for c in ref.coordinates])
        assert np.max(np.abs(r.path(p) - want)) < 1e-9 * max(1.0, float(np.abs(want).max())), p
    assert "rocker_B" in r.angles


def test_regress_resweeps_at_the_golden_abscissa(tmp_path, susp_path, fourbar_path):
    r = sweep(susp_path)
    g = tmp_path / "g.csv"
    c = r.curves()
    write_curves(g, {k: c[k][::2] for k in GOLD_COLS})           # 21 of the 41 travel values
    rep = validate.regress(susp_path, g)                          # default tolerances, by unit
    assert rep.ok, rep.text()
    assert len(rep.measurement.values) == 21 and not rep.interpolated
    assert {q.name: q.tolerance for q in rep.quantities}["camber_deg"] == validate.DEFAULT_TOLERANCES["deg"]
    moved = {k: c[k][::2].copy() for k in GOLD_COLS}
    moved["lateral_mm"] += 0.01
    write_curves(g, moved)
    rep = validate.regress(susp_path, g)
    assert not rep.ok and [q.name for q in rep.failed()] == ["lateral_mm"]
    # a crank golden (absolute drive_deg abscissa)
    rf = sweep(fourbar_path, values=np.radians(np.arange(60.0, 181.0, 10.0)), angles={"rocker": ("B", "2")})
    gf = tmp_path / "f.csv"
    rf.to_csv(gf, columns=["drive_deg", "rocker_deg"])
    assert validate.regress(fourbar_path, gf, angles={"rocker": ("B", "2")}).ok
    bad = tmp_path / "bad.csv"
    write_curves(bad, {"speed_m": [1.0, 2.0], "camber_deg": [0.0, 0.0]})
    with pytest.raises(validate.CurveFileError, match="abscissa 'speed_m'"):
        validate.regress(susp_path, bad)
    write_curves(bad, {"speed_kmh": [1.0, 2.0], "camber_deg": [0.0, 0.0]})
    with pytest.raises(validate.CurveFileError, match="unknown unit 'kmh'"):
        validate.regress(susp_path, bad)


# ---- honest verdicts (issue 8 item 6, issue 9 validate) ------------------------------------------

GOLDEN_XML = Path(__file__).resolve().parent / "golden" / "five_link_original.xml"


def _golden_variant(tmp_path, old: str, new: str) -> Path:
    text = GOLDEN_XML.read_text()
    assert old in text
    out = tmp_path / "variant.xml"
    out.write_text(text.replace(old, new, 1))
    return out


def test_unrepresented_constraints_are_never_ok_unless_allowed(tmp_path):
    xml = _golden_variant(tmp_path, "  <custom>\n",
                          '  <custom>\n    <text name="natsynth:unrepresented" data="toe_link" />\n')
    r = sweep(xml, warn=False)
    assert r.unrepresented == ["toe_link"] and not r.ok
    assert "does not enforce constraint(s) toe_link" in r.messages[0]
    with pytest.raises(validate.SweepFailure, match="toe_link"):
        r.raise_if_failed()
    a = sweep(xml, warn=False, allow_unrepresented=True)
    assert a.ok and a.notices and a.notices[0].startswith("WARNING:") and "toe_link" in a.summary()
    # the same curves either way: only the verdict changes
    assert np.array_equal(a.paths, r.paths)
    # and a regression against the model's own curves fails for it too
    g = tmp_path / "g.csv"
    a.to_csv(g, columns=GOLD_COLS)
    assert not validate.regress(xml, g).ok
    assert validate.regress(xml, g, allow_unrepresented=True).ok


def test_non_finite_site_is_not_ok_and_fast(tmp_path):
    xml = _golden_variant(tmp_path, '<site name="1" pos="-0.064 0.413 0.327" />', '<site name="1" pos="nan 0 0" />')
    r = sweep(xml, warn=False)
    assert not r.ok
    assert any("non-finite MuJoCo state" in m for m in r.messages)
    assert all("\n" not in m for m in r.messages)
    assert int(r.steps.max()) == 0            # nothing stepped from a nan reference pose


def test_to_csv_is_atomic(tmp_path, monkeypatch, susp_path):
    r = sweep(susp_path)
    (tmp_path / "out").mkdir()
    out = tmp_path / "out" / "c.csv"
    out.write_text("old\n")

    def killed(src, dst):
        raise KeyboardInterrupt  # a kill between the write and the rename

    monkeypatch.setattr(validate.curves.os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        r.to_csv(out, columns=GOLD_COLS)
    assert out.read_text() == "old\n" and [f.name for f in out.parent.iterdir()] == ["c.csv"]
    monkeypatch.undo()
    r.to_csv(out, columns=GOLD_COLS)
    assert read_curves(out).columns.keys() == set(GOLD_COLS)


def test_golden_with_a_bom_reads_and_one_with_only_its_abscissa_fails(tmp_path, susp_path):
    r = sweep(susp_path)
    g = tmp_path / "bom.csv"
    g.write_bytes(b"\xef\xbb\xbf" + r.csv_text(columns=GOLD_COLS).encode())
    assert list(read_curves(g).columns) == GOLD_COLS
    only = tmp_path / "only.csv"
    write_curves(only, {"travel_mm": r.curves()["travel_mm"]})
    rep = validate.regress(susp_path, only)
    assert not rep.ok and not rep.quantities and "no quantity compared" in rep.text()
    for bad in ({"camber_deg": float("nan")}, {"camber_deg": -1.0}, {"travel_mm": 1.0}):
        with pytest.raises(validate.ToleranceError):
            compare_to_golden(r, g, bad)
