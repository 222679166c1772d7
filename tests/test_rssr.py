"""The spatial RSSR function generator (examples/rssr_function.toml), written with two revolute
joints and a rod, against the closed form of its loop equation; its MJCF has hinges on the
synthesised axes and MuJoCo meets every precision pair."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from natsynth.mjcf_export import export_mjcf
from natsynth.synth.spec.load import read_toml
from natsynth.synth.synthesis import load_spec, synthesize

EX = Path(__file__).resolve().parent.parent / "examples"
SPEC = EX / "rssr_function.toml"


def closed_form(theta: np.ndarray, phi: np.ndarray, d: float, h: float) -> dict[str, float]:
    """The RSSR with the input axis z through the origin (crank tip (a cos θ, a sin θ, 0)) and the
    output axis x through (0, d, h) (rocker tip (s, d + b cos φ, h + b sin φ)). The loop
    |C − B|² = L² is linear in K = (s²+a²+b²+d²+h²−L², sa, b, a, ab):

        K0 − 2 cos θ K1 + (2d cos φ + 2h sin φ) K2 − 2d sin θ K3 − 2 sin θ cos φ K4 = 0,

    so four pairs give K up to scale (the null vector of a 4×5 matrix) and K4 = K2·K3 fixes the
    scale."""
    M = np.column_stack([np.ones_like(theta), -2 * np.cos(theta), 2 * d * np.cos(phi) + 2 * h * np.sin(phi),
                         -2 * d * np.sin(theta), -2 * np.sin(theta) * np.cos(phi)])
    n = np.linalg.svd(M)[2][-1]
    K = n * n[4] / (n[2] * n[3])
    a, b = K[3], K[2]
    s = K[1] / a
    L = math.sqrt(s * s + a * a + b * b + d * d + h * h - K[0])
    return {"a": a, "b": b, "s": s, "L": L}


@pytest.fixture(scope="module")
def solved():
    model = load_spec(SPEC)
    res = synthesize(model)
    assert res.solved
    return model, res


def test_synthesis_matches_the_closed_form(solved):
    model, res = solved
    doc = read_toml(SPEC)
    j_in, j_out = doc["joint"]
    pps = model.precision_points
    theta = np.radians([j_in["angle_deg"][p] for p in pps])
    phi = np.radians([j_out["angle_deg"][p] for p in pps])
    d, h = doc["points"]["D"]["fixed"][1:]
    want = closed_form(theta, phi, d, h)
    for k, v in want.items():
        assert res.design[k] == pytest.approx(v, rel=1e-9, abs=0), k


def test_mjcf_has_hinges_on_the_synthesised_axes(solved, tmp_path):
    model, res = solved
    xml = export_mjcf(model, res.design, res.coordinates["1"])
    m = mujoco.MjModel.from_xml_string(xml)
    hinges = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j): m.jnt_axis[j].copy()
              for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE}
    np.testing.assert_allclose(hinges["drive"], [0, 0, 1], atol=1e-12)  # the input revolute, driven
    np.testing.assert_allclose(hinges["rocker:output"], [1, 0, 0], atol=1e-12)
    assert m.neq == 2  # the drive and the rod: the revolutes need no loop closure
    out = tmp_path / "saved.xml"
    mujoco.mj_saveLastXML(str(out), m)
    m2 = mujoco.MjModel.from_xml_path(str(out))
    assert np.array_equal(m2.jnt_type, m.jnt_type)
    np.testing.assert_allclose(m2.jnt_axis, m.jnt_axis, atol=1e-6)


def _sweep_at_the_pairs(solved, tmp_path):
    """MuJoCo's sweep of the exported design at the four prescribed inputs, and the outputs asked
    there (deg)."""
    from natsynth.validate import sweep

    model, res = solved
    p = tmp_path / "m.xml"
    p.write_text(export_mjcf(model, res.design, res.coordinates["1"]))
    j_in, j_out = read_toml(SPEC)["joint"]
    pps = model.precision_points
    meas = sweep(p, values=np.radians([j_in["angle_deg"][q] for q in pps]))
    return meas, np.array([j_out["angle_deg"][q] for q in pps])


def test_mujoco_meets_every_precision_pair(solved, tmp_path):
    """Drive the hinge to each input angle in MuJoCo: the rocker's angle about its axis, from the
    sites, equals the prescribed output to 1e-6 deg."""
    meas, want = _sweep_at_the_pairs(solved, tmp_path)
    assert meas.ok
    d = meas.path("C") - meas.path("D")
    got = np.degrees(np.arctan2(d[:, 2], d[:, 1]))  # about x from +y
    assert np.max(np.abs(got - want)) < 1e-6


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_run_checks_every_precision_pair(tmp_path):
    from natsynth.cli import main

    out = tmp_path / "run"
    assert main(["run", str(SPEC), "--out", str(out)]) == 0
    import json

    report = json.loads((out / "validation.json").read_text())
    lines = [c for c in report["checks"] if c["group"] == "targets" and "output:angle" in c["name"]]
    assert len(lines) == 4 and all(c["ok"] for c in lines)
    assert max(c["value"] for c in lines) < 1e-6


def test_output_angle_of_a_spatial_revolute_is_measured_about_its_axis(solved, tmp_path):
    """``[[output]] kind = "angle", joint = "output"``: validate reads the axis and reference from
    the MJCF and measures the rocker's angle about its axis from MuJoCo's sites; at the four inputs
    it is the prescribed output (planar atan2 of the same sites would not be)."""
    model, _ = solved
    out = next(o for o in model.meta["output"] if o["name"] == "rocker")
    assert out["segment"] == ["D", "C"] and out["axis"] == [1.0, 0.0, 0.0] and out["reference"] == [0.0, 1.0, 0.0]
    meas, want = _sweep_at_the_pairs(solved, tmp_path)
    got = meas.angles["rocker"]
    assert np.max(np.abs(got - want)) < 1e-6
    d = meas.path("C") - meas.path("D")
    assert np.max(np.abs(np.degrees(np.arctan2(d[:, 1], d[:, 0])) - want)) > 1.0


@pytest.mark.parametrize("joint,problem", [("nope", "expected the name of a revolute"), ("input", None)])
def test_output_joint_must_be_a_revolute_with_fixed_frame(joint, problem):
    from natsynth.synth.core.errors import SpecError
    from natsynth.synth.spec.load import model_from_dict

    doc = read_toml(SPEC)
    doc["output"][0]["joint"] = joint
    if problem is None:  # the input's axis and reference are fixed: fine
        assert model_from_dict(doc).meta["output"][0]["segment"] == ["A", "B"]
        return
    with pytest.raises(SpecError, match=problem) as e:
        model_from_dict(doc)
    assert e.value.field == "output[0].joint"
