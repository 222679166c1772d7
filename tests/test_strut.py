"""The MacPherson strut in the MJCF: a fixed top mount on a line carried by the upright becomes a strut
body (ball at the mount, slide along the line, welded to the upright); MuJoCo sweeps it as the
solver does, its slide is the strut's length change, and what is not a point-on-line is refused."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from natsynth.mjcf_export import ExportError, export_mjcf
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.spec.load import model_from_dict
from natsynth.synth.suspension.hardpoints import CENTRE, load_hardpoints, model_dict

EX = Path(__file__).resolve().parent.parent / "examples" / "suspensions"
TRAVEL = np.linspace(-0.08, 0.08, 9)  # m from design


@pytest.fixture(scope="module")
def mac():
    h = load_hardpoints(EX / "macpherson.toml")
    return h, model_dict(h)


def _export(doc: dict, **kw) -> tuple:
    from natsynth.synth.suspension.hardpoints import design_pose

    model = model_from_dict(doc)
    design = {k: v.value for k, v in model.design.items()}
    pose = design_pose(model)
    return model, design, pose, export_mjcf(model, design, pose, **kw)


def _strut_joints(m: mujoco.MjModel) -> tuple[int, int, int]:
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "strut@strut_top")
    assert b > 0 and m.body_parentid[b] == 0  # on the world
    j = m.body_jntadr[b]
    assert m.body_jntnum[b] == 2
    return b, j, j + 1


def test_strut_body_ball_then_slide_welded_to_the_upright(mac, tmp_path):
    h, doc = mac
    _, _, _, xml = _export(doc)
    m = mujoco.MjModel.from_xml_string(xml)
    b, ball, slide = _strut_joints(m)
    # ball first: the slide then runs along the rotated strut axis
    assert m.jnt_type[ball] == mujoco.mjtJoint.mjJNT_BALL and m.jnt_type[slide] == mujoco.mjtJoint.mjJNT_SLIDE
    u = h.points["lower_wishbone_outboard"] - h.points["strut_top"]
    np.testing.assert_allclose(m.jnt_axis[slide], u / np.linalg.norm(u), atol=1e-12)
    np.testing.assert_allclose(m.body_pos[b], h.points["strut_top"], atol=1e-12)
    welds = [e for e in range(m.neq) if m.eq_type[e] == mujoco.mjtEq.mjEQ_WELD]
    assert len(welds) == 1
    up = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "upright")
    assert {m.eq_obj1id[welds[0]], m.eq_obj2id[welds[0]]} == {b, up}
    assert "natsynth:unrepresented" not in xml
    out = tmp_path / "saved.xml"  # round trip through MuJoCo's own writer
    mujoco.mj_saveLastXML(str(out), m)
    m2 = mujoco.MjModel.from_xml_path(str(out))
    assert (m2.njnt, m2.neq) == (m.njnt, m.neq) and np.array_equal(m2.eq_type, m.eq_type)
    assert np.array_equal(m2.jnt_type, m.jnt_type)


def _mujoco_vs_solver(doc: dict, tmp_path: Path) -> tuple[float, float]:
    """Largest upright-point difference solver vs MuJoCo (mm) and largest |slide - strut length change| (mm)."""
    from natsynth.validate import sweep
    from natsynth.validate.settle import SettleOptions

    model, design, pose, xml = _export(doc)
    p = tmp_path / "m.xml"
    p.write_text(xml)
    z0 = pose[CENTRE][2]
    pts = ["wheel_centre", "axle_inboard", "lower_wishbone_outboard", "strut_bottom", "trackrod_outboard"]
    meas = sweep(p, values=z0 + TRAVEL, sites=pts, warn=False, settle=SettleOptions(tol=1e-13))
    assert meas.ok, meas.messages
    an = Analysis(model, design, pose, Drive.from_meta(model.meta["drive"]))
    sw = an.sweep(z0 + TRAVEL)
    assert sw.complete
    worst = max(float(np.max(np.abs(meas.path(q) - np.array([c[q] for c in sw.coordinates])))) for q in pts)
    m = mujoco.MjModel.from_xml_path(str(p))
    _, _, slide = _strut_joints(m)
    top = np.array(pose["strut_top"])
    length = np.linalg.norm(meas.path("strut_bottom") - top, axis=1)
    change = length - np.linalg.norm(np.array(pose["strut_bottom"]) - top)
    # the slide points from the mount down the strut: positive = the strut gets longer
    slide_err = float(np.max(np.abs(meas.qpos[:, m.jnt_qposadr[slide]] - change)))
    return worst * 1000.0, slide_err * 1000.0


def test_mujoco_sweeps_the_strut_as_the_solver_does(mac, tmp_path):
    _, doc = mac
    worst, slide = _mujoco_vs_solver(doc, tmp_path)
    assert worst < 1e-6  # mm, over ±80 mm of travel
    assert slide < 1e-6  # the slide joint is the strut's length change


POL = {"kind": "point_on_line", "label": "strut_axis", "point": "strut_top", "origin": "lower_wishbone_outboard",
       "direction": ["lower_wishbone_outboard", "strut_bottom"]}
FORMS = {  # the same strut written other ways: every form is the same point on the same line
    "point_on_line": POL,
    "point_on_line_reversed": {**POL, "origin": "strut_bottom",
                               "direction": ["strut_bottom", "lower_wishbone_outboard"]},
    "collinear_shared_clamp": {"kind": "collinear", "label": "strut_axis", "a": ["strut_top", "strut_bottom"],
                               "b": ["lower_wishbone_outboard", "strut_bottom"]},
    "collinear_mount_in_both": {"kind": "collinear", "label": "strut_axis", "a": ["strut_top", "strut_bottom"],
                                "b": ["strut_top", "lower_wishbone_outboard"]},
}


@pytest.mark.parametrize("form", FORMS)
def test_other_forms_export_as_the_same_strut(mac, tmp_path, form):
    _, doc = mac
    doc = {**doc, "constraint": [c if c["kind"] != "collinear" else FORMS[form] for c in doc["constraint"]]}
    worst, slide = _mujoco_vs_solver(doc, tmp_path)
    assert worst < 1e-6 and slide < 1e-6


def test_parallel_segments_are_not_a_strut(mac):
    """A collinear of two segments with no shared point keeps the strut parallel to a chassis line: an
    orientation constraint, not a point on a line. It is refused in one line, never dropped silently."""
    _, doc = mac
    doc = {**doc, "constraint": [c if c["kind"] != "collinear" else
                                 {**c, "b": ["trackrod_inboard", "strut_top"]} for c in doc["constraint"]]}
    model = model_from_dict(doc)
    design = {k: v.value for k, v in model.design.items()}
    from natsynth.synth.suspension.hardpoints import design_pose

    pose = design_pose(model)
    with pytest.raises(ExportError) as e:
        export_mjcf(model, design, pose, check_pose=False)
    assert "\n" not in str(e.value) and "strut_axis" in str(e.value)
    xml = export_mjcf(model, design, pose, check_pose=False, strict=False)
    assert 'name="natsynth:unrepresented" data="strut_axis"' in xml and "strut@" not in xml
