"""The compiled sweep (synth/solvers/_sweep_kernels.py, issue 28) against the numpy path.

The kernel runs the numpy sweep's steps (anchors followed sequentially, the cubic prediction,
the chord with the anchors' inverses, Newton for what the chord leaves, the branch-jump tests,
the halving to ``min_step``) with the same Φ and J; only the LU / inverse rounding differs, and
where a square analysis's chord starts (from the points just corrected, kept when it ends at
round-off, i.e. at the root). So every verdict must be the same (complete, ok per value, the
message, the stop drive to its nine printed digits) and every point the same root: each is
corrected to round-off of its rows (max |Φ| ≤ tol · size², then steps at round-off), so the two
land within a few ulps of the size — 1e-12 of the size is the bound here (measured: at most
1.1e-15 of the size on every case below, 0 on Example 1, whose least squares are the same LAPACK
calls). Where the
sequential tolerance alone decides a point (a sweep that stops at a limit, where J is nearly
singular and a last ulp moves the root by √ε), the bound is the one test_batched_paths holds the
batched sweep to against the sequential one, 1e-9 of the size. Skipped when numba is absent.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth import synthesize
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.solvers import batched_newton, compiled
from natsynth.synth.spec.load import model_from_dict, solver_options
from natsynth.synth.suspension.hardpoints import design_pose, load_hardpoints, model_dict
from natsynth.synth.synthesis import load_spec

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"


@pytest.fixture(scope="module")
def kern():
    pytest.importorskip("numba")
    if not compiled.ready(wait=True):
        pytest.fail(f"numba is importable but the kernel did not load: {compiled.load_error()}")
    mod = batched_newton.sweep_kernel(_five_link()[0].problem, "compiled")
    assert mod is not None, batched_newton._sweep["error"]
    return mod


def _five_link():
    sys.path.insert(0, str(ROOT))
    from benchmarks import fivelink

    an = fivelink.original_analysis()
    q, _ = an.solve(0.0, an.q0)
    return an, q


def _synthesized(spec: str):
    m = load_spec(EX / spec)
    r = synthesize(m, **solver_options(m))
    pose = r.coordinates["1"]
    an = Analysis(m, r.design, pose, Drive.from_meta(m.meta["drive"]))
    return an, an.q0.copy(), an.drive.value(pose)


def _corner(name: str):
    model = model_from_dict(model_dict(load_hardpoints(EX / "suspensions" / name)))
    design = {k: v.value for k, v in model.design.items()}
    pose = design_pose(model)
    an = Analysis(model, design, pose, Drive.from_meta(model.meta["drive"]))
    return an, an.q0.copy(), an.drive.value(pose)


def _same(an, vals, q, v, atol_rel=1e-12, **kw):
    """The numpy and the compiled sweep of ``vals`` from (v, q): the same verdicts and points."""
    a = an.sweep(vals, q_start=q, value_start=v, kernel="numpy", **kw)
    assert a.kernel == "numpy"
    drive_a = float(an.problem.consts[an._slot])
    b = an.sweep(vals, q_start=q, value_start=v, kernel="compiled", **kw)
    assert b.kernel == "compiled"                    # the kernel took it
    assert float(an.problem.consts[an._slot]) == drive_a
    assert (a.message, a.complete) == (b.message, b.complete)
    assert list(a.ok) == list(b.ok)
    np.testing.assert_allclose(b.q[b.ok], a.q[a.ok], rtol=0, atol=atol_rel * an.scale)
    tol = an.tol * an.scale**2
    assert np.all(b.residual[b.ok] <= tol) and np.all(a.residual[a.ok] <= tol)
    assert b.coordinates == [an.coordinates(x) for x in b.q[b.ok]]
    return a, b


@pytest.mark.parametrize("K", [9, 41, 1001])
def test_five_link_both_ways(kern, K):
    an, q = _five_link()
    vals = np.linspace(-0.1, 0.1, K)
    for part in (vals[vals >= 0.0], vals[vals < 0.0][::-1]):
        a, _ = _same(an, part, q, 0.0)
        assert a.complete


def test_five_link_from_a_perturbed_start(kern):
    an, q = _five_link()
    rng = np.random.default_rng(3)
    q1 = q + 1e-9 * an.scale * rng.standard_normal(q.size)
    a, _ = _same(an, np.linspace(0.0, 0.1, 201)[1:], q1, 0.0)
    assert a.complete


def test_five_link_branch_jump_rule(kern):
    """A jump ratio so small (1e-3) that most corrected points count as jumps: the batched
    correction is refused and the sequential continuation halves its steps. Halving down to 1e-4
    it gets through (every refusal and recovery the same on both paths); allowed only to 1e-3 it
    stops at the start, on both."""
    an, q = _five_link()
    vals = np.linspace(0.0, 0.1, 101)[1:]
    a, _ = _same(an, vals, q, 0.0, jump_ratio=1e-3, min_step=1e-4)
    assert a.complete
    a, _ = _same(an, vals, q, 0.0, jump_ratio=1e-3, min_step=1e-3)
    assert a.ok.sum() == 0 and a.message.startswith("stopped at drive 0:")


@pytest.mark.parametrize("limit", [0.0, 50.0, 2000.0, 5000.0, 1e8])
def test_five_link_chord_or_newton_by_the_anchors_condition(kern, monkeypatch, limit):
    """CHORD_MAX_COND decides chord or Newton for the whole correction. The five-link's anchors
    have κ₂ ≈ 2.3e3: 50 and 1e8 are decided by the kernel's 1-norm bracket (κ₁/n ≤ κ₂ ≤ n κ₁),
    2000 and 5000 straddle it and go to the SVD, as numpy.linalg.cond; every choice, the same
    points and verdicts."""
    import natsynth.synth.analysis.kinematics as kin

    monkeypatch.setattr(kin, "CHORD_MAX_COND", limit)
    an, q = _five_link()
    a, _ = _same(an, np.linspace(0.0, 0.1, 201)[1:], q, 0.0)
    assert a.complete


@pytest.mark.parametrize("deg", [15.0, 10.0])
def test_example_1_crank_redundant_rows(kern, deg):
    an, q, v0 = _synthesized("fourbar_path.toml")
    assert an.problem.m > an.problem.nx
    a, _ = _same(an, v0 + np.radians(np.linspace(0.0, deg, 201)[1:]), q, v0)
    assert a.complete


def test_example_1_meets_its_limit_position(kern):
    """Across the limit position at 72.21°: the anchors stop, the head is corrected at once, the
    tail is followed to the stop; the same values reached, the same stop."""
    an, q, v0 = _synthesized("fourbar_path.toml")
    vals = np.linspace(v0, math.radians(80.0), 301)[1:]
    a, b = _same(an, vals, q, v0, atol_rel=1e-9)
    assert "limit position" in a.message and a.ok.sum() > 100
    # short of BATCH_MIN: the sequential continuation alone, to the same stop
    _same(an, np.radians([60.0, 70.0, 72.0, 72.5, 75.0]), q, v0, atol_rel=1e-9)


@pytest.mark.parametrize("spec", ["wiper_linkage1.toml", "wiper_linkage2.toml"])
def test_wipers(kern, spec):
    an, q, v0 = _synthesized(spec)
    vals = v0 + np.radians(np.linspace(0.0, 360.0, 121)[1:])
    _same(an, vals, q, v0)


@pytest.mark.parametrize("name", ["macpherson.toml", "double_wishbone.toml", "multilink.toml"])
def test_suspension_corners(kern, name):
    an, q, v0 = _corner(name)
    vals = np.linspace(v0 - 0.08, v0 + 0.08, 41)
    for part in (vals[vals >= v0], vals[vals < v0][::-1]):
        a, _ = _same(an, part, q, v0)
        assert a.complete


def test_selection_follows_the_one_rule(kern, monkeypatch):
    an, q = _five_link()
    vals = np.linspace(0.0, 0.1, 21)
    monkeypatch.delenv("NATSYNTH_KERNEL", raising=False)
    assert an.sweep(vals, q_start=q, value_start=0.0).kernel == "numpy"          # unset: numpy
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    assert an.sweep(vals, q_start=q, value_start=0.0).kernel == "compiled"
    assert an.sweep(vals, q_start=q, value_start=0.0, kernel="numpy").kernel == "numpy"  # per call
    # auto: the process's one decision (compiled.wanted), whichever way it went
    monkeypatch.setattr(compiled, "_state", {**compiled._state, "auto": True})
    assert an.sweep(vals, q_start=q, value_start=0.0, kernel="auto").kernel == "compiled"
    monkeypatch.setattr(compiled, "_state", {**compiled._state, "auto": False})
    assert an.sweep(vals, q_start=q, value_start=0.0, kernel="auto").kernel == "numpy"
    import pickle

    assert pickle.loads(pickle.dumps(an)).tol == an.tol       # the analysis keeps no module


def test_without_the_kernel_the_sweep_is_numpy(monkeypatch):
    """compiled asked for, but the kernels cannot load (numba absent or broken): numpy, no error."""
    monkeypatch.setattr(compiled, "wanted", lambda choice: False)
    an, q = _five_link()
    sw = an.sweep(np.linspace(0.0, 0.1, 21), q_start=q, value_start=0.0, kernel="compiled")
    assert sw.kernel == "numpy" and sw.complete
