"""The batched paths of round 2 (per-point constants in one stacked evaluation, the batched
Newton corrector of long sweeps, synthesize on a compiled problem) give the numbers of the plain
ones. No timing here: speed is measured by ``benchmarks/run.py``."""

import math
import sys
from pathlib import Path

import natsynth.synth.analysis.kinematics as kin
import numpy as np
import pytest
from natsynth.synth import synthesize
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.core.problem import Problem
from natsynth.synth.spec.load import solver_options
from natsynth.synth.synthesis import load_spec

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"
sys.path.insert(0, str(ROOT / "tests"))
from test_performance_paths import IDS, PROBLEMS  # noqa: E402

RNG = np.random.default_rng(5)


@pytest.fixture(autouse=True)
def _numpy_path(monkeypatch):
    """These tests look inside the numpy sweep (they replace its correctors): pin it, whatever
    NATSYNTH_KERNEL says (the compiled sweep is held to it in tests/test_sweep_kernel.py)."""
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")


@pytest.mark.parametrize("name,p", PROBLEMS, ids=IDS)
def test_stacked_jacobians_with_own_constants_equal_single(name, p):
    X = p.x0 + 0.01 * RNG.standard_normal((5, p.nx))
    C = np.repeat(p.consts[None, :], 5, axis=0) * (1.0 + 0.01 * RNG.standard_normal((5, p.consts.size)))
    J = p.jacobians_z(np.concatenate([X, C], axis=1))
    R = p.residuals_z(np.concatenate([X, C], axis=1))
    assert J is not None
    saved = p.consts.copy()
    try:
        for t in range(5):
            p.consts[:] = C[t]
            np.testing.assert_allclose(J[t], p.jacobian(X[t]).toarray(), rtol=1e-14, atol=1e-14)
            np.testing.assert_allclose(R[t], p.residual(X[t]), rtol=1e-14, atol=1e-14)
    finally:
        p.consts[:] = saved


@pytest.mark.parametrize("name,p", PROBLEMS, ids=IDS)
def test_scattered_jacobian_equals_reference_assembly(name, p):
    """Kinds on their own code scatter exactly the reference COO assembly; the fused kernel
    (other products, same derivatives) agrees to rounding."""
    x = p.x0 + 0.01 * RNG.standard_normal(p.nx)
    ref = p.jacobian_coo(x).toarray()
    plain = Problem(p.layout, p.instances, p.checks, fuse=False)
    np.testing.assert_array_equal(plain.jacobian_dense(x), ref)
    np.testing.assert_array_equal(plain.jacobian(x).toarray(), ref)
    atol = 1e-14 * (1 + np.abs(ref).max())
    np.testing.assert_allclose(p.jacobian_dense(x), ref, rtol=0, atol=atol)
    np.testing.assert_allclose(p.jacobian(x).toarray(), ref, rtol=0, atol=atol)


def _five_link():
    """The benchmark's five-link analysis (square: its sweeps take the batched path) and its
    configuration at travel 0."""
    sys.path.insert(0, str(ROOT))
    from benchmarks import fivelink

    an = fivelink.original_analysis()
    q, _ = an.solve(0.0, an.q0)
    return an, q


def _sequential(an, vals, q, v, monkeypatch):
    with monkeypatch.context() as mp:
        mp.setattr(kin, "BATCH_MIN", 10**9)
        return an.sweep(vals, q_start=q, value_start=v)


def test_batched_sweep_equals_sequential_five_link(monkeypatch):
    an, q = _five_link()
    vals = np.linspace(0.0, 0.1, 201)
    seq = _sequential(an, vals, q, 0.0, monkeypatch)
    bat = an.sweep(vals, q_start=q, value_start=0.0)
    assert seq.complete and bat.complete and bat.message == seq.message
    np.testing.assert_allclose(bat.q, seq.q, rtol=0, atol=1e-11)
    assert bat.coordinates == [an.coordinates(x) for x in bat.q]
    assert float(an.problem.consts[an._slot]) == pytest.approx(0.1, abs=0)


def test_batched_sweep_refuses_a_branch_jump(monkeypatch):
    """A corrected point far from its predicted position is not accepted: the sweep is re-run
    sequentially. Forced by correctors (chord and Newton) that converge onto points moved away
    from their predictions (a jump); the sequential sweep then gives the true configurations.
    The five-link's analysis is square, so its sweep takes the batched path (checked first)."""
    import natsynth.synth.solvers.batched_newton as bn

    an, q = _five_link()
    vals = np.linspace(0.0, 0.1, 200)[1:]
    calls = []
    follow = Analysis._follow
    monkeypatch.setattr(Analysis, "_follow", lambda self, *a, **k: calls.append(len(a[0])) or follow(self, *a, **k))
    honest = an.sweep(vals, q_start=q, value_start=0.0)
    assert calls[-1] < len(vals)  # only the anchors sequentially: the batched sweep was accepted
    used = []
    for name in ("chord_many", "newton_many"):
        orig = getattr(bn, name)

        def jumping(*a, _orig=orig, _name=name, **k):
            used.append(_name)
            qs, conv, res = _orig(*a, **k)
            return qs + 0.5 * an.scale, conv, res  # "converged" somewhere else

        monkeypatch.setattr(bn, name, jumping)
    sw = an.sweep(vals, q_start=q, value_start=0.0)
    assert used and calls[-1] == len(vals)  # the batched attempt was refused; the full sequential sweep ran
    assert sw.complete and np.allclose(sw.q, honest.q, atol=1e-9 * an.scale)


def test_synthesize_on_a_compiled_problem_equals_on_the_model():
    m = load_spec(EX / "wiper_linkage2.toml")
    p = Problem.from_model(m)
    a, b = synthesize(m), synthesize(p)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.iterations == b.iterations and a.outcome == b.outcome and a.warnings == b.warnings


def test_synthesize_again_on_a_compiled_problem_compiles_nothing(monkeypatch):
    """The scaled problem is compiled once and kept on the problem: a second synthesis of the
    same compiled problem scales and compiles nothing, and gives the same answer bit for bit."""
    import natsynth.synth.solvers.scaling as scaling

    m = load_spec(EX / "fourbar_path.toml")
    p = Problem.from_model(m)
    first = synthesize(p)
    calls = []
    for name in ("compile_model", "scaled"):
        orig = getattr(scaling, name)
        monkeypatch.setattr(scaling, name, lambda *a, _o=orig, _n=name, **k: calls.append(_n) or _o(*a, **k))
    again = synthesize(p)
    assert calls == []
    np.testing.assert_array_equal(first.x, again.x)
    assert first.iterations == again.iterations and first.outcome == again.outcome


def test_chord_corrector_lands_where_newton_does(monkeypatch):
    """The batched sweep's chord corrections (nearest anchor's inverse Jacobian) give Newton's
    roots: the same sweep with the chord switched off (every point by the batched Newton) agrees
    to 1e-13 of the mechanism size; and a chord that cannot converge hands its points to Newton."""
    import natsynth.synth.solvers.batched_newton as bn

    an, q = _five_link()
    vals = np.linspace(0.0, 0.1, 401)[1:]
    used = []
    orig = bn.chord_many
    monkeypatch.setattr(bn, "chord_many", lambda *a, **k: used.append(1) or orig(*a, **k))
    chord = an.sweep(vals, q_start=q, value_start=0.0)
    assert used and chord.complete
    with monkeypatch.context() as mp:
        mp.setattr(kin, "CHORD_MAX_COND", 0.0)  # every anchor "ill-conditioned": Newton only
        newton = an.sweep(vals, q_start=q, value_start=0.0)
    np.testing.assert_allclose(chord.q, newton.q, rtol=0, atol=1e-13 * an.scale)
    with monkeypatch.context() as mp:
        mp.setattr(bn, "chord_many", lambda *a, **k: orig(*a, **{**k, "max_iter": 0}))
        handed = an.sweep(vals, q_start=q, value_start=0.0)
    np.testing.assert_allclose(handed.q, newton.q, rtol=0, atol=1e-13 * an.scale)


def test_redundant_rows_take_the_chord_with_pseudo_inverses(monkeypatch):
    """Example 1's analysis has redundant rows (8 equations, 6 unknowns, consistent on the motion):
    its sweep is batched, the chord stepping with the anchors' pseudo-inverses, and lands on the
    roots the sequential sweep converges to (within its tolerance, 1e-10 of the size here) with
    residuals at round-off; what a chord leaves goes to Newton with least-squares steps, point by
    point, and lands on the same roots."""
    import natsynth.synth.solvers.batched_newton as bn

    m = load_spec(EX / "fourbar_path.toml")
    r = synthesize(m, **solver_options(m))
    an = Analysis(m, r.design, r.coordinates["1"], Drive.from_meta(m.meta["drive"]))
    assert an.problem.m > an.problem.nx
    v0 = an.drive.value(r.coordinates["1"])
    vals = v0 + np.radians(np.linspace(0.0, 10.0, 201)[1:])
    calls = []
    follow = Analysis._follow
    monkeypatch.setattr(Analysis, "_follow", lambda self, *a, **k: calls.append(len(a[0])) or follow(self, *a, **k))
    bat = an.sweep(vals, q_start=an.q0.copy(), value_start=v0)
    assert bat.complete and calls[-1] < len(vals)
    seq = _sequential(an, vals, an.q0.copy(), v0, monkeypatch)
    np.testing.assert_allclose(bat.q, seq.q, rtol=0, atol=1e-10 * an.scale)
    assert np.max(bat.residual) < 0.1 * an.tol * an.scale**2  # round-off of length² rows, not the tolerance
    orig = bn.chord_many
    monkeypatch.setattr(bn, "chord_many", lambda *a, **k: orig(*a, **{**k, "max_iter": 0}))
    calls.clear()
    again = an.sweep(vals, q_start=an.q0.copy(), value_start=v0)
    assert calls[-1] < len(vals) and again.complete  # the chord's leftovers: Newton, least squares
    np.testing.assert_allclose(again.q, bat.q, rtol=0, atol=1e-10 * an.scale)


def test_batched_sweep_that_meets_a_limit_corrects_up_to_the_last_anchor(monkeypatch):
    """Example 1's design from P1's crank angle up across its limit position at 72.21°: the
    anchors stop there, the values up to the last anchor reached are corrected at once and the
    rest is followed sequentially, which stops at the limit as the sequential sweep of the whole
    does: the same points reached, the same configurations (within the sequential tolerance) and
    the same stop (to the halving step)."""
    m = load_spec(EX / "fourbar_path.toml")
    r = synthesize(m, **solver_options(m))
    an = Analysis(m, r.design, r.coordinates["1"], Drive.from_meta(m.meta["drive"]))
    v0 = an.drive.value(r.coordinates["1"])
    assert v0 < math.radians(72.21)
    vals = np.linspace(v0, math.radians(80.0), 301)[1:]
    calls = []
    follow = Analysis._follow
    monkeypatch.setattr(Analysis, "_follow", lambda self, *a, **k: calls.append(len(a[0])) or follow(self, *a, **k))
    bat = an.sweep(vals, q_start=an.q0.copy(), value_start=v0)
    assert len(calls) == 2 and calls[1] < len(vals)  # anchors, then the tail only: no full re-run
    seq = _sequential(an, vals, an.q0.copy(), v0, monkeypatch)
    assert "limit position" in bat.message and not bat.complete
    assert list(bat.ok) == list(seq.ok) and bat.ok.sum() > 100
    np.testing.assert_allclose(bat.q[bat.ok], seq.q[seq.ok], rtol=0, atol=1e-9 * an.scale)
    stop = [float(s.message.split("stopped at drive ")[1].split(":")[0]) for s in (bat, seq)]
    assert stop[0] == pytest.approx(stop[1], rel=1e-6)
