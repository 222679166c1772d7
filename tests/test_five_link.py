"""Paper Example 3 (§4.3): the five-link rear suspension — the paper's model, the original
suspension's motion, a design that is valid on the motion, and the paper's failure mode."""

import math
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.analysis.assembly import design_from_pose, sweep_travel
from natsynth.synth.core.errors import SpecError
from natsynth.synth.core.problem import Problem
from natsynth.synth.strategies.motion import synthesize_on_motion
from natsynth.synth.suspension.motion_check import motion_check
from natsynth.synth.suspension.wheel import segment_distance, wheel_angles
from natsynth.synth.synthesis import load_spec

EXAMPLES = Path(__file__).parent.parent / "examples"


@pytest.fixture(scope="module")
def paper_model():
    return load_spec(EXAMPLES / "five_link.toml")


def test_paper_counts_and_initial_objective(paper_model):
    """57 equations, 64 unknowns, ΦᵀΦ ≈ 1.807 (paper prints 1.8064) from Tables 7-10."""
    p = Problem.from_model(paper_model)
    assert (p.m, p.nx) == (57, 64)
    assert p.cost(p.x0) == pytest.approx(1.8072, abs=5e-4)
    # the wheel-axis length has no unknowns with 11/12 imposed: a target check, not an equation
    assert [c.label for c in p.checks] == ["wheel_axis_11_12"]
    assert max(r.max_abs for r in p.report(p.x0) if r.label == "wheel_axis_11_12") < 1e-12


# --- measures --------------------------------------------------------------------------------
def test_wheel_angle_signs():
    """ISO 8855: camber > 0 top outboard, toe > 0 toe-in, for both sides."""
    c = np.array([0.0, 0.7, 0.0])
    t = math.radians(1.0)
    # left wheel, outboard axis tilted down: top leans out
    cam, toe = wheel_angles(c, c - 0.08 * np.array([0.0, math.cos(t), -math.sin(t)]), "left")
    assert math.degrees(cam) == pytest.approx(1.0) and toe == pytest.approx(0.0)
    # left wheel, outboard axis turned forward: front points inboard (toe-in)
    cam, toe = wheel_angles(c, c - 0.08 * np.array([math.sin(t), math.cos(t), 0.0]), "left")
    assert math.degrees(toe) == pytest.approx(1.0) and cam == pytest.approx(0.0)
    r = np.array([0.0, -0.7, 0.0])
    cam, toe = wheel_angles(r, r + 0.08 * np.array([-math.sin(t), math.cos(t), math.sin(t)]), "right")
    assert math.degrees(cam) == pytest.approx(1.0, abs=1e-3)
    assert math.degrees(toe) == pytest.approx(1.0, abs=1e-3)


def test_segment_distance_against_sampling():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(60, 4, 3))
    d = segment_distance(P[:, 0], P[:, 1], P[:, 2], P[:, 3])
    s = np.linspace(0, 1, 401)
    brute = np.empty(len(P))
    for k in range(0, len(P), 10):   # 10 pairs of 401 x 401 samples at a time: 39 MB, not 772 MB
        Q = P[k:k + 10]
        a = Q[:, None, 0] + s[None, :, None] * (Q[:, 1] - Q[:, 0])[:, None]
        b = Q[:, None, 2] + s[None, :, None] * (Q[:, 3] - Q[:, 2])[:, None]
        brute[k:k + 10] = np.linalg.norm(a[:, :, None] - b[:, None, :], axis=3).min(axis=(1, 2))
    assert np.all(d <= brute + 1e-12)
    np.testing.assert_allclose(d, brute, atol=5e-3)


# --- the original suspension ---------------------------------------------------------------------
def _curves(model, design, pose):
    tr = sweep_travel(model, design, pose, np.linspace(-0.1, 0.1, 41), 0.0)
    assert tr.ok.all(), tr.message
    c = tr.coords
    k0 = int(np.argmin(np.abs(tr.values)))
    cam, toe = wheel_angles(c["11"], c["12"], "left")
    lat = c["11"][:, 1] - c["11"][k0, 1]
    lon = c["11"][:, 0] - c["11"][k0, 0]
    return tr, np.degrees(cam), np.degrees(toe), lat, lon, k0


def test_original_suspension_sweep(paper_model):
    """Paper Fig. 14: 21 mm (bottom) and 14 mm (top) wheel-centre displacement, camber 0.698°.

    The printed design (Tables 9-10, four digits) assembled from Table 8's equilibrium: 3.5 mm of
    assembly correction, camber -0.87°. Rebuilt exactly from Table 8's equilibrium with the axis
    Table 10 implies (12 = (0, 0.686, -0.001)): camber -0.70° = Fig. 14. Either way the lateral
    displacement is 20.2 / 12.4 mm; the paper's 21 / 14 mm match the horizontal displacement
    (lateral and longitudinal together: 20.9 / 13.8 mm)."""
    m = paper_model
    p = Problem.from_model(m)
    pose = p.coordinates(p.x0)["2"]
    printed = {k: v.value for k, v in m.design.items()}
    tr, cam, toe, lat, lon, k0 = _curves(m, printed, pose)
    assert tr.reference_moved == pytest.approx(3.5e-3, abs=0.3e-3)
    assert cam[k0] == pytest.approx(-0.874, abs=0.01)
    assert lat[0] == pytest.approx(-0.0202, abs=3e-4) and lat[-1] == pytest.approx(-0.0124, abs=3e-4)
    pose_orig = dict(pose, **{"12": [0.0, 0.686, -0.001]})
    rebuilt = design_from_pose(m, pose_orig, "2")
    assert rebuilt["D9_12"] == pytest.approx(0.0027, abs=5e-5)   # Table 9, to its four digits
    assert rebuilt["c8_1"] == pytest.approx(6.6349, abs=5e-4)    # Table 10
    tr, cam, toe, lat, lon, k0 = _curves(m, rebuilt, pose_orig)
    assert cam[k0] == pytest.approx(-0.70, abs=0.01)
    assert cam[0] == pytest.approx(0.39, abs=0.02) and cam[-1] == pytest.approx(-3.45, abs=0.02)
    assert lat[0] * 1e3 == pytest.approx(-20.2, abs=0.1) and lat[-1] * 1e3 == pytest.approx(-12.4, abs=0.1)
    horizontal = np.hypot(lat, lon) * 1e3
    assert horizontal[0] == pytest.approx(20.9, abs=0.1) and horizontal[-1] == pytest.approx(13.8, abs=0.1)


# --- the paper's failure mode -----------------------------------------------------------------------
def test_paper_formulation_fails_on_the_motion():
    """ΦᵀΦ 1.8072 → ~1e-28, yet the top precision pose is a mirror image of the knuckle: the
    motion from equilibrium misses it (camber at +100 mm is -4.7°, not 0)."""
    m = load_spec(EXAMPLES / "five_link_paper.toml")
    sr = synthesize_on_motion(m, motion_check=motion_check)
    assert sr.strategy.motion is None    # motion_check = false: the paper did not look
    assert sr.solved and sr.objective_final < 1e-20
    rep = motion_check(sr.strategy.model, sr, baseline=m)
    assert not rep.ok and not rep.branch_ok and not rep.targets_ok
    row = {r["precision_point"]: r for r in rep.precision_points}
    assert row["1"]["on_motion"] and row["2"]["on_motion"] and not row["3"]["on_motion"]
    assert row["3"]["camber_deg"] == pytest.approx(-4.7, abs=0.1)
    c = sr.coordinates

    def hand(pp):
        e6, e9, e12 = (np.subtract(c[pp][k], c[pp]["11"]) for k in ("6", "9", "12"))
        return np.sign(np.cross(e6, e9) @ e12)

    assert hand("3") == -hand("2") == -hand("1")   # PP3 is a mirror image


def test_paper_formulation_from_kinematic_starts_collides():
    """Started as the paper says (poses from a kinematic sweep) the motion does pass through the
    three poses, but rods 1-6 and 2-7 collide and rod 3-8 more than doubles."""
    m = load_spec(EXAMPLES / "five_link_paper.toml")
    sr = synthesize_on_motion(m, start="kinematic", check=True, motion_check=motion_check)
    rep = sr.strategy.motion
    assert sr.objective_final < 1e-20
    assert rep.branch_ok and rep.targets_ok and not rep.ok
    assert rep.rod_clearance < 0.005 and set(rep.rod_clearance_pair) == {"rod_1_6", "rod_2_7"}
    assert rep.rod_length_ratio["rod_3_8"] > 2.0


def test_paper_formulation_with_handedness():
    """The switch in five_link_paper.toml: a bounded knuckle triple product removes the mirror
    image (every pose on the motion), but the motion check still fails the rod lengths."""
    m = load_spec(EXAMPLES / "five_link_paper.toml")
    m.design_variable("V_knuckle", 7.955126534e-4, lower=2e-4)
    m.add("triple", label="knuckle_handedness", a=["11", "6"], b=["11", "9"], c=["11", "12"],
          value="V_knuckle")
    sr = synthesize_on_motion(m, check=True, motion_check=motion_check)
    assert sr.objective_final < 1e-20 and sr.design["V_knuckle"] >= 2e-4
    assert sr.strategy.motion.branch_ok and not sr.strategy.motion.ok
    assert max(sr.strategy.motion.rod_length_ratio.values()) > 2.0


def test_poses_by_analysis_needs_a_square_pose_system():
    m = load_spec(EXAMPLES / "five_link.toml")   # rigid-body guidance: 19 equations, 15 unknowns
    with pytest.raises(SpecError, match="analysis.poses"):
        synthesize_on_motion(m, poses="analysis", motion_check=motion_check)


# --- a design valid on the motion -------------------------------------------------------------------
def _acceptance(rep, worst_camber=None, result=None):
    assert rep.ok, rep.problems
    assert rep.branch_ok and all(r["pose_distance"] < 1e-6 for r in rep.precision_points)
    by_travel = {round(r["travel"], 4): r for r in rep.precision_points}
    for z in (-0.1, 0.1):
        assert abs(by_travel[z]["camber_deg"]) <= 0.05
        assert by_travel[z]["lateral"] == pytest.approx(-0.010, abs=0.0005)
    # lateral is measured from the equilibrium pose, so it is 0 there by construction; what the
    # requirement says is that the equilibrium wheel centre stays where the benchmark has it, to
    # the lateral tolerance (a least-squares compromise: measured 0.09 mm off for five_link_motion)
    if result is not None:
        assert np.allclose(result.coordinates[rep.reference]["11"], [0.0, 0.768, 0.0], atol=0.0005)
    assert all(0.5 <= r <= 2.0 for r in rep.rod_length_ratio.values())
    assert rep.rod_clearance >= 0.005
    if worst_camber is not None:
        assert rep.worst_camber_error_deg <= worst_camber


def test_motion_valid_design():
    """Handedness, assembly-mode guard, rod bounds, minimum change, kinematic starts,
    continuation, poses by analysis: the continuous sweep meets the targets at ±100 mm."""
    m = load_spec(EXAMPLES / "five_link_motion.toml")
    sr = synthesize_on_motion(m, motion_check=motion_check)
    assert sr.accepted, sr.message
    _acceptance(sr.strategy.motion, result=sr)
    assert len(sr.strategy.stages) == 2 and sr.strategy.stages[0]["precision_points"] == ["2"]
    # between the precision points the camber wanders (three points fix it only there)
    assert 0.05 < sr.strategy.motion.worst_camber_error_deg < 0.2
    assert max(sr.strategy.motion.knuckle_moves.values()) < 0.15


def test_curve_design():
    """Camber and lateral prescribed at 21 travel values: |camber| ≤ 0.05° on the whole sweep."""
    m = load_spec(EXAMPLES / "five_link_curve.toml")
    sr = synthesize_on_motion(m, motion_check=motion_check)
    assert sr.accepted, sr.message
    _acceptance(sr.strategy.motion, worst_camber=0.05, result=sr)
    assert sr.strategy.motion.worst_lateral_error < 0.0005
