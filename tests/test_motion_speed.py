"""The motion strategy's answers, pinned while it is made faster (issue 12, item 5).

The expected values were recorded from commit eab8d4d (main's HEAD when the dense block pose
solves, the single binding per solve and the model copy without ``copy.deepcopy`` went in), by
``synthesize_on_motion(load_spec(example), **options)`` on that code: designs, total and
per-stage Gauss-Newton iterations, status, acceptance and the motion check's verdict.

Designs agree to 1e-8 of the design's norm, not to the last bit: a motion-valid synthesis stops
when ΦᵀΦ falls by less than 1e-3 in an iteration (``rtol``), so its design is a point on the
Gauss-Newton path and carries the rounding of every step. Measured on eab8d4d itself, the same
code with ``NATSYNTH_FUSE=0`` (the same arithmetic in another order) moves the five-link curve's
design by 2.2e-9 of its norm (1.6e-9 m); the faster pose solves move it by 1.0e-9.

That bound holds only where the design is determined. The paper's five-link from the kinematic
start solves 57 equations in 64 unknowns (rank 57): its solutions form a 7-dimensional family, and
which member Gauss-Newton lands on follows the rounding of every step, along directions no
equation restores (another machine's BLAS moved it by 1.2e-7 of its norm). There the test pins
what is reproducible: the equations hold, the family's dimension and which design variables it
leaves free, and the fixed ones exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers.motion import MotionProblem
from natsynth.synth.strategies.motion import synthesize_on_motion
from natsynth.synth.synthesis import load_spec, motion_check

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

RECORDED = {
    'motion': ('five_link_motion.toml', {}, dict(
        iterations=32, stages=[2, 32], status=2, accepted=True,
        motion_ok=True, design={
        'L1_6': 0.29697539292652964,
        'L2_7': 0.29451631699001496,
        'L3_8': 0.251960123969597,
        'L4_9': 0.43457865988376976,
        'L5_10': 0.4290925268052125,
        'k6_x': -0.132487505042537,
        'k6_y': -0.06632322551889361,
        'k6_z': 0.31706871545349247,
        'k7_x': -0.13691523147165222,
        'k7_y': -0.09927540583803494,
        'k7_z': 0.3503899447132212,
        'k8_x': -0.13317552584477027,
        'k8_y': -0.15343289444152808,
        'k8_z': 0.0002357120976225588,
        'k9_x': -0.059318193764554376,
        'k9_y': 0.016726543600503217,
        'k9_z': -0.12195145365523541,
        'k10_x': -0.035109254171631764,
        'k10_y': -0.03269400508974982,
        'k10_z': -0.08739749897068665,
        'b12': -0.082})),
    'curve': ('five_link_curve.toml', {}, dict(
        iterations=36, stages=[36], status=2, accepted=True,
        motion_ok=True, design={
        'L1_6': 0.3936508731339072,
        'L2_7': 0.37906274373090343,
        'L3_8': 0.32641110063131906,
        'L4_9': 0.46305770572095817,
        'L5_10': 0.45937350565870216,
        'k6_x': -0.18726531508462413,
        'k6_y': 0.0180037392557403,
        'k6_z': 0.30143038135136363,
        'k7_x': -0.17493608403860147,
        'k7_y': 0.01964507548171677,
        'k7_z': 0.3257667998907272,
        'k8_x': -0.2067473197384065,
        'k8_y': -0.09629277602764444,
        'k8_z': -0.01766183823743843,
        'k9_x': -0.10140608261872339,
        'k9_y': 0.0629059527132547,
        'k9_z': -0.09271410455002675,
        'k10_x': -0.025907907357900214,
        'k10_y': 0.009062400527742256,
        'k10_z': -0.12455641121859846,
        'b12': -0.082})),
    'paper_kinematic': ('five_link_paper.toml', {'start': 'kinematic', 'check': True}, dict(
        iterations=21, stages=[21], status=1, accepted=False,
        motion_ok=False, undetermined=7, fixed=['L11_12'], design={
        'L1_6': 0.4285895013199626,
        'L2_7': 0.3773851877211944,
        'L3_8': 0.5997249655614735,
        'L4_9': 0.5310093289995358,
        'L5_10': 0.5590908003636681,
        'L6_11': 0.6021357898487973,
        'L9_11': 0.14879030020295447,
        'D6_12': 0.017753981931406836,
        'D6_9': -0.08602214666773486,
        'D9_12': -0.0027971841405614924,
        'c7_1': 1.8931449776750215,
        'c7_2': -2.712471522214602,
        'c7_3': 1.5599835301143103,
        'c8_1': 6.869029198740733,
        'c8_2': -4.401014629138485,
        'c8_3': 2.351929806495532,
        'c10_1': 1.0339412177190674,
        'c10_2': -1.6361951529561805,
        'c10_3': 0.046471114855838075,
        'L11_12': 0.082})),
}


@pytest.mark.parametrize("name", list(RECORDED))
def test_motion_strategy_answers_unchanged(name):
    spec, options, want = RECORDED[name]
    sr = synthesize_on_motion(load_spec(EXAMPLES / spec), motion_check=motion_check, **options)
    assert sr.iterations == want["iterations"]
    assert [s["iterations"] for s in sr.strategy.stages] == want["stages"]
    assert sr.status == want["status"] and sr.accepted == want["accepted"]
    assert (None if sr.strategy.motion is None else bool(sr.strategy.motion.ok)) == want["motion_ok"]
    assert list(sr.design) == list(want["design"])
    got = np.array([sr.design[k] for k in want["design"]])
    ref = np.array(list(want["design"].values()))
    free = sr.rank.undetermined_design
    if sr.rank.undetermined_directions == 0:
        assert np.abs(got - ref).max() <= 1e-8 * np.linalg.norm(ref)
        return
    assert sr.rank.undetermined_directions == want["undetermined"]
    assert free == [k for k in want["design"] if k not in want["fixed"]]
    assert sr.strategy.stages[-1]["status"] == "solved"
    assert sr.objective_final <= 1e-20       # the motion strategy's cost_tol
    for k in want["fixed"]:
        assert sr.design[k] == want["design"][k]


def test_block_pose_solves_match_sparse_lu():
    """The dense per-precision-point pose blocks give the linearisation (F, G, dq/db) and the
    chord step of one sparse LU of the whole pose Jacobian."""
    from natsynth.synth.analysis.assembly import drive_values, kinematic_poses, reference_point

    m = load_spec(EXAMPLES / "five_link_motion.toml")
    p = Problem.from_model(m)
    travel = drive_values(m, p)
    ref = reference_point(m, travel)
    poses, _ = kinematic_poses(m, p.design_values(p.x0), p.coordinates(p.x0)[ref], travel, 0.02, travel[ref])
    for e in m.entities.values():
        if e.kind == "moving":
            e.initial = {pp: np.asarray(poses[pp][e.name], float) for pp in m.precision_points}
    mp = MotionProblem(m, travel)
    assert mp.blocks is not None and mp.blocks.N == 3
    x0 = mp.problem.x0
    q, ok = mp.assemble(x0[:mp.nq], x0[mp.nq:])
    assert ok
    b = x0[mp.nq:]
    F, G, dq_db, lu = mp.linearise(q, b)
    sparse = object.__new__(MotionProblem)
    sparse.__dict__.update(mp.__dict__, blocks=None)
    F2, G2, dq_db2, lu2 = sparse.linearise(q, b)
    assert np.array_equal(F, F2)
    assert np.allclose(G, G2, rtol=1e-10, atol=1e-12 * np.abs(G2).max())
    assert np.allclose(dq_db, dq_db2, rtol=1e-10, atol=1e-12 * np.abs(dq_db2).max())
    r = mp.pa.residual(np.concatenate([q + 1e-3, b]))
    assert np.allclose(lu.solve(r), lu2.solve(r), rtol=1e-10, atol=1e-14)


def test_model_copy_is_independent():
    m = load_spec(EXAMPLES / "five_link_motion.toml")
    c = m.copy()
    moving = next(e for e in c.entities.values() if e.kind == "moving")
    pp = m.precision_points[0]
    before = m.entities[moving.name].initial[pp].copy()
    moving.initial[pp][:] += 1.0
    next(iter(c.design.values())).value += 1.0
    c.constraints[0].fields["__probe__"] = 1
    c.meta.setdefault("analysis", {})["__probe__"] = 1
    assert np.array_equal(m.entities[moving.name].initial[pp], before)
    assert next(iter(m.design.values())).value != next(iter(c.design.values())).value
    assert "__probe__" not in m.constraints[0].fields and "__probe__" not in m.meta.get("analysis", {})
    assert c.precision_points == m.precision_points and c.precision_points is not m.precision_points


def test_reused_setup_gives_a_fresh_compile_bit_for_bit():
    """compile_model on a second model of the same structure (other design values and poses)
    takes the first one's set-up and evaluates exactly as that model's own compile."""
    from natsynth.synth.core.reuse import compile_model

    m1 = load_spec(EXAMPLES / "five_link_motion.toml")
    m2 = m1.copy()
    for v in m2.design.values():
        v.value *= 1.01
    for e in m2.entities.values():
        for pp in e.initial:
            e.initial[pp] = e.initial[pp] + 1e-3
    p1 = compile_model(m1)
    p2, fresh = compile_model(m2), Problem.from_model(m2)
    assert p2.kernel is p1.kernel                   # the set-up is shared, not rebuilt
    assert p2.model is m2 and np.array_equal(p2.x0, fresh.x0) and np.array_equal(p2.consts, fresh.consts)
    assert not np.array_equal(p2.consts, p1.consts)
    x = fresh.x0 * (1 + 1e-4)
    assert np.array_equal(p2.residual(x), fresh.residual(x))
    assert np.array_equal(p2.jacobian(x).toarray(), fresh.jacobian(x).toarray())
    assert p2.design_values(x) == fresh.design_values(x) and p2.cost(x) == fresh.cost(x)
    m3 = m1.copy()
    m3.constraints[0].weight = 2.0                  # another structure: its own set-up
    assert compile_model(m3).kernel is not p1.kernel


def test_problem_own_values_are_what_bind_sets():
    """Problem.OWN (the values the set-up reuse does not share) is exactly what Problem._bind sets,
    and every other attribute of a fresh problem is set-up: a value added to a problem's model
    outside _bind would be shared between models by mistake, and this fails."""
    from natsynth.synth.core.problem import Problem

    m = load_spec(EXAMPLES / "five_link_motion.toml")
    p = Problem.from_model(m)
    bare = object.__new__(Problem)
    bare._bind(p.layout, p.instances, p.checks)
    assert set(vars(bare)) == set(Problem.OWN)
    q = object.__new__(Problem)
    q.fuse, q.nx = p.fuse, p.nx
    q._bind(p.layout, p.instances, p.checks)
    q._build_pattern()
    assert set(vars(q)) == set(vars(p))  # __init__ is _bind plus the set-up, nothing else
