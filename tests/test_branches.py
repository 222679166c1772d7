"""Branches of a closed circuit: joined through the start, cyclic order, independent of the
configuration the trace starts from — by the solver (synth.analysis.branches) and by MuJoCo
(validate.circuit)."""

import math
from pathlib import Path

import natsynth.validate.circuit as vc
import numpy as np
import pytest
from natsynth.mjcf_export import export_mjcf
from natsynth.synth.analysis.branches import branch_report
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.spec.load import solver_options
from natsynth.synth.synthesis import load_spec, synthesize

from natsynth.cli import main

EX = Path(__file__).resolve().parent.parent / "examples"
EX1_LIMITS_DEG = [72.210733, 38.259889]  # paper Example 1: coupler and rocker collinear (closed form in
#                                          test_paper_examples; here to the 1e-6° the checks use)


def _solve(name):
    m = load_spec(EX / name)
    r = synthesize(m, **solver_options(m))
    return m, r, Drive.from_meta(m.meta["drive"])


@pytest.fixture(scope="module")
def guidance():
    return _solve("fourbar_guidance.toml")


@pytest.fixture(scope="module")
def example1():
    return _solve("fourbar_path.toml")


def _mujoco(tmp_path, m, r, ref, site):
    """MuJoCo's own branch analysis of the design exported at precision point ``ref``."""
    xml = tmp_path / f"m{ref}.xml"
    xml.write_text(export_mjcf(m, r.design, r.coordinates[ref]))
    moving = [n for n, e in m.entities.items() if e.kind != "fixed"]
    trace = vc.trace_circuit(str(xml), moving)
    targets = np.array([np.pad(r.coordinates[p][site], (0, 1)) for p in m.precision_points])
    hits = vc.locate_many(trace, site, targets)
    order, in_order = vc.sequence(trace, hits)
    return trace, hits, order, in_order


def test_guidance_synthesis_is_exact(guidance):
    m, r, _ = guidance
    assert r.solved and r.objective_final < 1e-20
    assert [round(r.design[k], 9) for k in ("L1A", "L12", "L2B")] == [2.5, 2.0, 3.0]


@pytest.mark.parametrize("ref", ["1", "2", "3"])
def test_guidance_poses_on_one_branch_for_every_reference_solver(guidance, ref):
    m, r, drive = guidance
    rep = branch_report(m, r.design, r.coordinates, drive, reference=ref)
    assert rep["circuit_closed"] and len(rep["limit_positions"]) == 2
    assert sorted(round(lm["drive_deg"], 6) for lm in rep["limit_positions"]) == [-97.903208, 97.903208]
    assert [p["branch"] for p in rep["precision_points"]] == [0, 0, 0]
    assert rep["sequence"] == ["1", "2", "3"] and rep["defects"] == []
    assert all(not b["limit_positions_deg"] for b in rep["between"])


@pytest.mark.parametrize("ref", ["1", "3"])
def test_guidance_poses_on_one_branch_for_every_reference_mujoco(tmp_path, guidance, ref):
    m, r, _ = guidance
    trace, hits, order, in_order = _mujoco(tmp_path, m, r, ref, "C")
    assert trace.closed and len(trace.limits) == 2
    assert all(h["reached"] for h in hits)
    assert len({h["branch"] for h in hits}) == 1  # one branch: the start arc is joined
    assert order == [0, 1, 2] and in_order


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_guidance_run_passes_with_reference_3(tmp_path, capsys):
    spec = tmp_path / "g.toml"
    spec.write_text((EX / "fourbar_guidance.toml").read_text() + '\n[analysis]\nreference = "3"\n')
    assert main(["run", str(spec), "--out", str(tmp_path / "o"), "--steps", "31"]) == 0
    assert "RESULT: PASS" in capsys.readouterr().out


@pytest.mark.parametrize("ref", ["1", "3", "5"])
def test_example1_branch_defect_for_every_reference_solver(example1, ref):
    m, r, drive = example1
    rep = branch_report(m, r.design, r.coordinates, drive, reference=ref)
    assert rep["defects"] == ["branch"]
    assert [p["branch"] for p in rep["precision_points"]] == [0, 0, 0, 0, 1]
    np.testing.assert_allclose(sorted(lm["drive_deg"] for lm in rep["limit_positions"]),
                               sorted(EX1_LIMITS_DEG), atol=1e-6)
    passes = [b for b in rep["between"] if b["limit_positions_deg"]]
    assert [(b["from"], b["to"]) for b in passes] == [("4", "5")]
    assert passes[0]["limit_positions_deg"] == pytest.approx([72.210733], abs=1e-6)


@pytest.mark.parametrize("ref", ["1", "5"])
def test_example1_branch_defect_mujoco_and_trace_closes_next_to_a_limit(tmp_path, example1, ref):
    """P5 is 0.075° from the limit: a trace started there must still close after the two limits."""
    m, r, _ = example1
    trace, hits, order, _ = _mujoco(tmp_path, m, r, ref, "3")
    assert trace.closed and trace.message == "circuit closed"
    np.testing.assert_allclose(sorted(math.degrees(lm["drive"]) for lm in trace.limits), sorted(EX1_LIMITS_DEG),
                               atol=1e-6)
    assert all(h["reached"] and h["distance_rel"] < 1e-6 for h in hits)
    b = [h["branch"] for h in hits]
    assert b[0] == b[1] == b[2] == b[3] != b[4]
    assert order == [0, 1, 2, 3, 4]


def _wiper_at(angles_deg):
    """wiper_linkage1's design (a crank that turns fully) at the given crank angles."""
    m, r, drive = _solve("wiper_linkage1.toml")
    an = Analysis(m, r.design, r.coordinates["1"], drive)
    names = [f"p{i}" for i in range(len(angles_deg))]
    coords = {}
    for n, a in zip(names, angles_deg):
        sw = an.sweep(np.radians([a]), q_start=an.q0)
        assert sw.complete
        coords[n] = sw.coordinates[0]
    m.precision_points = names
    return m, r, drive, coords


def test_full_turn_function_generator_is_ordered_cyclically():
    """359.9° is not "before" 0.3°: a full-turn crank meets the points in order from any start."""
    m, r, drive, coords = _wiper_at([0.3, 120.0, 240.0, 359.9])
    for ref in ("p0", "p3"):  # from either side of 0°
        rep = branch_report(m, r.design, coords, drive, reference=ref)
        assert rep["full_rotation"] and rep["in_order"], ref
        assert rep["sequence"] == ["p0", "p1", "p2", "p3"] and rep["defects"] == []
    m, r, drive, coords = _wiper_at([0.3, 240.0, 120.0, 359.9])
    rep = branch_report(m, r.design, coords, drive)
    assert rep["defects"] == ["order"]


@pytest.mark.parametrize("ref", ["p0", "p3"])
def test_full_turn_order_is_cyclic_in_mujoco(tmp_path, ref):
    m, r, drive, coords = _wiper_at([0.3, 120.0, 240.0, 359.9])
    xml = tmp_path / "w.xml"
    xml.write_text(export_mjcf(m, r.design, coords[ref]))
    trace = vc.trace_circuit(str(xml), ["1", "2"])
    assert trace.closed and not trace.limits
    # a rocker tip alone is ambiguous (it passes each position twice a turn): match both tips
    hits = vc.locate_many(trace, ["1", "2"], np.array([np.concatenate([np.pad(coords[p][n], (0, 1)) for n in "12"])
                                                       for p in m.precision_points]))
    assert all(h["reached"] for h in hits)
    assert vc.sequence(trace, hits) == ([0, 1, 2, 3], True)
    shuffled = [hits[0], hits[2], hits[1], hits[3]]  # prescribed 0.3°, 240°, 120°, 359.9°: out of order
    assert vc.sequence(trace, shuffled)[1] is False


def test_many_precision_points_on_one_branch(tmp_path, example1):
    """Example 1's mechanism at 300 crank angles of its first branch: all located, one branch, in
    order, by the solver and by MuJoCo (the located drive is the one the points were made at)."""
    m, r, drive = example1
    an = Analysis(m, r.design, r.coordinates["1"], drive)
    angles = np.linspace(40.0, 72.0, 300)
    sw = an.sweep(np.radians(angles))
    assert sw.complete
    names = [str(i) for i in range(len(angles))]
    coords = dict(zip(names, sw.coordinates))
    m2 = load_spec(EX / "fourbar_path.toml")
    m2.precision_points = names
    rep = branch_report(m2, r.design, coords, drive, reference="150")
    assert rep["defects"] == [] and len(rep["sequence"]) == 300
    xml = tmp_path / "m.xml"
    xml.write_text(export_mjcf(m, r.design, r.coordinates["1"]))
    trace = vc.trace_circuit(str(xml), ["1", "2", "3"])
    hits = vc.locate_many(trace, "3", np.array([np.pad(c["3"], (0, 1)) for c in sw.coordinates]))
    assert all(h["reached"] for h in hits) and len({h["branch"] for h in hits}) == 1
    np.testing.assert_allclose(np.degrees([h["drive"] for h in hits]), angles, atol=1e-6)
    order, in_order = vc.sequence(trace, hits)
    assert in_order and len(order) == 300
