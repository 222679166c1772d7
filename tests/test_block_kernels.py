"""The compiled block-arrow normal equations (synth/solvers/_block_kernels.py) against numpy's
(synth/core/blockarrow.py): the same step to the system's conditioning, and the same synthesis —
designs, iterations, stop and verdict — on the scaled five-link at several N. (No shipped example
takes this path: examples/five_link_curve.toml has the structure, but its least-squares goal
solves the constrained step of synth/solvers/constrained.py.)"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

from natsynth.synth.core.problem import Problem  # noqa: E402
from natsynth.synth.solvers import blocks, compiled  # noqa: E402
from natsynth.synth.solvers.common import normal_step, predicted_reduction  # noqa: E402
from natsynth.synth.solvers.front import solve  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))
from benchmarks import fivelink  # noqa: E402

EPS = np.finfo(float).eps


def scaled_problem(N: int) -> Problem:
    """The benchmark's scaled five-link (benchmarks/run.py group_scaling): N poses, one anchor per
    design variable."""
    model = fivelink.scaled_model(N, fivelink.travel_poses(np.linspace(-0.1, 0.1, N)))
    for k in list(model.design):
        model.add("anchor", design=k, weight=1e-3 * math.sqrt(N), at=[model.precision_points[0]])
    return Problem.from_model(model)


def kernel_structure(problem):
    s = blocks.structure_for(problem, "compiled")
    assert isinstance(s, blocks.KernelStructure), blocks.load_error()
    return s


@pytest.mark.parametrize("damping", [0.0, 1e-3])
def test_step_equals_numpy_within_the_conditioning(damping):
    """Both solve the same SPD system A Δx = −g (A = JᵀJ + μD + εI) by backward-stable
    factorisations (Cholesky per block vs LU), so they may differ by ~cond(A)·ε·|Δx| — the bound
    tested, with cond(A) from the dense A itself (N = 30: 469 unknowns)."""
    p = scaled_problem(30)
    x = p.x0 + 1e-3 * np.sin(np.arange(p.nx))  # off the start: every residual nonzero
    J, r = p.jacobian(x), p.residual(x)
    s = p.block_structure
    dx0, g0 = s.normal_step(J.data, r, damping)
    dx1, g1 = kernel_structure(p).normal_step(J.data, r, damping)
    Jd = J.toarray()
    A = Jd.T @ Jd
    d = np.diag(A)
    A[np.diag_indices_from(A)] += damping * np.maximum(d, 1e-12 * d.max()) + 1e-12 * d.max()
    cond = np.linalg.cond(A)
    # independent reference for g = Jᵀr; the steps against each other and against a dense solve
    np.testing.assert_allclose(g1, Jd.T @ r, rtol=0, atol=1e3 * EPS * np.abs(Jd.T @ r).max())
    np.testing.assert_allclose(g1, g0, rtol=0, atol=1e3 * EPS * np.abs(g0).max())
    bound = 100 * cond * EPS * np.abs(dx0).max()
    assert np.abs(dx1 - dx0).max() <= bound
    assert np.abs(dx1 - np.linalg.solve(A, -Jd.T @ r)).max() <= bound


def test_a_non_positive_block_is_refused():
    p = scaled_problem(20)
    J, r = p.jacobian(p.x0), p.residual(p.x0)
    data = J.data.copy()
    data[:] = np.nan
    with pytest.raises(np.linalg.LinAlgError):
        kernel_structure(p).normal_step(data, r)


def _counting(monkeypatch) -> list:
    """Count the compiled block solves (so a test knows the kernel, not numpy, ran)."""
    calls: list = []
    step = blocks.KernelStructure.normal_step
    monkeypatch.setattr(blocks.KernelStructure, "normal_step",
                        lambda self, *a, **k: calls.append(1) or step(self, *a, **k))
    return calls


def _verdict(r) -> tuple:
    return (r.iterations, r.status, r.stop_reason, r.outcome, r.solved, r.accepted, r.rank.rank,
            r.rank.undetermined_design, len(r.assessment.warnings))


def _same(a, b, rtol: float = 1e-12) -> None:
    """Designs to 1e-12 relative (both converge to the same stationary point; their iterates
    differ by rounding only, which the stationary stop does not amplify), same verdict."""
    assert _verdict(a) == _verdict(b)
    da, db = np.array(list(a.design.values())), np.array(list(b.design.values()))
    assert np.abs(da - db).max() <= rtol * np.abs(da).max()


@pytest.mark.parametrize("N", [15, 60])
def test_scaled_five_link_same_design_iterations_verdict(N, monkeypatch):
    p = scaled_problem(N)
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    a = solve(p, method="gn")
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    monkeypatch.setattr(blocks, "WHOLE_LOOP", False)  # the per-call kernels (the whole loop: test_block_loop.py)
    calls = _counting(monkeypatch)
    b = solve(p, method="gn")
    assert len(calls) >= b.iterations
    assert (a.kernel, b.kernel) == ("numpy", "compiled")
    if a.rank.rank is None:  # above numpy's max_block the rank is skipped; the compiled one has it
        from natsynth.synth.solvers.result import rank_report

        assert "not computed" in a.rank.note and b.rank.rank is not None
        monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
        ref = rank_report(p, b.x, max_block=10**12)
        assert (b.rank.rank, b.rank.undetermined_design) == (ref.rank, ref.undetermined_design)
        a.rank = b.rank
    _same(a, b)


@pytest.mark.slow
@pytest.mark.parametrize("N", [300, 1000])
def test_scaled_five_link_large_same(N, monkeypatch):
    test_scaled_five_link_same_design_iterations_verdict(N, monkeypatch)


def test_numpy_selection_keeps_the_structure(monkeypatch):
    p = scaled_problem(20)
    monkeypatch.delenv("NATSYNTH_KERNEL", raising=False)
    assert blocks.structure_for(p) is p.block_structure
    assert blocks.structure_for(p, "numpy") is p.block_structure


@pytest.mark.parametrize("is_warm", [True, False])
def test_auto_follows_the_process_decision(monkeypatch, is_warm):
    """``auto``: the block kernel when the process decided for the kernels (cache warm), numpy
    for the whole process otherwise (compiled.wanted's one rule, no background switch)."""
    monkeypatch.setattr(compiled, "_state", {**compiled._state, "auto": None})
    monkeypatch.setattr(compiled, "warm", lambda: is_warm)
    monkeypatch.setattr(compiled, "build_in_background", lambda: True)
    p = scaled_problem(20)
    s = blocks.structure_for(p, "auto")
    assert isinstance(s, blocks.KernelStructure) if is_warm else s is p.block_structure
    monkeypatch.setattr(compiled, "warm", lambda: not is_warm)  # a build finished meanwhile: no switch
    s = blocks.structure_for(p, "auto")
    assert isinstance(s, blocks.KernelStructure) if is_warm else s is p.block_structure


def test_a_kernel_that_cannot_load_leaves_numpy(monkeypatch):
    """numba absent (or broken): ``compiled`` falls back to numpy and says why."""
    monkeypatch.setattr(blocks, "_state", {"module": None, "error": None})
    import natsynth.synth.solvers as pkg

    monkeypatch.delattr(pkg, "_block_kernels", raising=False)
    monkeypatch.setitem(sys.modules, "natsynth.synth.solvers._block_kernels", None)  # import fails
    p = scaled_problem(20)
    assert blocks.structure_for(p, "compiled") is p.block_structure
    assert "ImportError" in blocks.load_error() or "ModuleNotFoundError" in blocks.load_error()


def test_every_design_variable_held_no_schur_part(monkeypatch):
    """nd = 0 (no b columns): only the per-point blocks; the kernel's step and solve equal numpy's."""
    N = 20
    model = fivelink.scaled_model(N, fivelink.travel_poses(np.linspace(-0.1, 0.1, N)))
    for dv in model.design.values():
        dv.fixed = True
    p = Problem.from_model(model)
    assert p.block_structure is not None and p.block_structure.nd == 0 and p.nx > 200
    J, r = p.jacobian(p.x0), p.residual(p.x0)
    dx0, g0 = p.block_structure.normal_step(J.data, r)
    dx1, g1 = kernel_structure(p).normal_step(J.data, r)
    np.testing.assert_allclose(g1, g0, rtol=0, atol=1e3 * EPS * np.abs(g0).max())
    Jd = J.toarray()
    A = Jd.T @ Jd
    A[np.diag_indices_from(A)] += 1e-12 * np.diag(A).max()
    assert np.abs(dx1 - dx0).max() <= 100 * np.linalg.cond(A) * EPS * np.abs(dx0).max()
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    a = solve(p, method="gn", max_iter=10)
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    _same(a, solve(p, method="gn", max_iter=10))


def test_compiled_view_equals_the_problem():
    """Φ, Φ along a line and the block-ordered Jacobian of the compiled view: the numpy kernel's
    sums in the same order (Φ and J: equal to the last bit but for libm; along: the powers of t
    summed by BLAS in numpy, so a few ulps of the largest term)."""
    p = scaled_problem(20)
    v = blocks.view(p, "compiled")
    assert isinstance(v, blocks.CompiledView)
    x = p.x0 + 1e-3 * np.cos(np.arange(p.nx))
    dx = 1e-2 * np.sin(np.arange(p.nx))
    ts = np.arange(1, 11) / 10.0
    r0, r1 = p.residual(x), v.residual(x)
    np.testing.assert_allclose(r1, r0, rtol=0, atol=8 * EPS * np.abs(r0).max())
    J0, J1 = p.jacobian(x), v.jacobian(x)
    # J1: the kernel's entries in block order; every other CSR slot is a structural zero
    order = np.empty(v._nval, np.int64)  # each block-order entry's CSR entry (entries_of's order:
    order[v._slot] = p.kernel.e_entry      # not kept)
    slots = p._kernel_slot[order]
    np.testing.assert_allclose(J1.data, J0.data[slots], rtol=0, atol=8 * EPS * np.abs(J0.data).max())
    rest = np.ones(J0.nnz, bool)
    rest[slots] = False
    assert not np.any(J0.data[rest])
    # the ordered step and prediction: the CSR kernel's sums less exact zeros (so equal up to the
    # rounding of J's values above, amplified by the conditioning: compared to 1e-9 relative)
    r = p.residual(x)
    dx0, g0 = blocks.structure_for(p, "compiled").normal_step(J0.data, r)
    dx1, g1 = normal_step(J1, r, structure=blocks.structure_for(v, "compiled"))
    np.testing.assert_allclose(g1, g0, rtol=0, atol=1e3 * EPS * np.abs(g0).max())
    np.testing.assert_allclose(dx1, dx0, rtol=0, atol=1e-9 * np.abs(dx0).max())
    p0, p1 = predicted_reduction(J0, g0, dx0), v.predicted_reduction(J1, g0, dx0)
    assert abs(p1 - p0) <= 1e3 * EPS * (abs(2 * g0 @ dx0) + (J0 @ dx0) @ (J0 @ dx0))
    A0, A1 = p.residuals_along(x, dx, ts), v.residuals_along(x, dx, ts)
    np.testing.assert_allclose(A1, A0, rtol=0, atol=64 * EPS * np.abs(A0).max())
    # and the trial points themselves (an independent reference for the polynomial in t)
    np.testing.assert_allclose(A1, p.residuals(x + ts[:, None] * dx), rtol=0,
                               atol=1e3 * EPS * np.abs(A0).max())


def test_view_only_for_the_compiled_choice_and_large_problems(monkeypatch):
    p = scaled_problem(20)
    assert blocks.view(p, "numpy") is p
    small = scaled_problem(5)
    assert small.nx <= 200 and blocks.view(small, "compiled") is small


def test_two_factor_along_equals_the_general_one():
    """_block_kernels.along writes out _kernels.along for terms of two factors: the same sums in
    the same order, so equal to the bit (the five-link's kernel, degree 2)."""
    from natsynth.synth.solvers import _block_kernels, _kernels

    p = scaled_problem(20)
    v = blocks.view(p, "compiled")
    assert v._K[6].shape[0] == 2
    z = v._z(p.x0 + 1e-3 * np.cos(np.arange(p.nx)))
    dx = 1e-2 * np.sin(np.arange(p.nx))
    ts = np.arange(1, 11) / 10.0
    assert np.array_equal(_block_kernels.along(z, dx, v._K, ts), _kernels.along(z, dx, v._K, ts))


def _with_loose_point(N: int) -> Problem:
    """The scaled five-link plus a point held by one distance only (its block Qᵢ has rank
    nb − 2: the compiled rank's SVD path) and a design variable no equation uses (a null
    direction in the design columns: the basis by numpy)."""
    model = fivelink.scaled_model(N, fivelink.travel_poses(np.linspace(-0.1, 0.1, N)))
    model.point("13", initial={p: [0.1, 0.5, 0.1] for p in model.precision_points})
    model.add("distance", points=["1", "13"], length="L_loose")
    model.design_variable("L_loose", 0.3)
    model.design_variable("unused", 1.0)
    model.add("anchor", design="L_loose", weight=1e-3, at=[model.precision_points[0]])
    return Problem.from_model(model)


@pytest.mark.parametrize("loose", [False, True])
def test_compiled_rank_equals_numpy(loose, monkeypatch):
    """The compiled block rank (per-block Householder QR with a certified σ_min, the SVD where it
    is not certified, TSQR of the design part) counts what numpy's block SVDs count, and σ_max by
    Lanczos matches ARPACK's to its tolerance (1e-6); the rank against the dense SVD too."""
    from natsynth.synth.solvers.result import _rank_block, _smax, rank_report

    p = _with_loose_point(20) if loose else scaled_problem(30)
    x = p.x0 + 1e-3 * np.sin(np.arange(p.nx))
    J = p.jacobian(x)
    ks = kernel_structure(p)
    s0, s1 = _smax(J), ks.smax(J.data)
    assert abs(s1 - s0) <= 1e-6 * s0
    assert abs(s0 - np.linalg.svd(J.toarray(), compute_uv=False)[0]) <= 1e-6 * s0
    r0, null0 = p.block_structure.rank(J.data, s0)
    r1, null1 = ks.rank(J.data, s0)
    assert r1 == r0 and null1.shape == null0.shape
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    a = _rank_block(p, x, p.block_structure)
    dense = rank_report(p, x, dense_limit=10**9)
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    b = _rank_block(p, x, p.block_structure)
    assert (a.rank, a.undetermined_design) == (b.rank, b.undetermined_design) == (dense.rank, dense.undetermined_design)
    assert (b.rank < p.nx) == loose and (("unused" in b.undetermined_design) == loose)


def test_compiled_rank_above_the_numpy_limit(monkeypatch):
    """Above ``max_block`` the numpy path skips the rank (the note says so); the compiled one
    computes it up to COMPILED_MAX_BLOCK."""
    from natsynth.synth.solvers.result import rank_report

    p = scaled_problem(30)
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    skipped = rank_report(p, p.x0, max_block=100)
    assert skipped.rank is None and "not computed" in skipped.note
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    assert rank_report(p, p.x0, max_block=100).rank == rank_report(p, p.x0).rank == p.nx
