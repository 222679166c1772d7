"""The compiled verdict pass (synth/solvers/_verdict_kernels.py, issue 28 items 1 and 5) is the
numpy finish, and the structure kept per compiled problem is never served stale.

On every bundled example whose Gauss-Newton solve runs compiled, the same loop answer (``raw``)
is finished both ways — :func:`synth.solvers.front.finish_compiled` and
:func:`synth.solvers.scaling.finish_numpy` — at the result and at the result perturbed by 1e-12
and 1e-9 relative, with both goals and two stop reasons: the whole result dictionary
(``to_dict``: the assessment, warnings, rank, per-constraint reports, objective and its history,
design, coordinates) is compared entry by entry: every verdict, flag, count and text exactly, every
float to 1e-13 relative. The pass reads the same errors (each kind's own ``compute_error``, in
numpy) and does the judge's arithmetic element by element (|e| / (tol · size^k), the norm by the
same BLAS ddot), and its Φ is the kernel's, whose sums are the numpy kernel's in the same order
(tests/test_kernel.py). But the limits tol · size^k are not one pow on every machine: numpy's
array power has its own SIMD pow on AVX-512 CPUs, the compiled pass calls the C library's, and on
such a machine two examples' scaled errors differed by 1–2 ulps (3e-16 relative; with the numpy
limits taken by the C library's pow they agreed to the last bit again, but the numpy verdict is
held to the implementation it replaced, tests/test_fast_verdict.py, by numpy's pow). The norm's
ddot is numpy's BLAS on one side and scipy's (numba's np.dot) on the other, another build. So:
1e-13, a few hundred ulps, room for a last-bit difference in each of the few operations behind
a number, none for a different sum. Skipped when numba is absent.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth import load_spec, synthesize
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers import compiled, front, verdict
from natsynth.synth.solvers.result import RankReport, SynthesisResult, rank_of_dense
from natsynth.synth.solvers.scaling import _scaled_problem, finish_numpy
from natsynth.synth.spec.load import solver_options

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted([*ROOT.glob("examples/*.toml"), *ROOT.glob("examples/textbook/*.toml")])
#: the motion strategy's whole runs (seconds each; their final solve is not this path)
MOTION = {"five_link_curve.toml", "five_link_motion.toml", "rssr_function_ls5.toml", "fourbar_function_ls6.toml"}
FAST = {"fourbar_path.toml", "wiper_linkage1.toml", "wiper_linkage2.toml", "five_link.toml",
        "fourbar_path_free_pivots.toml"}


@pytest.fixture(scope="module")
def vk():
    pytest.importorskip("numba")
    assert compiled.ready(wait=True), compiled.load_error()
    module = verdict.kernels()
    assert module is not None, verdict._VK["error"]
    return module


def _loop(spec: Path):
    """(model problem, scaled problem, factor, the compiled loop's answer, goal, tol) or None."""
    model = load_spec(spec)
    if model.meta.get("analysis", {}).get("start") == "kinematic":
        return None
    po = Problem.from_model(model)
    sc, ps = _scaled_problem(model, po)
    if sc is None or not compiled.eligible(ps):
        return None
    opts = {k: v for k, v in solver_options(model).items() if k not in ("method", "goal")}
    goal = model.meta.get("solver", {}).get("goal", "exact")
    raw = front.run(ps, ps.x0, "gn", {**opts, "kernel": "compiled"}, goal)
    if raw.kernel != "compiled":
        return None
    return po, ps, sc.x_factor(ps), raw, goal, 1e-8


def _both(po, ps, f, raw, xs, goal, tol, stop=None) -> tuple[SynthesisResult, SynthesisResult]:
    raw = copy.deepcopy(raw)
    if stop is not None:
        raw.stop_reason = stop
    a = front.finish_compiled(po, ps, copy.deepcopy(raw), xs.copy(), f, goal, tol)
    po._errors_at = None  # nothing kept from the pass: the numpy finish computes its own errors
    b = finish_numpy(po, ps, copy.deepcopy(raw), xs.copy(), f, goal, tol)
    assert a is not None and a.kernel == "compiled"
    return a, b


def _same(a, b, where, path: str = "") -> None:
    """``a`` and ``b`` (a result's to_dict) alike: floats to 1e-13 relative (the module docstring
    says why), everything else exactly, the same keys in the same order."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), (where, path, list(a), list(b))
        for k in a:
            _same(a[k], b[k], where, f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), (where, path)
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, where, f"{path}[{i}]")
    elif isinstance(a, float) and not isinstance(a, bool):
        assert isinstance(b, float) and (a == b or abs(a - b) <= 1e-13 * max(abs(a), abs(b))
                                         or a != a and b != b), (where, path, a, b)  # NaN in both
    else:
        assert type(a) is type(b) and a == b, (where, path, a, b)


def _check(spec: Path, vk) -> None:
    got = _loop(spec)
    if got is None:
        pytest.skip("not solved by the compiled Gauss-Newton loop")
    po, ps, f, raw, goal, tol = got
    xs0 = front._canonical_signs(ps, raw.x)
    sign = np.where(np.arange(xs0.size) % 2, 1.0, -1.0)
    points = [xs0 * (1 + rel * sign) for rel in (0.0, 1e-12, 1e-9)] + [ps.x0.copy()]  # the start: rows off
    bounded = np.flatnonzero(np.isfinite(ps.lower))
    if bounded.size:  # a design variable at its bound: the bound warning
        at = xs0.copy()
        at[bounded[0]] = ps.lower[bounded[0]]
        points.append(at)
    for rel, xs in enumerate(points):
        for g in ("exact", "least_squares"):
            for stop in (None, "stationary"):
                a, b = _both(po, ps, f, raw, xs, g, tol, stop)
                _same(a.to_dict(), b.to_dict(), (spec.name, rel, g, stop))
                assert repr(a.history) == repr(b.history) and np.array_equal(a.x, b.x)
                assert (a.solved, a.accepted, a.warnings) == (b.solved, b.accepted, b.warnings)


@pytest.mark.parametrize("spec", [pytest.param(s, id=s.name) for s in SPECS if s.name in FAST])
def test_compiled_verdict_equals_numpy(spec, vk):
    _check(spec, vk)


@pytest.mark.slow
@pytest.mark.parametrize("spec", [pytest.param(s, id=s.name) for s in SPECS
                                  if s.name not in FAST and s.name not in MOTION])
def test_compiled_verdict_equals_numpy_every_example(spec, vk):
    _check(spec, vk)


def test_synthesize_compiled_and_numpy_give_one_verdict(vk, monkeypatch):
    """The whole call both ways (the loops' iterates are bit-equal here, tests/test_kernel.py):
    the same result dictionary, the verdict and the reports included."""
    for name in ("wiper_linkage1.toml", "wiper_linkage2.toml", "five_link.toml", "fourbar_path.toml"):
        model = load_spec(ROOT / "examples" / name)
        a = synthesize(Problem.from_model(model), kernel="compiled")
        b = synthesize(Problem.from_model(model), kernel="numpy")
        assert (a.kernel, b.kernel) == ("compiled", "numpy")
        da, db = a.to_dict(), b.to_dict()
        assert repr(da) == repr(db), name


def test_deferred_presentation_is_the_eager_one(vk):
    """coordinates / constraints / checks computed on first read equal the eager numpy ones, are
    kept (one object for every reader), and are of the result's point even if x is changed later."""
    model = load_spec(ROOT / "examples" / "five_link.toml")  # it has a target check
    p = Problem.from_model(model)
    r = synthesize(p, kernel="compiled")
    assert r.kernel == "compiled"
    x = r.x.copy()
    r.x[:] = 0.0  # a reader that scribbles on x does not move the deferred presentation
    d = r.to_dict()
    q = Problem.from_model(model)
    report = q.report_dicts(x)
    n = len(q.instances)
    assert repr(d["constraints"]) == repr(report[:n]) and repr(d["target_checks"]) == repr(report[n:])
    assert d["target_checks"], "the example has a target check"
    assert d["coordinates"] == q.coordinates(x)
    assert r.constraints is r.constraints and r.coordinates is d["coordinates"]


def test_resolution_is_never_served_stale(monkeypatch):
    """synthesize keeps its method/option resolution on the compiled problem: a changed option,
    a value of another type, a changed [solver] section are each resolved anew."""
    monkeypatch.delenv("NATSYNTH_KERNEL", raising=False)
    model = load_spec(ROOT / "examples" / "wiper_linkage1.toml")
    p = Problem.from_model(model)
    full = synthesize(p)
    assert synthesize(p, max_iter=1).iterations == 1
    assert synthesize(p).iterations == full.iterations
    from natsynth.synth.core.errors import SpecError

    with pytest.raises(SpecError, match="max_iter"):
        synthesize(p, max_iter=True)  # == 1 and hashes as 1, but not a whole number
    model.meta.setdefault("solver", {})["max_iter"] = 2
    assert synthesize(p).iterations == 2
    model.meta["solver"]["method"] = "lm"
    assert synthesize(p).method == "lm"
    del model.meta["solver"]["method"], model.meta["solver"]["max_iter"]
    model.meta.setdefault("analysis", {})["start"] = "kinematic"
    with pytest.raises(SpecError, match="motion"):
        synthesize(p, method="gn")
    del model.meta["analysis"]["start"]
    assert synthesize(p).iterations == full.iterations


class _Cols:
    """A problem-like object with design variables in every column (for rank_of_dense)."""

    def __init__(self, n: int) -> None:
        self.layout = type("L", (), {"design_index": {f"d{i}": i for i in range(n)}})()


@pytest.mark.parametrize("lapack", [True, False], ids=["scipy-loaded", "scipy-not-loaded"])
def test_rank_of_a_wide_matrix_proven_or_by_svd(lapack, monkeypatch):
    """m < n: a well-conditioned J is proven of rank m from its QR (no SVD); an ill-conditioned
    one (cond 1e7: not proven) and a rank-deficient one are counted by the SVD — the rank and the
    undetermined design variables as the SVD's null space gives them; the same whether
    scipy.linalg is imported or not (R⁻¹ by one routine: LAPACK dtrtri)."""
    import sys

    import scipy.linalg.lapack  # noqa: F401

    if not lapack:
        monkeypatch.delitem(sys.modules, "scipy.linalg.lapack")
    rng = np.random.default_rng(3)
    U, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    V, _ = np.linalg.qr(rng.standard_normal((9, 9)))
    for s, want in (([1, 2, 3, 4, 5, 6], 6), ([1, 1, 1, 1, 1, 1e-7], 6), ([1, 1, 1, 1, 1, 1e-12], 5)):
        J = (U * np.asarray(s, float)) @ V[:6]
        J[:, 8] = 0.0  # column 8 in no equation: in the null space whatever the rest
        k = rank_of_dense(_Cols(9), J)
        sv = np.linalg.svd(J, compute_uv=False)
        assert k.rank == want == int((sv > sv.max() * 1e-9).sum())
        vt = np.linalg.svd(J, full_matrices=True)[2]
        null = np.einsum("ij,ij->j", vt[want:], vt[want:])
        assert k.undetermined_design == [f"d{i}" for i in range(9) if null[i] > 1e-6]
        assert "d8" in k.undetermined_design
        assert isinstance(k, RankReport) and (k.n_equations, k.n_unknowns) == (6, 9)


def test_full_rank_proof_only_when_the_svd_agrees_with_margin(vk):
    """The compiled pass's proof of full column rank (m ≥ n): true for well-conditioned matrices
    (cond ≤ 1e4 here), never for cond 1e7 (the SVD counts that one full too: not proven is not
    wrong, the SVD then decides), never for a rank-deficient one, a zero column, a NaN."""
    rng = np.random.default_rng(5)
    for m, n in ((15, 11), (40, 26), (12, 12)):
        U, _ = np.linalg.qr(rng.standard_normal((m, n)))
        V, _ = np.linalg.qr(rng.standard_normal((n, n)))
        for cond, proven in ((1.0, True), (1e4, True), (1e7, False), (1e12, False)):
            J = (U * np.geomspace(1.0, 1.0 / cond, n)) @ V
            assert vk.full_rank_proven(J) is proven, (m, n, cond)
        J = U @ V
        J[:, 3] = 0.0
        assert not vk.full_rank_proven(J)
        J[0, 0] = np.nan
        assert not vk.full_rank_proven(J)
    assert not vk.full_rank_proven(np.ones((3, 5)))  # m < n: not this proof's case


def test_a_result_pickles_and_copies_with_its_deferred_values(vk):
    """A result whose presentation is still deferred pickles (a worker's answer) and copies with
    the computed values: the same dictionary as the original's."""
    import pickle

    model = load_spec(ROOT / "examples" / "five_link.toml")
    for make in (lambda r: pickle.loads(pickle.dumps(r)), copy.deepcopy):
        r = synthesize(Problem.from_model(model), kernel="compiled")
        assert type(r.__dict__["_constraints_value"]).__name__ == "Deferred"
        assert repr(make(r).to_dict()) == repr(r.to_dict())


def test_the_scaled_problem_is_kept_per_model():
    """The scaled problem kept on a compiled problem is served for its own model only."""
    model = load_spec(ROOT / "examples" / "wiper_linkage1.toml")
    p = Problem.from_model(model)
    first = _scaled_problem(model, p)
    assert _scaled_problem(model, p)[1] is first[1]
    other = model.copy()
    assert _scaled_problem(other, p)[1] is not first[1]
    assert _scaled_problem(other, p)[0].model is not first[0].model


def test_one_set_of_kernel_arrays_serves_both_problems_only_when_equal(vk):
    """The pass reads one set of kernel arrays for the scaled and the model's problem (scaling
    changes constants only); when the arrays differ (here: another model) it declines and the
    numpy finish answers."""
    po, ps, f, raw, goal, tol = _loop(ROOT / "examples" / "wiper_linkage1.toml")
    K = compiled.arrays(ps.kernel)
    assert front._same_arrays(ps, po, K)
    other = Problem.from_model(load_spec(ROOT / "examples" / "wiper_linkage2.toml"))
    assert not front._same_arrays(ps, other, K)
    xs = front._canonical_signs(ps, raw.x)
    assert front.finish_compiled(other, ps, raw, xs, f, goal, tol) is None
    assert front.finish_compiled(po, ps, raw, xs, f, goal, tol) is not None


def test_the_pass_declines_only_what_numba_refuses(vk, monkeypatch):
    """finish_compiled falls back to the numpy finish only when numba does not take the pass's
    arguments (a typing error: here the error vector given as a 2-D array); a pass that fails on
    arrays it typed (here the kernel's row count made negative: numba's ValueError when it
    allocates J) raises, it is not silently answered by numpy."""
    po, ps, f, raw, goal, tol = _loop(ROOT / "examples" / "wiper_linkage1.toml")
    xs = front._canonical_signs(ps, raw.x)
    assert front.finish_compiled(po, ps, copy.deepcopy(raw), xs, f, goal, tol) is not None
    flat = front.flat_errors

    def two_d(problem, x):
        e, errors, checks = flat(problem, x)
        return e[:, None], errors, checks
    monkeypatch.setattr(front, "flat_errors", two_d)
    assert front.finish_compiled(po, ps, copy.deepcopy(raw), xs, f, goal, tol) is None
    monkeypatch.setattr(front, "flat_errors", flat)
    K = compiled.arrays(ps.kernel)
    bad = (*K[:9], -1, *K[10:])
    monkeypatch.setattr(front.compiled, "arrays", lambda fk: bad)
    with pytest.raises(ValueError, match="negative"):
        front.finish_compiled(po, ps, copy.deepcopy(raw), xs, f, goal, tol)
    assert verdict.refused() and ValueError not in verdict.refused()


def test_triangular_inverse_is_one_routine_whatever_is_imported(monkeypatch):
    """R⁻¹ for the wide rank report is LAPACK's dtrtri whether or not scipy.linalg is loaded (it
    was dtrtri with scipy, numpy's LU inverse without: the 1e-6 threshold on R⁻¹'s products then
    depended on the process's imports): bit-equal both ways, an inverse (R⁻¹R = I to rounding:
    n·ε·cond ≈ 1e-13 here), None for a singular or non-finite R."""
    import sys

    import scipy.linalg.lapack
    from natsynth.synth.solvers import result

    rng = np.random.default_rng(11)
    R = np.triu(rng.standard_normal((57, 57))) + 4 * np.eye(57)
    with_scipy = result._triangular_inverse(R)
    ref, info = scipy.linalg.lapack.dtrtri(R, lower=0)
    monkeypatch.delitem(sys.modules, "scipy.linalg.lapack")
    without = result._triangular_inverse(R)
    assert np.array_equal(with_scipy, without) and info == 0
    # scipy's own dtrtri: another OpenBLAS build, which may round differently (bit-equal here)
    np.testing.assert_allclose(without, ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(without @ R, np.eye(57), atol=1e-13)
    singular = R.copy()
    singular[5, 5] = 0.0
    assert result._triangular_inverse(singular) is None
    singular[5, 5] = np.nan
    assert result._triangular_inverse(singular) is None


@pytest.mark.parametrize("name", ["wiper_linkage2.toml", "five_link.toml", "fourbar_function_ls.toml"])
def test_deferred_targets_and_warnings_are_the_eager_ones(name):
    """The assessment's target records and warnings are built on first read: the flags assess()
    computed (targets met, those with a tolerance met) are what the records say, the records are
    those of Plan.target_rows, the warnings are of the bounds as they were at the assessment (a
    bound changed afterwards moves nothing), and a pickle carries the computed values."""
    import pickle

    from natsynth.synth.solvers import outcome

    model = load_spec(ROOT / "examples" / name)
    p = Problem.from_model(model)
    r = synthesize(p, kernel="numpy")
    a = r.assessment
    assert type(a.__dict__["_targets_value"]).__name__ == "Deferred"
    met, tol_met = a.targets_met, a.acceptable
    lower = p.lower.copy()
    p.lower[:] = r.x  # every unknown at its lower bound now: a bound warning each, if read now
    targets = a.targets
    assert met == all(t["met"] for t in targets) and (targets or name == "five_link.toml")
    assert tol_met == (a.outcome == "solved" or a.outcome == "least_squares_minimum" and all(
        t["met"] for t in targets if t["tolerance"] is not None))
    plan = outcome._plan(p)
    z = p.z(r.x)
    e = p.error_vector(r.x)
    v = plan.judge(e, a.size, a.tol)
    assert repr(targets) == repr(plan.target_rows(z, e, v["scaled"], a.size))
    p.lower[:] = lower
    eager = outcome.assess(p, r.x, r.stop_reason, r.goal, a.tol, r.rank)
    p.lower[:] = r.x
    assert a.warnings == eager.warnings
    assert "at its lower bound" in " ".join(outcome.assess(p, r.x, r.stop_reason, r.goal, a.tol, r.rank).warnings)
    p.lower[:] = lower
    b = pickle.loads(pickle.dumps(outcome.assess(p, r.x, r.stop_reason, r.goal, a.tol, r.rank)))
    assert repr(b.to_dict()) == repr(a.to_dict())


def test_qr_r_is_numpys_to_the_bit():
    """The wide rank report's R: numpy's own dgeqrf gufunc and np.triu's triangle without the
    wrapper, equal to np.linalg.qr(mode="r") bit for bit (the same LAPACK call on the same copy),
    and the public function for what it does not take (a NaN)."""
    from natsynth.synth.solvers import result

    rng = np.random.default_rng(2)
    for shape in ((64, 57), (9, 6), (5, 5), (7, 1)):
        A = rng.standard_normal(shape)
        A[0, 0] = -0.0 if shape[1] > 1 else A[0, 0]
        got, want = result._qr_r(A), np.linalg.qr(A, mode="r")
        assert got.shape == want.shape and np.array_equal(got, want) and got.tobytes() == want.tobytes()
    A = rng.standard_normal((6, 4))
    A[2, 1] = np.nan
    assert np.isnan(result._qr_r(A)).any() == np.isnan(np.linalg.qr(A, mode="r")).any()


@pytest.mark.parametrize("name", ["wiper_linkage1.toml", "wiper_linkage2.toml"])
def test_compiled_judge_is_the_numpy_judge_with_nan_and_inf(vk, name):
    """The compiled judge (the lean path's second call) gives Plan.judge's scaled errors and
    verdict flags, and per target row the numpy reductions target_numbers makes (held as a hard
    row; the largest |error|, NaN when one is, as np.maximum.reduce propagates it), bit for bit,
    also for errors that are NaN or infinite (an iterate that left the reals)."""
    from natsynth.synth.solvers.outcome import _plan

    p = Problem.from_model(load_spec(ROOT / "examples" / name))
    plan = _plan(p)
    base = p.error_vector(p.x0).copy()
    rows = [r for _, _, el, *_ in plan.target_groups for r in el]
    assert rows and plan.t_ptr.size == len(rows) + 1
    for bad in (None, np.nan, np.inf, -np.inf):
        e = base.copy()
        if bad is not None:
            e[rows[0][-1]] = bad  # the last element of the first target row
            e[plan.hard[0]] = bad
        want = plan.judge(e, 0.7, 1e-8)
        scaled, lim, k, hard_ok, joints_ok, held, offs = vk.judge(e, 0.7, plan.powers, plan.power_of, plan.hard,
                                                                  plan.joint, 1e-8, plan.t_el, plan.t_ptr)
        got = plan.judged(e, scaled, lim, k, hard_ok, joints_ok, held, offs)
        assert repr(got["scaled"].tolist()) == repr(want["scaled"].tolist())
        assert (got["hard_ok"], got["joints_ok"], repr(got["worst"])) == (want["hard_ok"], want["joints_ok"],
                                                                          repr(want["worst"]))
        assert held.tolist() == [bool(np.maximum.reduce(want["scaled"][r]) <= 1.0) for r in rows]
        assert repr(offs.tolist()) == repr([float(np.maximum.reduce(np.abs(e[r]))) for r in rows])
        if bad is not None:
            assert not held[0] and (np.isnan(offs[0]) if bad != bad else offs[0] == np.inf)
