"""The rank report's certificate of full column rank from one block Cholesky elimination
(synth/solvers/_rank_kernels.py ``certify``; issue 28 item 5, "the verdict at the cost of one
iteration"): its lower bounds of the blocks' and the design part's smallest eigenvalues lie below
the values the SVD gives (an independent reference), a rank-deficient block is never certified,
and the report it gives is numpy's."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

from natsynth.synth.core.problem import Problem  # noqa: E402
from natsynth.synth.solvers import blocks  # noqa: E402
from natsynth.synth.solvers.result import _CERTIFIED, _rank_block, rank_report  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))
from benchmarks import fivelink  # noqa: E402


def _model(N: int):
    model = fivelink.scaled_model(N, fivelink.travel_poses(np.linspace(-0.1, 0.1, N)))
    for k in list(model.design):
        model.add("anchor", design=k, weight=1e-3 * math.sqrt(N), at=[model.precision_points[0]])
    return model


def _certificate(p: Problem, x: np.ndarray) -> tuple:
    from natsynth.synth.solvers import _rank_kernels as rk

    v = blocks.view(p, "compiled")
    assert isinstance(v, blocks.CompiledView), blocks.load_error()
    s = p.block_structure
    W, B = v._work(x)
    return rk.certify_at(np.ascontiguousarray(x), v._K, W, v._loop, B, 1e-9, s.N, s.nb, s.nd, s.mb)


def _svd_reference(p: Problem, x: np.ndarray) -> tuple[float, float, float]:
    """min σ(Qᵢ)² over the blocks, σ_min((I − Pᵢ)B)² of the design part (numpy's SVDs, as
    BlockArrow.rank projects), and ‖J‖_F."""
    s = p.block_structure
    J = p.jacobian(x)
    Q, B, B0 = s.blocks(J.data)
    U, sq, _ = np.linalg.svd(Q, full_matrices=False)
    Bp = B - U @ (U.transpose(0, 2, 1) @ B)
    sb = np.linalg.svd(np.concatenate([Bp.reshape(-1, s.nd), B0]), compute_uv=False)
    return float((sq[:, -1] ** 2).min()), float(sb[-1] ** 2), float(np.sqrt((J.data ** 2).sum()))


@pytest.mark.parametrize("N", [20, 60])
def test_the_bounds_lie_below_the_svd(N):
    """Each bound is a lower bound of what it bounds (the SVD's, computed independently), and
    the threshold is (2·1e-9·‖J‖_F)²."""
    p = Problem.from_model(_model(N))
    x = p.x0 + 1e-3 * np.sin(np.arange(p.nx))
    ok, lam_q, lam_b, tol2 = _certificate(p, x)
    ref_q, ref_b, fro = _svd_reference(p, x)
    assert ok
    assert 0 < lam_q <= ref_q and 0 < lam_b <= ref_b
    assert tol2 == pytest.approx((2e-9 * fro) ** 2, rel=1e-12)


def test_the_report_it_gives_is_numpys(monkeypatch):
    p = Problem.from_model(_model(40))
    x = p.x0 + 1e-3 * np.cos(np.arange(p.nx))
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    a = _rank_block(p, x, p.block_structure)
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    b = _rank_block(p, x, p.block_structure)
    assert b.note == _CERTIFIED  # the certificate answered, not the SVDs
    assert (b.rank, b.redundant_equations, b.undetermined_directions, b.undetermined_design) == \
        (a.rank, a.redundant_equations, a.undetermined_directions, a.undetermined_design)
    assert b.rank == p.nx and rank_report(p, x, dense_limit=10**9).rank == p.nx


def test_a_rank_deficient_block_is_not_certified(monkeypatch):
    """A point held by one distance only (its block has rank nb − 2): no certificate, and the
    report is the SVDs' (numpy's), with the rank deficit."""
    model = _model(20)
    model.point("13", initial={q: [0.1, 0.5, 0.1] for q in model.precision_points})
    model.add("distance", points=["1", "13"], length="L_loose")
    model.design_variable("L_loose", 0.3)
    model.add("anchor", design="L_loose", weight=1e-3, at=[model.precision_points[0]])
    p = Problem.from_model(model)
    ok, lam_q, _, tol2 = _certificate(p, p.x0)
    assert not ok and not lam_q > tol2
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    b = _rank_block(p, p.x0, p.block_structure)
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    a = _rank_block(p, p.x0, p.block_structure)
    assert b.note != _CERTIFIED and b.rank == a.rank == p.nx - 2 * 20


@pytest.mark.parametrize("scale", [0.0, 1e-12])
def test_a_vanishing_design_column_is_not_certified(scale):
    """One design column scaled by ``scale`` (its σ far below the threshold 2e-9·‖J‖_F, or zero):
    not certified, though every block is; the same values unscaled are."""
    from natsynth.synth.solvers import _rank_kernels as rk

    p = Problem.from_model(_model(20))
    v = blocks.view(p, "compiled")
    s = p.block_structure
    W, B = v._work(p.x0)
    ptr, qend, ecol = v._loop[:3]
    ok, *_ = rk.certify_at(p.x0, v._K, W, v._loop, B, 1e-9, s.N, s.nb, s.nd, s.mb)
    vals, dcol = B[10].copy(), B[11].copy()
    assert ok
    col = ecol == s.nb + 1
    vals[col] *= scale
    dcol[s.N * s.nb + 1] *= scale ** 2
    ok, lam_q, lam_b, tol2 = rk.certify(vals, dcol, np.zeros(ptr.size - 1), s.N, s.nb, s.nd, s.mb, ptr, qend,
                                        ecol, B, 1e-9)
    assert col.any() and lam_q > tol2 and not ok and not lam_b > tol2


def test_a_solve_s_rank_report_is_the_certificate(monkeypatch):
    """solve(): the rank report of the stationary design comes from one elimination at it
    (certify_at, once) and is numpy's."""
    from natsynth.synth.solvers import _rank_kernels as rk
    from natsynth.synth.solvers.front import solve

    p = Problem.from_model(_model(40))
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    a = solve(p, method="gn")
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    calls = []
    at = rk.certify_at
    monkeypatch.setattr(rk, "certify_at", lambda *args: calls.append(1) or at(*args))
    b = solve(p, method="gn")
    assert b.kernel == "compiled" and b.stop_reason == "stationary" and calls == [1]
    assert b.rank.note == _CERTIFIED
    assert (b.rank.rank, b.rank.undetermined_design) == (a.rank.rank, a.rank.undetermined_design) == (p.nx, [])
