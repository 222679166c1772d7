"""point_on_line in the MJCF: a point on a line fixed in the world becomes a one-point body with
one slide along that line (the inclined slider-crank), swept by MuJoCo as the solver sweeps it;
a line the exporter cannot represent is refused in one line."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from natsynth.mjcf_export import ExportError, export_mjcf
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.spec.load import model_from_dict, read_toml
from natsynth.synth.synthesis import load_spec, synthesize

EX = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture(scope="module")
def slider():
    model = load_spec(EX / "slider_crank_inclined.toml")
    res = synthesize(model)
    assert res.solved
    return model, res


def test_inclined_slider_exports_a_slide_on_its_line(slider, tmp_path):
    model, res = slider
    xml = export_mjcf(model, res.design, res.coordinates["1"])
    m = mujoco.MjModel.from_xml_string(xml)
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "slider@2:slide_line")
    assert j >= 0 and m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE
    np.testing.assert_allclose(m.jnt_axis[j], [math.cos(math.radians(30)), 0.5, 0.0], atol=1e-12)
    # round trip: MuJoCo's own save reloads to the same joint
    out = tmp_path / "saved.xml"
    mujoco.mj_saveLastXML(str(out), m)
    m2 = mujoco.MjModel.from_xml_path(str(out))
    assert m2.njnt == m.njnt and np.array_equal(m2.jnt_type, m.jnt_type)
    np.testing.assert_allclose(m2.jnt_axis, m.jnt_axis, atol=1e-6)  # mj_saveLastXML writes ~7 digits


def test_inclined_slider_mujoco_matches_solver(slider, tmp_path):
    from natsynth.validate import sweep

    model, res = slider
    p = tmp_path / "m.xml"
    p.write_text(export_mjcf(model, res.design, res.coordinates["1"]))
    angles = np.radians(np.linspace(30.0, 150.0, 13))
    meas = sweep(p, values=angles)
    assert meas.ok
    drive = Drive.from_meta(model.meta["drive"])
    an = Analysis(model, res.design, res.coordinates["1"], drive)
    sw = an.sweep(angles)
    assert sw.complete
    solver = np.array([c["2"] for c in sw.coordinates])
    worst = np.max(np.abs(meas.path("2")[:, :2] - solver)) * 1000.0
    assert worst < 1e-6  # mm
    # and the slider stays on its line in MuJoCo
    d = meas.path("2")[:, :2] - np.array([0.0, -0.1])
    assert np.max(np.abs(d[:, 0] * 0.5 - d[:, 1] * math.cos(math.radians(30)))) < 1e-9


def test_line_through_a_moving_point_is_refused_in_one_line(slider):
    doc = read_toml(EX / "slider_crank_inclined.toml")
    doc["constraint"][2]["origin"] = "1"  # the line now moves with the crank: no world slide
    model = model_from_dict(doc)
    _, res = slider
    with pytest.raises(ExportError) as e:
        export_mjcf(model, res.design, res.coordinates["1"], check_pose=False)
    assert "\n" not in str(e.value) and "slider_line" in str(e.value)
