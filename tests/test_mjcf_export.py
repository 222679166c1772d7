"""mjcf_export: files compile, are written assembled, round-trip, and sweep like synth's analysis.

The MuJoCo side only reads names and ``<custom>`` entries (docs/mjcf_conventions.md), as
``validate`` does; synth is used here only to make designs and reference sweeps.
"""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from natsynth.mjcf_export import ExportError, export_mjcf, write_mjcf
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.core.model import Model
from natsynth.synth.spec.load import solver_options
from natsynth.synth.synthesis import load_spec, synthesize

from natsynth.export_pose import export_assembled

ROOT = Path(__file__).parent.parent
EXAMPLES = ROOT / "examples"
PLANAR = ["fourbar_path", "wiper_linkage1", "wiper_linkage2"]
EQ = mujoco.mjtConstraint.mjCNSTR_EQUALITY


@functools.cache
def synthesized(name: str):
    model = load_spec(EXAMPLES / f"{name}.toml")
    res = synthesize(model, **solver_options(model))
    assert res.solved, res.message
    return model, res


def load(xml: str, tmp_path: Path, name: str = "model.xml") -> mujoco.MjModel:
    path = tmp_path / name
    write_mjcf(path, xml)
    return mujoco.MjModel.from_xml_path(str(path))


def equality_residual(m: mujoco.MjModel) -> float:
    """Largest |efc_pos| of the equality rows at qpos0 (length unit or rad)."""
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    rows = d.efc_type == EQ
    assert rows.any()
    return float(np.abs(d.efc_pos[rows]).max())


def text(m: mujoco.MjModel, name: str) -> str | None:
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXT, name)
    if i < 0:
        return None
    a = m.text_adr[i]
    return bytes(m.text_data[a:a + m.text_size[i] - 1]).decode()


def tuple_names(m: mujoco.MjModel, name: str) -> list[tuple[str, str, float]]:
    t = m.tuple(name)
    return [(mujoco.mjtObj(int(ty)).name, mujoco.mj_id2name(m, int(ty), int(i)), float(p))
            for ty, i, p in zip(t.objtype, t.objid, t.objprm)]


def sweep(m: mujoco.MjModel, values: np.ndarray, sites: list[str], steps: int = 40) -> np.ndarray:
    """Quasi-static MuJoCo sweep through absolute drive ``values``: positions (K, S, 3)."""
    d = mujoco.MjData(m)
    jid, eid = m.joint("drive").id, m.equality("drive").id
    sid = [m.site(s).id for s in sites]
    out = np.empty((len(values), len(sites), 3))
    for k, v in enumerate(values):
        m.eq_data[eid, 0] = v - m.qpos0[m.jnt_qposadr[jid]]
        for _ in range(steps):
            q = d.qpos.copy()
            mujoco.mj_step(m, d)
            if np.abs(d.qpos - q).max() < 1e-14:
                break
        mujoco.mj_kinematics(m, d)  # site_xpos after mj_step is from before the step
        out[k] = d.site_xpos[sid]
    return out


def pad(c, dim: int) -> np.ndarray:
    return np.concatenate([np.asarray(c, float), np.zeros(3 - dim)])


# -- a spatial mechanism built in code: the five-link suspension at equilibrium --------------------
from suspension_pp2 import KNUCKLE, RODS  # noqa: E402,F401


def suspension():
    from suspension_pp2 import build

    return build(travel=0.05)


def rssr() -> tuple[Model, dict[str, float], dict[str, list[float]]]:
    """Spatial RSSR: crank A-1 about z, coupler 1-2 (a rod), rocker about the fixed line B1-B2."""
    A, B1, B2 = np.zeros(3), np.array([0.6, 0.1, 0.2]), np.array([0.6, 0.3, 0.5])
    P1 = 0.2 * np.array([math.cos(0.3), math.sin(0.3), 0.0])
    axis = (B2 - B1) / np.linalg.norm(B2 - B1)
    perp = np.cross(axis, [1.0, 0.0, 0.0])
    P2 = B1 + 0.25 * perp / np.linalg.norm(perp)
    m = Model(3, ["0"], name="rssr")
    pose = {"A": A, "B1": B1, "B2": B2, "1": P1, "2": P2}
    for n in ("A", "B1", "B2"):
        m.point(n, fixed=list(pose[n]))
    for n in ("1", "2"):
        m.point(n, initial=list(pose[n]))
    design = {"LA": 0.2, "L12": float(np.linalg.norm(P2 - P1)), "LB1": float(np.linalg.norm(P2 - B1)),
              "LB2": float(np.linalg.norm(P2 - B2))}
    for k, v in design.items():
        m.design_variable(k, v, fixed=True)
    m.meta = {"body": [{"name": "crank", "points": ["A", "1"]}, {"name": "coupler", "points": ["1", "2"]},
                       {"name": "rocker", "points": ["B1", "B2", "2"]}],
              "drive": {"kind": "crank", "pivot": "A", "point": "1"}}
    return m, design, {k: list(v) for k, v in pose.items()}


# -- planar examples -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", PLANAR)
def test_planar_example_is_written_assembled(name, tmp_path):
    model, res = synthesized(name)
    pose = res.coordinates["1"]
    m = load(export_assembled(model, res.design, pose), tmp_path)
    assert equality_residual(m) < 1e-12
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    # canonical sites sit at the pose, in the z = 0 plane, up to the move the caller made (and the
    # exporter wrote) when it assembled the pose at the design
    moved = float(m.numeric("natsynth:pose_correction").data[0])
    assert moved < 1e-9
    for p, c in pose.items():
        np.testing.assert_allclose(d.site(p).xpos, pad(c, 2), rtol=0, atol=moved + 1e-12)
    # the drive: a hinge about z hanging the crank from the world, qpos0 = the pose's crank angle
    drv = model.meta["drive"]
    j = m.joint("drive")
    assert j.type[0] == mujoco.mjtJoint.mjJNT_HINGE and m.body_parentid[j.bodyid[0]] == 0
    dv = np.subtract(pose[drv["point"]], pose[drv["pivot"]])
    assert m.qpos0[j.qposadr[0]] == pytest.approx(math.atan2(dv[1], dv[0]), abs=1e-15)
    assert m.eq_type[m.equality("drive").id] == mujoco.mjtEq.mjEQ_JOINT


@pytest.mark.parametrize("name", PLANAR)
def test_metadata_is_discoverable_without_synth(name, tmp_path):
    model, res = synthesized(name)
    m = load(export_mjcf(model, res.design, res.coordinates["1"]), tmp_path)
    assert text(m, "natsynth:format") == "natsynth-mjcf 1"
    assert text(m, "natsynth:mechanism") == model.name
    assert m.numeric("natsynth:dim").data.tolist() == [2.0]
    points = tuple_names(m, "natsynth:points")
    assert [n for _, n, _ in points] == [e for e, v in model.entities.items() if not v.vector]
    assert all(ty == "mjOBJ_SITE" for ty, _, _ in points)
    fixed = {e for e, v in model.entities.items() if v.kind == "fixed"}
    assert {n for _, n, prm in points if prm == 1.0} == fixed
    assert text(m, "natsynth:drive") == "crank"
    assert tuple_names(m, "natsynth:drive") == [
        ("mjOBJ_JOINT", "drive", 0.0), ("mjOBJ_EQUALITY", "drive", 0.0),
        ("mjOBJ_SITE", "1", 0.0), ("mjOBJ_SITE", "A", 0.0)]
    if "range_deg" in model.meta["drive"]:
        np.testing.assert_allclose(m.numeric("natsynth:drive_range").data, [0.0, 2 * math.pi])
    for out in model.meta.get("output", []):
        key = f"natsynth:output:{out['name']}"
        assert text(m, key) == out["kind"]
        sites = [n for _, n, _ in tuple_names(m, key)]
        assert sites == ([out["point"]] if out["kind"] == "point" else out["segment"])


def test_a_design_note_is_written_only_when_given(tmp_path):
    """``design_note`` (a what-if's: natsynth run --perturb) is a text field MuJoCo loads; a
    synthesised design's file has none; a note that is not text is refused in one line."""
    m, design, pose = rssr()
    note = 'not the synthesised design: --perturb L12=+0.01 <&"> after synthesis'
    assert text(load(export_mjcf(m, design, pose, design_note=note), tmp_path), "natsynth:design_note") == note
    assert text(load(export_mjcf(m, design, pose), tmp_path), "natsynth:design_note") is None
    with pytest.raises(ExportError, match="design_note must be text, got int"):
        export_mjcf(m, design, pose, design_note=3)


@pytest.mark.parametrize("name, span", [("fourbar_path", 0.5), ("wiper_linkage1", 2 * math.pi)])
def test_crank_sweep_matches_synth_analysis(name, span, tmp_path):
    """41 quasi-static MuJoCo points against synth's Newton sweep of the same design."""
    model, res = synthesized(name)
    pose = res.coordinates["1"]
    m = load(export_mjcf(model, res.design, pose), tmp_path)
    drive = Drive.from_meta(model.meta["drive"])
    values = drive.value(pose) + np.linspace(0.0, span, 41)
    ref = Analysis(model, res.design, pose, drive).sweep(values)
    assert ref.complete, ref.message
    points = [p for p in pose if model.entities[p].kind != "fixed"]
    got = sweep(m, values, points)
    want = np.array([[pad(c[p], 2) for p in points] for c in ref.coordinates])
    scale = max(float(np.abs(want).max()), 1.0)
    assert np.abs(got - want).max() < 1e-10 * scale


ROUND_TRIP_FIELDS = (
    "qpos0", "body_pos", "body_quat", "body_mass", "body_inertia", "body_parentid", "jnt_type",
    "jnt_axis", "jnt_pos", "dof_damping", "dof_armature", "site_pos", "site_bodyid", "eq_type",
    "eq_obj1id", "eq_obj2id", "eq_data", "eq_solref", "eq_solimp", "geom_size", "geom_type",
    "tendon_length0", "numeric_data", "text_data", "tuple_objid", "tuple_objtype", "tuple_objprm")


def xml_precision(digits: int | None) -> int | None:
    """Set MuJoCo's XML writer precision (a private libmujoco symbol; None if it is missing)."""
    import ctypes

    libs = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*"))
    try:
        lib = ctypes.CDLL(str(libs[0]))
        old = lib._mjPRIVATE__get_xml_precision()
    except (IndexError, OSError, AttributeError):
        return None
    if digits is not None:
        lib._mjPRIVATE__set_xml_precision(digits)
    return old


@pytest.mark.parametrize("make", ["wiper_linkage2", "suspension"])
def test_round_trip_through_mj_save_last_xml(make, tmp_path):
    """mujoco 4.0.1 writes 6 significant digits by default: the re-saved file keeps every name,
    type and metadata entry but moves sites by ~1e-6 relative. At 17 digits it is bit-identical."""
    if make == "suspension":
        model, design, pose = suspension()
    else:
        model, res = synthesized(make)
        design, pose = res.design, res.coordinates["1"]
    m1 = load(export_mjcf(model, design, pose), tmp_path)
    mujoco.mj_saveLastXML(str(tmp_path / "saved6.xml"), m1)
    m6 = mujoco.MjModel.from_xml_path(str(tmp_path / "saved6.xml"))
    for field in ROUND_TRIP_FIELDS:
        a, b = getattr(m1, field), getattr(m6, field)
        if field == "text_data" or np.asarray(a).dtype.kind in "iu":
            assert bytes(a) == bytes(b) if field == "text_data" else np.array_equal(a, b), field
        else:
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5 * float(np.abs(m1.site_pos).max()),
                                       err_msg=field)
    for obj, count in (("site", "nsite"), ("body", "nbody"), ("joint", "njnt"), ("equality", "neq"),
                       ("tendon", "ntendon")):
        n = getattr(m1, count)
        assert [getattr(m1, obj)(i).name for i in range(n)] == [getattr(m6, obj)(i).name for i in range(n)]
    old = xml_precision(17)
    if old is None:
        pytest.skip("libmujoco has no XML precision setting here")
    try:
        mujoco.mj_saveLastXML(str(tmp_path / "saved17.xml"), m1)
    finally:
        xml_precision(old)
    m17 = mujoco.MjModel.from_xml_path(str(tmp_path / "saved17.xml"))
    for field in ROUND_TRIP_FIELDS:
        a, b = getattr(m1, field), getattr(m17, field)
        assert bytes(a) == bytes(b) if field == "text_data" else np.array_equal(a, b), field
    assert m1.opt.integrator == m17.opt.integrator == mujoco.mjtIntegrator.mjINT_DISCRETE
    assert equality_residual(m17) == equality_residual(m1)
    site = "3" if make != "suspension" else "9"
    values = np.linspace(0.0, 2 * math.pi, 9) if make != "suspension" else np.linspace(0.0, 0.04, 5)
    np.testing.assert_array_equal(sweep(m1, values, [site]), sweep(m17, values, [site]))


# -- spatial ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("rods", ["auto", "body"])
def test_spatial_suspension_assembled_and_swept(rods, tmp_path):
    model, design, pose = suspension()
    m = load(export_mjcf(model, design, pose, rods=rods), tmp_path)
    assert equality_residual(m) < 1e-12
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    if rods == "auto":  # five two-site tendons whose lengths at qpos0 are the design lengths
        assert m.ntendon == 5 and m.nbody == 2
        for a, b in RODS:
            assert d.ten_length[m.tendon(f"rod_{a}_{b}").id] == pytest.approx(design[f"L{a}_{b}"], abs=1e-12)
    else:
        assert m.ntendon == 0 and m.nbody == 7
    j = m.joint("drive")
    assert j.type[0] == mujoco.mjtJoint.mjJNT_SLIDE
    np.testing.assert_array_equal(j.axis, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(m.body_pos[j.bodyid[0]], KNUCKLE["11"], atol=1e-15)  # origin = driven point
    assert text(m, "natsynth:drive") == "coordinate z"
    np.testing.assert_allclose(m.numeric("natsynth:drive_range").data, [-0.05, 0.05])
    assert text(m, "natsynth:wheel") == "left"
    assert [n for _, n, _ in tuple_names(m, "natsynth:wheel")] == ["11", "12"]
    assert m.geom("wheel").type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
    # the sweep against synth's analysis of the same geometry
    drive = Drive.from_meta(model.meta["drive"])
    values = np.linspace(0.0, 0.05, 11).tolist() + np.linspace(0.05, -0.05, 21).tolist()
    ref = Analysis(model, design, pose, drive).sweep(np.array(values))
    assert ref.complete, ref.message
    got = sweep(m, np.array(values), list(KNUCKLE))
    want = np.array([[c[p] for p in KNUCKLE] for c in ref.coordinates])
    assert np.abs(got - want).max() < 1e-10


def test_spatial_rssr_hinge_about_a_line_and_rod_tendon(tmp_path):
    model, design, pose = rssr()
    with pytest.raises(ExportError, match="spatial crank"):
        export_assembled(model, design, pose)  # synth's analysis cannot polish a spatial crank pose
    m = load(export_mjcf(model, design, pose), tmp_path)  # exact: the exporter's check passes it as it is
    assert equality_residual(m) < 1e-12
    assert m.ntendon == 1  # the coupler 1-2 between the crank and the rocker
    rocker = m.joint("rocker:hinge")
    axis = np.subtract(pose["B2"], pose["B1"])
    np.testing.assert_allclose(rocker.axis, axis / np.linalg.norm(axis), atol=1e-15)
    values = 0.3 + np.linspace(0.0, 1.5, 16)
    got = sweep(m, values, ["A", "B1", "B2", "1", "2"])
    # MuJoCo keeps every rigid distance of the design and the crank angle it is given
    for (a, b), length in (((3, 4), "L12"), ((1, 4), "LB1"), ((2, 4), "LB2"), ((0, 3), "LA")):
        np.testing.assert_allclose(np.linalg.norm(got[:, a] - got[:, b], axis=1), design[length], atol=1e-12)
    np.testing.assert_allclose(np.arctan2(got[:, 3, 1], got[:, 3, 0]), values, atol=1e-12)
    assert np.ptp(got[:, 4, 0]) > 0.01  # the rocker really moves


# -- robustness -----------------------------------------------------------------------------------
def test_awkward_names_are_escaped_and_unique(tmp_path):
    """Whitespace and % are encoded (MuJoCo tuples split on whitespace); a body may be called world."""
    model, res = synthesized("fourbar_path")
    m = Model(2, ["0"], name="odd names")
    rename = {"A": "pivot A", "B": "B%", "1": "1", "2": "2:world", "3": "3"}
    pose = {rename[k]: v for k, v in res.coordinates["1"].items()}
    for old, new in rename.items():
        e = model.entities[old]
        if e.kind == "fixed":
            m.point(new, fixed=list(pose[new]))
        else:
            m.point(new, initial=list(pose[new]))
    for a, b in (("A", "1"), ("1", "2"), ("2", "B"), ("1", "3"), ("2", "3")):
        pa, pb = rename[a], rename[b]
        m.add("distance", points=[pa, pb], length=float(np.linalg.norm(np.subtract(pose[pa], pose[pb]))))
    m.meta = {"body": [{"name": "world", "points": ["pivot A", "1"]},
                       {"name": "coupler", "points": ["1", "2:world", "3"]},
                       {"name": "rocker B", "points": ["B%", "2:world"]}],
              "drive": {"kind": "crank", "pivot": "pivot A", "point": "1"}}
    mm = load(export_mjcf(m, {}, pose), tmp_path)
    assert equality_residual(mm) < 1e-12
    names = [n for _, n, _ in tuple_names(mm, "natsynth:points")]
    assert names == ["pivot%20A", "B%25", "1", "2:world", "3"]
    assert mm.body("world#2").id > 0 and mm.body("rocker%20B").id > 0
    assert mm.site("2%3Aworld:rocker%20B").id >= 0  # the loop site of point "2:world" on "rocker B"


def test_spec_without_bodies_exports_rods_from_distances(tmp_path):
    model, res = synthesized("wiper_linkage1")
    bare = model.copy()
    del bare.meta["body"]
    m = load(export_mjcf(bare, res.design, res.coordinates["1"]), tmp_path)
    assert equality_residual(m) < 1e-12
    assert m.body("crank").id > 0  # the crank A-1 from the distance constraint labelled "crank"


def test_unexportable_inputs_fail_clearly():
    model, res = synthesized("fourbar_path")
    pose = dict(res.coordinates["1"])
    with pytest.raises(ExportError, match="no coordinates for point '2'"):
        export_mjcf(model, res.design, {k: v for k, v in pose.items() if k != "2"})
    far = {**pose, "2": [pose["2"][0] + 50.0, pose["2"][1]]}
    with pytest.raises(ExportError, match="does not assemble"):
        export_mjcf(model, res.design, far)
    with pytest.raises(ExportError, match="integrator"):
        export_mjcf(model, res.design, pose, integrator="rk4")


def test_implicitfast_fallback_sweeps(tmp_path):
    model, design, pose = suspension()
    m = load(export_mjcf(model, design, pose, integrator="implicitfast"), tmp_path)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST and m.opt.timestep == 0.001
    got = sweep(m, np.array([0.02]), ["11"], steps=200)
    assert abs(got[0, 0, 2] - 0.02) < 1e-8


RENDER = """
import sys, mujoco
m = mujoco.MjModel.from_xml_path(sys.argv[1]); d = mujoco.MjData(m); mujoco.mj_forward(m, d)
r = mujoco.Renderer(m, 120, 160); r.update_scene(d, camera="overview"); img = r.render()
print(img.shape, float(img.std()))
"""


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_renders_offscreen_if_a_gl_backend_works(tmp_path):
    model, design, pose = suspension()
    path = tmp_path / "s.xml"
    write_mjcf(path, export_mjcf(model, design, pose))
    for gl in ("egl", "osmesa"):
        try:
            p = subprocess.run([sys.executable, "-c", RENDER, str(path)], capture_output=True, text=True,
                               timeout=60, env={**os.environ, "MUJOCO_GL": gl})
        except subprocess.TimeoutExpired:
            continue
        if p.returncode == 0:
            shape, std = p.stdout.split(")")
            assert shape.strip() == "(120, 160, 3" and float(std) > 1.0  # not a blank image
            return
    pytest.skip("no offscreen OpenGL backend (egl, osmesa) works here")


def slider_crank() -> tuple[Model, dict[str, float], dict[str, list[float]]]:
    """Offset slider-crank: crank A-1 (1), conrod 1-2 (3), slider point 2 on the line y = 0.5."""
    m = Model(2, ["0"], name="slider_crank")
    c = math.cos(0.4), math.sin(0.4)
    p1 = [c[0], c[1]]
    p2 = [p1[0] + math.sqrt(9.0 - (0.5 - p1[1]) ** 2), 0.5]
    m.point("A", fixed=[0.0, 0.0])
    m.point("1", initial=p1)
    m.point("2", initial=p2)
    m.design_variable("LA", 1.0, fixed=True)
    m.design_variable("L12", 3.0, fixed=True)
    m.add("distance", label="crank", points=["A", "1"], length="LA")
    m.add("distance", label="conrod", points=["1", "2"], length="L12")
    m.add("coordinate", label="slider", point="2", axis="y", value=0.5)
    m.meta = {"body": [{"name": "crank", "points": ["A", "1"]}, {"name": "conrod", "points": ["1", "2"]}],
              "drive": {"kind": "crank", "pivot": "A", "point": "1"}}
    return m, {"LA": 1.0, "L12": 3.0}, {"A": [0.0, 0.0], "1": p1, "2": p2}


def test_coordinate_constraint_becomes_a_slider(tmp_path):
    model, design, pose = slider_crank()
    m = load(export_mjcf(model, design, pose), tmp_path)
    assert equality_residual(m) < 1e-12
    slide = m.joint("slider@2:slide_x")
    assert slide.type[0] == mujoco.mjtJoint.mjJNT_SLIDE and m.body_parentid[slide.bodyid[0]] == 0
    values = 0.4 + np.linspace(0.0, 2 * math.pi, 41)
    drive = Drive.from_meta(model.meta["drive"])
    ref = Analysis(model, design, pose, drive).sweep(values)
    assert ref.complete, ref.message
    got = sweep(m, values, ["1", "2"])
    want = np.array([[pad(c[p], 2) for p in ("1", "2")] for c in ref.coordinates])
    assert np.abs(got - want).max() < 1e-10
    assert np.ptp(got[:, 1, 0]) > 1.9  # the slider strokes twice the crank length


def test_constraint_mujoco_would_not_enforce_is_refused():
    model, design, pose = slider_crank()
    model.add("cross2d", label="between_bodies", points=["A", "1", "2"], value=0.1)
    with pytest.raises(ExportError, match="between_bodies"):
        export_mjcf(model, design, pose, check_pose=False)
    xml = export_mjcf(model, design, pose, check_pose=False, strict=False)
    m = mujoco.MjModel.from_xml_string(xml)
    assert text(m, "natsynth:unrepresented") == "between_bodies"


def test_pose_is_polished_onto_the_design(tmp_path):
    """A pose 1e-6 off its design (a synthesis tolerance) is refused by the exporter, which moves no
    pose, and written as the design's own assembly once the caller has polished it."""
    model, design, pose = suspension()
    rng = np.random.default_rng(7)
    noisy = {p: (list(np.add(c, 1e-6 * rng.standard_normal(3))) if p in KNUCKLE else c)
             for p, c in pose.items()}
    with pytest.raises(ExportError, match="does not assemble"):
        export_mjcf(model, design, noisy)
    m = load(export_assembled(model, design, noisy), tmp_path)
    assert equality_residual(m) < 1e-12
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for a, b in RODS:
        assert d.ten_length[m.tendon(f"rod_{a}_{b}").id] == pytest.approx(design[f"L{a}_{b}"], abs=1e-12)
    assert 1e-7 < m.numeric("natsynth:pose_correction").data[0] < 1e-5
    assert m.numeric("natsynth:pose_residual").data[0] < 1e-14
    with pytest.raises(ExportError, match="moves point"):
        export_assembled(model, design, noisy, max_correction=1e-8)


def test_per_precision_point_constraints_are_not_geometry():
    """A branch guard (value per precision point) neither assembles nor needs MuJoCo."""
    model, design, pose = slider_crank()
    model.add("cross2d", label="guard", points=["A", "1", "2"], value={"0": 0.25})
    m = mujoco.MjModel.from_xml_string(export_mjcf(model, design, pose))
    assert text(m, "natsynth:unrepresented") is None
    assert equality_residual(m) < 1e-12
