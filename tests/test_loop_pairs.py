"""Pairs that close a loop of the kinematic tree (prismatic, cylindrical, universal): MuJoCo cannot
close them with connects, so the exporter puts the pair's own joints on a proxy body hung from the
parent and welds it to the child. Checked on the Whitworth quick-return (its slot closes the loop)
against the textbook's closed form, in a plane and in space, and on the RUSR with its universal
pair off the tree."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest
from natsynth.mjcf_export import export_mjcf
from natsynth.synth.spec.load import model_from_dict
from test_joint_export import RUSR, _agree, _joints, _round_trip

SPECS = Path(__file__).parent / "specs"
R_CRANK, D_PIVOTS = 0.3, 0.6


def _quick_return(name: str, theta_deg: float = 30.0):
    doc = tomllib.loads((SPECS / name).read_text())
    dim = doc["mechanism"]["dim"]
    th = math.radians(theta_deg)
    a = np.array([R_CRANK * math.cos(th), R_CRANK * math.sin(th), 0.0])
    q = np.array([0.0, -D_PIVOTS, 0.0])
    u = (a - q) / np.linalg.norm(a - q)
    doc["points"]["A"]["initial"] = {"1": a[:dim].tolist()}
    doc["points"]["R"]["initial"] = {"1": (q + u)[:dim].tolist()}
    doc["vectors"]["u"]["initial"] = {"1": u[:dim].tolist()}
    model = model_from_dict(doc)
    coords = {n: list(map(float, e.initial["1"])) for n, e in model.entities.items() if e.kind != "fixed"}
    return model, coords


@pytest.mark.parametrize("spec,pair,types", [
    ("quick_return.toml", "slot", [mujoco.mjtJoint.mjJNT_SLIDE]),
    ("quick_return_3d.toml", "sleeve", [mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE]),
])
def test_loop_closing_slot_is_a_proxy_welded_to_the_block(spec, pair, types, tmp_path):
    model, coords = _quick_return(spec)
    xml = export_mjcf(model, {}, coords)
    m = _round_trip(xml, tmp_path)
    j = _joints(m)
    mine = sorted((k, v) for k, v in j.items() if k.startswith(f"pair@{pair}:"))
    assert sorted(t for _, (t, _) in mine) == sorted(int(t) for t in types)
    u = np.pad(coords["u"], (0, 3 - len(coords["u"])))
    for _, (_, axis) in mine:
        np.testing.assert_allclose(axis, u, atol=1e-12)  # on the rocker's slot
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"pair@{pair}")
    assert m.body_parentid[b] == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "rocker")
    eqs = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_EQUALITY, e): int(m.eq_type[e]) for e in range(m.neq)}
    assert eqs == {"drive": mujoco.mjtEq.mjEQ_JOINT, f"pair:{pair}": mujoco.mjtEq.mjEQ_WELD}  # no connect
    worst = _agree(model, coords, xml, tmp_path, np.radians(np.linspace(30, 390, 37)), ["A", "R"])
    assert worst < 1e-9


@pytest.mark.parametrize("spec", ["quick_return.toml", "quick_return_3d.toml"])
def test_quick_return_meets_the_textbook_swing_in_mujoco(spec, tmp_path):
    """The rocker's extremes are where the slot is tangent to the crank circle (crank at 330 and 210
    deg here), at +-asin(r/d) = 30 deg from the line of centres; forward and return strokes take
    180 +- 2 asin(r/d), i.e. 240 and 120 deg of crank (time ratio 2)."""
    from natsynth.validate import sweep

    model, coords = _quick_return(spec)
    path = tmp_path / "m.xml"
    path.write_text(export_mjcf(model, {}, coords))
    crank = np.arange(30.0, 391.0, 2.0)  # holds 210 and 330
    meas = sweep(path, values=np.radians(crank))
    assert meas.ok
    r = meas.path("R") - [0.0, -D_PIVOTS, 0.0]
    rocker = np.degrees(np.arctan2(r[:, 0], r[:, 1]))  # from the line of centres (+y), positive toward +x
    swing = math.degrees(math.asin(R_CRANK / D_PIVOTS))
    at = {float(c) % 360: a for c, a in zip(crank, rocker)}
    assert at[330.0] == pytest.approx(swing, abs=1e-9)
    assert at[210.0] == pytest.approx(-swing, abs=1e-9)
    assert np.all(np.abs(rocker) <= swing + 1e-9)
    # strokes: from the +30 extreme (330) forward through 0 deg crank to the -30 one (210 + 360 = 570)
    forward = (210.0 + 360.0) - 330.0
    assert forward == pytest.approx(180 + 2 * swing) and 360 - forward == pytest.approx(180 - 2 * swing)
    assert forward / (360 - forward) == pytest.approx(2.0)
    # and the rocker really is monotone on each stroke: it turns back only at the two extremes
    turns = np.flatnonzero(np.diff(np.sign(np.diff(rocker))) != 0) + 1
    assert sorted(float(crank[k]) % 360 for k in turns) == [210.0, 330.0]


def test_loop_closing_universal_in_the_rusr(tmp_path):
    """The RUSR with its rocker first: the tree reaches the coupler through the ball at C, so the
    universal at B closes the loop: its two hinges on a proxy on the crank, welded to the coupler."""
    doc = tomllib.loads(RUSR)
    doc["drive"] = {"kind": "joint", "joint": "input"}
    doc["body"] = [doc["body"][2], doc["body"][0], doc["body"][1]]
    doc["joint"][3]["bodies"] = ["rocker", "coupler"]
    phi = math.radians(109.88543353184927)
    c = [0.4, 0.8 + 0.5 * math.cos(phi), 0.3 + 0.5 * math.sin(phi)]
    v = np.cross([0, 0, 1.0], np.subtract(c, [0.3, 0, 0]))
    doc["points"]["C"]["initial"] = {"1": c}
    model = model_from_dict(doc)
    coords = {n: list(map(float, e.initial["1"])) for n, e in model.entities.items() if e.kind != "fixed"}
    coords["v"] = list(v / np.linalg.norm(v))
    xml = export_mjcf(model, {}, coords)
    m = _round_trip(xml, tmp_path)
    j = _joints(m)
    assert j["pair@cross:cross_1"][0] == j["pair@cross:cross_2"][0] == mujoco.mjtJoint.mjJNT_HINGE
    np.testing.assert_allclose(j["pair@cross:cross_1"][1], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(j["pair@cross:cross_2"][1], coords["v"], atol=1e-12)
    assert j["coupler:ball"][0] == mujoco.mjtJoint.mjJNT_BALL
    eqs = sorted(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_EQUALITY, e) for e in range(m.neq))
    assert eqs == ["drive", "pair:cross"]  # B coincides through the weld: no connect for it
    worst = _agree(model, coords, xml, tmp_path, np.radians(np.linspace(0, 120, 13)), ["B", "C"])
    assert worst < 1e-9


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_quick_return_example_synthesises_r_and_runs(tmp_path, capsys):
    """examples/quick_return.toml: three (crank, rocker) pairs from r = 0.3, d = 0.6 give r back
    to 1e-9; `natsynth run` exports the loop-closing slot, MuJoCo meets every pair and swings the
    rocker over 60° (±asin(r/d) = ±30° about the vertical), and the run PASSes."""
    from natsynth.synth import load_spec, synthesize

    from natsynth.cli import main

    spec = Path(__file__).resolve().parent.parent / "examples" / "quick_return.toml"
    r = synthesize(load_spec(spec))
    assert r.solved and r.design["r"] == pytest.approx(R_CRANK, abs=1e-9)
    rc = main(["run", str(spec), "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert rc == 0 and "RESULT: PASS" in out
    assert sum(ln.strip().startswith("[ok  ] targets") for ln in out.splitlines()) == 3
    swing = next(ln for ln in out.splitlines() if "rocker: MuJoCo swing" in ln)
    assert f"swing {2 * math.degrees(math.asin(R_CRANK / D_PIVOTS)):.6f} deg" in swing
