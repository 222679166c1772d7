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
from natsynth.synth.solvers import blocks  # noqa: E402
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
    calls = _counting(monkeypatch)
    b = solve(p, method="gn")
    assert len(calls) >= b.iterations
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


def test_auto_runs_numpy_until_the_background_load_is_done(monkeypatch):
    """``auto``: the first block solve starts the load and gets numpy; once loaded, the kernel."""
    monkeypatch.setattr(blocks, "_state", {"thread": None, "module": None, "error": None})
    gate = __import__("threading").Event()
    load = blocks._load
    monkeypatch.setattr(blocks, "_load", lambda: (gate.wait(60), load()))
    p = scaled_problem(20)
    assert blocks.structure_for(p, "auto") is p.block_structure      # numpy while loading
    gate.set()
    blocks._state["thread"].join()
    assert isinstance(blocks.structure_for(p, "auto"), blocks.KernelStructure)


def test_a_kernel_that_cannot_load_leaves_numpy(monkeypatch):
    """numba absent (or broken): ``compiled`` falls back to numpy and says why."""
    monkeypatch.setattr(blocks, "_state", {"thread": None, "module": None, "error": None})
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
