"""Every joint kind through the exporter: each declared pair is its MuJoCo joint on its axis,
survives MuJoCo's own save / reload, and MuJoCo's sweep of the mechanism is the solver's.

The mechanisms are the textbook ones: a planar slider-crank on a prismatic block (driven by the
crank, then by the slider), a spatial crank pushing a collar on a cylindrical pair, and an RUSR
(the RSSR with a universal pair at the crank, which takes away the rod's idle spin)."""

from __future__ import annotations

import math
import tomllib

import mujoco
import numpy as np
import pytest
from natsynth.mjcf_export import export_mjcf
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.core.errors import SpecError
from natsynth.synth.spec.load import model_from_dict

COS30, SIN30 = math.cos(math.radians(30)), 0.5

SLIDER = f"""
[mechanism]
name = "slider_crank_joints"
dim = 2
units = "m"
precision_points = ["1"]
[points.A]
fixed = [0.0, 0.0]
[points.O]
fixed = [0.0, -0.1]
[vectors.u]
fixed = [{COS30!r}, 0.5]
[points.B]
initial = {{ "1" = [0.0, 0.0] }}
[points.C]
initial = {{ "1" = [0.0, 0.0] }}
[[body]]
name = "crank"
points = ["A", "B"]
[[body]]
name = "coupler"
points = ["B", "C"]
[[body]]
name = "block"
points = ["C"]
[[joint]]
name = "input"
kind = "revolute"
bodies = ["ground", "crank"]
point = "A"
radius = 0.3
[[joint]]
name = "pin"
kind = "revolute"
bodies = ["crank", "coupler"]
point = "B"
radius = 1.0
[[joint]]
name = "wrist"
kind = "revolute"
bodies = ["coupler", "block"]
point = "C"
[[joint]]
name = "slide"
kind = "prismatic"
bodies = ["ground", "block"]
point = "C"
origin = "O"
axis = "u"
"""


def _slider_pose(theta: float) -> dict[str, list[float]]:
    b = 0.3 * np.array([math.cos(theta), math.sin(theta)])
    o, u = np.array([0.0, -0.1]), np.array([COS30, SIN30])
    w = o - b  # |w + t u| = 1, the far root
    t = -w @ u + math.sqrt((w @ u) ** 2 - w @ w + 1.0)
    return {"B": b.tolist(), "C": (o + t * u).tolist()}


def _model(text: str, drive: dict, pose: dict) -> tuple:
    doc = tomllib.loads(text)
    doc["drive"] = drive
    for p, xyz in pose.items():
        doc["points"][p]["initial"] = {"1": xyz}
    model = model_from_dict(doc)
    coords = {n: list(map(float, e.initial["1"])) for n, e in model.entities.items() if e.kind != "fixed"}
    return model, coords


def _joints(m: mujoco.MjModel) -> dict[str, tuple[int, np.ndarray]]:
    return {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j): (int(m.jnt_type[j]), m.jnt_axis[j].copy())
            for j in range(m.njnt)}


def _round_trip(xml: str, tmp_path) -> mujoco.MjModel:
    m = mujoco.MjModel.from_xml_string(xml)
    out = tmp_path / "saved.xml"
    mujoco.mj_saveLastXML(str(out), m)
    m2 = mujoco.MjModel.from_xml_path(str(out))
    assert m2.njnt == m.njnt and np.array_equal(m2.jnt_type, m.jnt_type)
    np.testing.assert_allclose(m2.jnt_axis, m.jnt_axis, atol=1e-6)  # saved with ~7 digits
    assert m2.neq == m.neq and np.array_equal(m2.eq_type, m.eq_type)
    return m


def _agree(model, coords, xml, tmp_path, values, points) -> float:
    """Largest |MuJoCo − solver| over the sweep (length unit) for ``points``."""
    from natsynth.validate import sweep

    p = tmp_path / "m.xml"
    p.write_text(xml)
    meas = sweep(p, values=values)
    assert meas.ok
    an = Analysis(model, {}, coords, Drive.from_meta(model.meta["drive"]))
    sw = an.sweep(values)
    assert sw.complete
    worst = 0.0
    for n in points:
        solver = np.array([np.pad(c[n], (0, 3 - len(c[n]))) for c in sw.coordinates])
        worst = max(worst, float(np.max(np.abs(meas.path(n) - solver))))
    return worst


def test_prismatic_block_slides_on_its_line_crank_driven(tmp_path):
    model, coords = _model(SLIDER, {"kind": "joint", "joint": "input"}, _slider_pose(math.radians(40)))
    assert model.meta["drive"]["kind"] == "crank"  # a planar revolute on ground is a crank
    xml = export_mjcf(model, {}, coords)
    m = _round_trip(xml, tmp_path)
    j = _joints(m)
    assert j["drive"][0] == mujoco.mjtJoint.mjJNT_HINGE
    assert j["block:slide"][0] == mujoco.mjtJoint.mjJNT_SLIDE
    np.testing.assert_allclose(j["block:slide"][1], [COS30, SIN30, 0.0], atol=1e-12)
    assert j["coupler:pin"][0] == mujoco.mjtJoint.mjJNT_HINGE
    worst = _agree(model, coords, xml, tmp_path, np.radians(np.linspace(40, 140, 11)), ["B", "C"])
    assert worst < 1e-9  # m: 1e-6 mm


def test_prismatic_drive_moves_the_block_along_its_line(tmp_path):
    model, coords = _model(SLIDER, {"kind": "joint", "joint": "slide", "range": [0.9, 1.2]},
                           _slider_pose(math.radians(40)))
    drv = Drive.from_meta(model.meta["drive"])
    assert drv.kind == "prismatic" and not drv.rotary
    xml = export_mjcf(model, {}, coords)
    j = _joints(_round_trip(xml, tmp_path))
    assert j["drive"][0] == mujoco.mjtJoint.mjJNT_SLIDE
    s0 = drv.value({**coords, "O": [0.0, -0.1], "u": [COS30, SIN30]})
    worst = _agree(model, coords, xml, tmp_path, np.linspace(s0, s0 - 0.15, 7), ["B", "C"])
    assert worst < 1e-9


CYLINDER = """
[mechanism]
name = "crank_collar"
dim = 3
units = "m"
precision_points = ["1"]
[points.A]
fixed = [0.0, 0.0, 0.0]
[points.O]
fixed = [0.2, 0.6, 0.4]
[vectors.uA]
fixed = [0.0, 0.0, 1.0]
[vectors.rA]
fixed = [1.0, 0.0, 0.0]
[vectors.w]
fixed = [0.6, 0.0, 0.8]
[points.B]
initial = { "1" = [0.3, 0.0, 0.0] }
[points.C]
initial = { "1" = [0.0, 0.0, 0.0] }
[[body]]
name = "crank"
points = ["A", "B"]
[[body]]
name = "collar"
points = ["C"]
[[joint]]
name = "input"
kind = "revolute"
bodies = ["ground", "crank"]
point = "A"
axis = "uA"
reference = "rA"
radius = 0.3
[[joint]]
name = "sleeve"
kind = "cylindrical"
bodies = ["ground", "collar"]
point = "C"
origin = "O"
axis = "w"
[[constraint]]
kind = "distance"
label = "rod"
points = ["B", "C"]
length = 0.8
"""


def test_cylindrical_collar_slides_and_turns_on_its_line(tmp_path):
    o, w, b = np.array([0.2, 0.6, 0.4]), np.array([0.6, 0.0, 0.8]), np.array([0.3, 0.0, 0.0])
    d = o - b
    t = -d @ w + math.sqrt((d @ w) ** 2 - d @ d + 0.64)
    model, coords = _model(CYLINDER, {"kind": "joint", "joint": "input"}, {"C": (o + t * w).tolist()})
    assert model.meta["drive"]["kind"] == "revolute"
    xml = export_mjcf(model, {}, coords)
    j = _joints(_round_trip(xml, tmp_path))
    assert j["collar:sleeve_slide"][0] == mujoco.mjtJoint.mjJNT_SLIDE
    assert j["collar:sleeve_hinge"][0] == mujoco.mjtJoint.mjJNT_HINGE
    for k in ("collar:sleeve_slide", "collar:sleeve_hinge"):
        np.testing.assert_allclose(j[k][1], w, atol=1e-12)
    np.testing.assert_allclose(j["drive"][1], [0, 0, 1], atol=1e-12)
    worst = _agree(model, coords, xml, tmp_path, np.radians(np.linspace(0, 60, 7)), ["B", "C"])
    assert worst < 1e-9


RUSR = """
[mechanism]
name = "rusr"
dim = 3
units = "m"
precision_points = ["1"]
[points.A]
fixed = [0.0, 0.0, 0.0]
[points.D]
fixed = [0.0, 0.8, 0.3]
[vectors.uA]
fixed = [0.0, 0.0, 1.0]
[vectors.rA]
fixed = [1.0, 0.0, 0.0]
[vectors.uD]
fixed = [1.0, 0.0, 0.0]
[points.B]
initial = { "1" = [0.3, 0.0, 0.0] }
[points.C]
initial = { "1" = [0.0, 0.0, 0.0] }
[vectors.v]
initial = { "1" = [0.0, 0.0, 0.0] }
[[body]]
name = "crank"
points = ["A", "B"]
vectors = ["uA"]
[[body]]
name = "coupler"
points = ["B", "C"]
vectors = ["v"]
[[body]]
name = "rocker"
points = ["D", "C"]
[[joint]]
name = "input"
kind = "revolute"
bodies = ["ground", "crank"]
point = "A"
axis = "uA"
reference = "rA"
radius = 0.3
[[joint]]
name = "cross"
kind = "universal"
bodies = ["crank", "coupler"]
point = "B"
axes = ["uA", "v"]
[[joint]]
name = "output"
kind = "revolute"
bodies = ["ground", "rocker"]
point = "D"
axis = "uD"
radius = 0.5
offset = 0.4
[[joint]]
name = "ball"
kind = "spherical"
bodies = ["coupler", "rocker"]
point = "C"
[[constraint]]
kind = "distance"
label = "coupler_length"
points = ["B", "C"]
length = 1.0
[[constraint]]
kind = "unit"
label = "v_unit"
vector = "v"
[[constraint]]
kind = "dot"
label = "v_across_coupler"
a = "v"
b = ["B", "C"]
value = 0.0
"""


def test_universal_and_spherical_pairs_in_an_rusr(tmp_path):
    phi = math.radians(109.88543353184927)  # the RSSR example's first pair (a=0.3 b=0.5 s=0.4 L=1)
    c = np.array([0.4, 0.8 + 0.5 * math.cos(phi), 0.3 + 0.5 * math.sin(phi)])
    v = np.cross([0, 0, 1.0], c - [0.3, 0, 0])
    model, coords = _model(RUSR, {"kind": "joint", "joint": "input"}, {"C": c.tolist()})
    coords["v"] = (v / np.linalg.norm(v)).tolist()
    xml = export_mjcf(model, {}, coords)
    m = _round_trip(xml, tmp_path)
    j = _joints(m)
    assert j["coupler:cross_1"][0] == j["coupler:cross_2"][0] == mujoco.mjtJoint.mjJNT_HINGE
    np.testing.assert_allclose(j["coupler:cross_1"][1], [0, 0, 1], atol=1e-12)  # the crank's axis first
    np.testing.assert_allclose(j["coupler:cross_2"][1], coords["v"], atol=1e-12)
    assert j["rocker:output"][0] == mujoco.mjtJoint.mjJNT_HINGE
    # the spherical pair at C closes the loop: one connect, no ball needed in the tree
    assert [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_EQUALITY, e) for e in range(m.neq)
            if m.eq_type[e] == mujoco.mjtEq.mjEQ_CONNECT] == ["loop:C:coupler"]
    worst = _agree(model, coords, xml, tmp_path, np.radians(np.linspace(0, 120, 13)), ["B", "C"])
    assert worst < 1e-9


def test_spherical_pair_in_the_tree_is_a_ball(tmp_path):
    """The rod of the RUSR hung from the rocker by its spherical pair (the universal dropped,
    the rod's spin held by nothing but harmless): a ball joint at C."""
    text = RUSR.replace('bodies = ["coupler", "rocker"]', 'bodies = ["rocker", "coupler"]')
    doc = tomllib.loads(text)
    doc["joint"] = [j for j in doc["joint"] if j["name"] != "cross"]
    del doc["body"][1]["vectors"]
    doc["constraint"] = doc["constraint"][:1]
    del doc["vectors"]["v"]
    doc["drive"] = {"kind": "joint", "joint": "input"}
    phi = math.radians(109.88543353184927)
    doc["points"]["C"]["initial"] = {"1": [0.4, 0.8 + 0.5 * math.cos(phi), 0.3 + 0.5 * math.sin(phi)]}
    model = model_from_dict(doc)
    coords = {n: list(map(float, e.initial["1"])) for n, e in model.entities.items() if e.kind != "fixed"}
    xml = export_mjcf(model, {}, coords, rods="body")
    j = _joints(_round_trip(xml, tmp_path))
    balls = [n for n, (t, _) in j.items() if t == mujoco.mjtJoint.mjJNT_BALL]
    assert balls == ["coupler:ball"]


@pytest.mark.parametrize("change,field", [
    ({"bodies": ["ground", "nobody"]}, "joint[0].bodies"),
    ({"kind": "screw"}, "joint[0].kind"),
    ({"point": "B"}, "joint[0].point"),
    ({"axis": "uA"}, "joint[0].axis"),
    ({"radius": [0.3, 0.4]}, "joint[0].radius"),
    ({"bodies": ["crank", "ground"]}, "joint[0].bodies"),
    ({"angle_deg": 5.0}, "joint[0].angle_deg"),
    ({"colour": "red"}, "joint[0].colour"),
])
def test_bad_joint_fields_name_the_field(change, field):
    doc = tomllib.loads(SLIDER)
    doc["joint"][0].update(change)
    with pytest.raises(SpecError) as e:
        model_from_dict(doc)
    assert e.value.field == field and "\n" not in str(e.value)


FOURBAR_3D = """
[mechanism]
name = "fourbar_in_space"
dim = 3
units = "m"
precision_points = ["1"]
[points.A]
fixed = [0.0, 0.0, 0.0]
[points.D]
fixed = [1.0, 0.0, 0.0]
[vectors.z]
fixed = [0.0, 0.0, 1.0]
[vectors.x]
fixed = [1.0, 0.0, 0.0]
[points.B]
initial = { "1" = [0.0, 0.0, 0.0] }
[points.C]
initial = { "1" = [0.0, 0.0, 0.0] }
[[body]]
name = "crank"
points = ["A", "B"]
[[body]]
name = "coupler"
points = ["B", "C"]
[[body]]
name = "rocker"
points = ["D", "C"]
[[joint]]
name = "input"
kind = "revolute"
bodies = ["ground", "crank"]
point = "A"
axis = "z"
reference = "x"
radius = 0.3
[[joint]]
name = "pin"
kind = "revolute"
bodies = ["crank", "coupler"]
point = "B"
axis = "z"
radius = 0.9
[[joint]]
name = "output"
kind = "revolute"
bodies = ["ground", "rocker"]
point = "D"
axis = "z"
radius = 0.8
[[joint]]
name = "knee"
kind = "revolute"
bodies = ["coupler", "rocker"]
point = "C"
axis = "z"
arm = "D"
radius = 0.8
"""


def test_loop_closing_spatial_revolute_holds_point_and_axis(tmp_path):
    """A planar four-bar written in space with four revolutes: the tree holds three, the knee
    closes the loop with a connect at its point and one on its axis (MuJoCo takes the redundant
    rows of parallel axes), and MuJoCo's sweep is the solver's."""
    th = math.radians(60)
    b = np.array([0.3 * math.cos(th), 0.3 * math.sin(th), 0.0])
    d = np.array([1.0, 0.0, 0.0])
    e = d - b
    L = float(np.linalg.norm(e))
    a = (0.81 - 0.64 + L * L) / (2 * L)
    h = math.sqrt(0.81 - a * a)
    c = b + a * e / L + h * np.array([-e[1], e[0], 0.0]) / L
    model, coords = _model(FOURBAR_3D, {"kind": "joint", "joint": "input"}, {"B": b.tolist(), "C": c.tolist()})
    xml = export_mjcf(model, {}, coords)
    m = _round_trip(xml, tmp_path)
    eqs = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_EQUALITY, k) for k in range(m.neq)
           if m.eq_type[k] == mujoco.mjtEq.mjEQ_CONNECT}
    assert eqs == {"axis:knee", "loop:C:coupler"}
    worst = _agree(model, coords, xml, tmp_path, np.radians(np.linspace(60, 120, 7)), ["B", "C"])
    assert worst < 1e-9


def test_reference_not_perpendicular_to_the_axis_is_refused():
    doc = tomllib.loads(CYLINDER)
    doc["joint"][0]["reference"] = "w"  # 36.87 deg off the crank's axis
    with pytest.raises(SpecError, match="not perpendicular") as e:
        model_from_dict(doc)
    assert e.value.field == "joint[0].reference"


def test_a_body_of_fixed_points_is_ground_for_its_joints(tmp_path):
    """A [[body]] holding only fixed points (a frame drawn in the MJCF) is the fixed frame: a joint
    from it hangs its child from the world, and the crank it carries is still a crank."""
    doc = tomllib.loads(SLIDER)
    doc["body"].append({"name": "frame", "points": ["A", "O"]})
    doc["joint"][0]["bodies"] = ["frame", "crank"]
    doc["joint"][3]["bodies"] = ["frame", "block"]
    doc["drive"] = {"kind": "joint", "joint": "input"}
    for p, xyz in _slider_pose(math.radians(40)).items():
        doc["points"][p]["initial"] = {"1": xyz}
    model = model_from_dict(doc)
    assert model.meta["drive"]["kind"] == "crank"
    assert [j["parent"] for j in model.meta["joint"]] == ["ground", "crank", "coupler", "ground"]
    coords = {n: list(map(float, e.initial["1"])) for n, e in model.entities.items() if e.kind != "fixed"}
    j = _joints(_round_trip(export_mjcf(model, {}, coords), tmp_path))
    assert j["drive"][0] == mujoco.mjtJoint.mjJNT_HINGE and j["block:slide"][0] == mujoco.mjtJoint.mjJNT_SLIDE
    doc["joint"][1]["bodies"] = ["crank", "frame"]
    with pytest.raises(SpecError, match="only fixed points"):
        model_from_dict(doc)


def test_the_exporter_represents_every_pair_kind_the_spec_declares():
    """The spec language's pair kinds and the exporter's table (its own, not a field of the kind)
    name the same kinds, and agree on which pairs slide: a new kind without a row fails here, not
    at a user's export."""
    from natsynth.mjcf_export.joints import PAIRS
    from natsynth.synth.spec.joints import JOINTS

    assert set(PAIRS) == set(JOINTS)
    for name, (mjcf, sliding) in PAIRS.items():
        assert sliding == (JOINTS[name].variable == "slide"), name
        assert all(typ in ("hinge", "slide", "ball") for typ, _ in mjcf), name
