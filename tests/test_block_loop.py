"""The whole block-arrow Gauss-Newton loop in one compiled call (synth/solvers/_block_loop.py)
against the Python loop it replaces (newton() with one compiled call per step, blocks.WHOLE_LOOP
False) and against numpy: its passes equal the per-call kernels' to the bit where they do the same
sums in the same order, and the synthesis — designs, iterations, stop, message, verdict — is the
same on the scaled five-link (the one problem family this path serves: no shipped example does,
see tests/test_block_kernels.py)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

from natsynth.synth.core.problem import Problem  # noqa: E402
from natsynth.synth.solvers import blocks  # noqa: E402
from natsynth.synth.solvers.common import normal_step  # noqa: E402
from natsynth.synth.solvers.front import solve  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))
from benchmarks import fivelink  # noqa: E402

EPS = np.finfo(float).eps


def scaled_problem(N: int, bounded: bool = False) -> Problem:
    """The benchmark's scaled five-link (benchmarks/run.py group_scaling)."""
    model = fivelink.scaled_model(N, fivelink.travel_poses(np.linspace(-0.1, 0.1, N)))
    for k in list(model.design):
        model.add("anchor", design=k, weight=1e-3 * math.sqrt(N), at=[model.precision_points[0]])
    p = Problem.from_model(model)
    if bounded:
        p.upper = np.full(p.nx, 1e9)
    return p


def _view(p):
    v = blocks.view(p, "compiled")
    assert isinstance(v, blocks.CompiledView), blocks.load_error()
    assert v.takes_whole_loop()
    return v


def _work(v, x):
    """The arrays CompiledView.run_gn gives gn_blocks, for calling its passes one by one."""
    from natsynth.synth.solvers import _block_kernels as bk

    p, K, s = v._p, v._K, v._p.block_structure
    e, nf, nv = np.empty, K[3].size, K[3].size + K[5].size
    Z = v._loop_arrays()
    W = (v._z(x), e(nf), e(nv), np.ones(nv), e(p.m), e(p.m), e(p.nx))
    A = (e(nf), e(p.m), e(p.m), e(p.m), e(10))
    B = (e((s.nd, s.nd)), e(p.nx), e((s.N, s.nb, s.nb)), e((s.nb, s.nb)), e((bk.CHUNK * s.nb, s.nd + 1)),
         e((s.nd + 1, s.nd + 1)), e(s.nd), e(Z[0].size - 1), e(p.nx), e(s.nb), e(v._nval), e(p.nx), e(p.nx))
    return Z, W, A, B


def test_passes_equal_the_per_call_kernels():
    """J's values, the step, Jᵀr and the predicted decrease: the same sums in the same order as
    jacobian_values, step_ordered and predicted, so equal to the bit; the trial points' ΦᵀΦ sum
    the same residuals sequentially where _LineSearch uses einsum (64 ulp of the sum)."""
    from natsynth.synth.solvers import _block_loop as lk

    p = scaled_problem(20)
    v = _view(p)
    x = p.x0 + 1e-3 * np.cos(np.arange(p.nx))
    Z, W, A, B = _work(v, x)
    ptr, qend, ecol, rsrc, sptr, pj, fj, tab = Z
    # the counting sort against numpy's stable argsort of the slots (an independent construction)
    K, slot = v._K, v._slot
    order = np.argsort(slot, kind="stable")
    k, i = np.divmod(K[10][order], K[6].shape[1])
    assert np.array_equal(sptr, np.searchsorted(slot[order], np.arange(v._nval + 1)))
    assert np.array_equal(fj, K[6][1 - k, i])
    # each entry's pair is its coefficient and form entry, bit for bit, from a table of a few
    assert tab.shape[1] <= blocks.PAIRS and pj.dtype == fj.dtype == sptr.dtype == slot.dtype
    assert np.array_equal(tab[0, pj].view(np.int64), K[7][i].view(np.int64))
    assert np.array_equal(tab[1, pj].view(np.int64), K[11][order].view(np.int64))
    # more pairs than the table takes: one pair per entry, the same numbers
    sp2, pj2, fj2 = np.empty_like(sptr), np.empty_like(pj), np.empty_like(fj)
    tab2 = lk.entry_order(slot, K[10], K[6], K[7], K[11], sp2, pj2, fj2, tab.shape[1] - 1)
    assert np.array_equal(pj2, np.arange(pj.size)) and np.array_equal(sp2, sptr) and np.array_equal(fj2, fj)
    assert np.array_equal(tab2, tab[:, pj])
    s = p.block_structure
    r = W[4]
    lk._residual_at(x, W, v._K, r)
    assert np.array_equal(r, v.residual(x))
    J = v.jacobian(x)
    lk.jacobian_into(W[2], tab, pj, fj, sptr, B[10], B[11], s.N, s.nb, s.mb, ptr, ecol)
    assert np.array_equal(B[10], J.data)
    lk._floor(B[11], B[12], 1e-12)
    ok, pred = lk.step_into(B[10], r, B[12], s.N, s.nb, s.nd, s.mb, ptr, qend, ecol, rsrc, B)
    dx, g = normal_step(J, r, structure=v.block_structure)
    assert ok and np.array_equal(B[8], dx) and np.array_equal(B[1], g)
    assert pred == v.predicted_reduction(J, g, dx)
    ts = np.arange(1, 11) / 10
    xn, rn = np.empty(p.nx), np.empty(p.m)
    found, fn = lk.search(x, float(r @ r), dx, W, v._K, ts, A, xn, rn)
    RT = v.residuals_along(x, dx, ts)
    FT = np.einsum("ij,ij->i", RT, RT)
    np.testing.assert_allclose(A[4], FT, rtol=64 * EPS, atol=0)
    k = int(np.argmin(FT))
    assert found and np.array_equal(xn, x + ts[k] * dx) and np.array_equal(rn, v.residual(xn))
    assert fn == pytest.approx(float(rn @ rn), rel=64 * EPS, abs=0)


def _verdict(r) -> tuple:
    return (r.iterations, r.status, r.stop_reason, r.message, r.outcome, r.solved, r.accepted,
            r.rank.rank, r.rank.undetermined_design, len(r.assessment.warnings), len(r.history))


def _solve(p, kernel, whole, monkeypatch):
    monkeypatch.setenv("NATSYNTH_KERNEL", kernel)
    monkeypatch.setattr(blocks, "WHOLE_LOOP", whole)
    from natsynth.synth.solvers import _block_loop as lk

    calls: list = []
    run = lk.gn_blocks
    monkeypatch.setattr(lk, "gn_blocks", lambda *a: calls.append(1) or run(*a))
    r = solve(p, method="gn")
    assert len(calls) == (1 if whole and kernel == "compiled" else 0)
    return r


@pytest.mark.parametrize("N", [15, 60])
def test_same_synthesis_as_the_python_loop_and_numpy(N, monkeypatch):
    """Designs to 1e-12 relative (the same stationary point; the iterates differ by the rounding
    of three sums, which the stationary stop does not amplify at these N), the same iterations,
    stop, message and verdict as newton() with the per-call kernels and as numpy."""
    p = scaled_problem(N)
    ref = _solve(p, "numpy", False, monkeypatch)
    for b in (_solve(p, "compiled", False, monkeypatch), _solve(p, "compiled", True, monkeypatch)):
        assert b.kernel == "compiled"
        if ref.rank.rank is None:  # above numpy's max_block the rank is skipped
            ref.rank = b.rank
        assert _verdict(b) == _verdict(ref)
        da, db = np.array(list(ref.design.values())), np.array(list(b.design.values()))
        assert np.abs(da - db).max() <= 1e-12 * np.abs(da).max()
        # along the way ΦᵀΦ agrees to 1e-8 only: the floor-regularised steps of this nearly flat
        # valley turn the rounding of one sum into ~1e-9 of a step (measured: the per-call kernels
        # differ from numpy by 1.4e-9, the whole loop from them by 1.3e-9), undone by convergence
        np.testing.assert_allclose(b.cost_history, ref.cost_history, rtol=1e-8, atol=0)


@pytest.mark.slow
@pytest.mark.parametrize("N", [300, 1000])
def test_same_synthesis_large(N, monkeypatch):
    test_same_synthesis_as_the_python_loop_and_numpy(N, monkeypatch)


def test_a_non_finite_start_stops_as_newton_does(monkeypatch):
    p = scaled_problem(20)
    x0 = p.x0.copy()
    x0[3] = np.nan
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    from natsynth.synth.solvers.gauss_newton import gauss_newton

    monkeypatch.setattr(blocks, "WHOLE_LOOP", True)
    a = gauss_newton(p, x0)
    monkeypatch.setattr(blocks, "WHOLE_LOOP", False)
    b = gauss_newton(p, x0)
    assert (a.stop_reason, a.message, a.iterations) == (b.stop_reason, b.message, b.iterations)
    assert a.stop_reason == "diverged" and a.kernel == b.kernel == "compiled"


def test_a_bound_leaves_the_python_loop(monkeypatch):
    """A finite bound: the line search projects the trial points (no expansion in t), which
    gn_blocks does not do: the view runs the Python loop."""
    p = scaled_problem(20, bounded=True)
    v = blocks.view(p, "compiled")
    assert isinstance(v, blocks.CompiledView) and not v.takes_whole_loop()
    assert blocks.run_gn(v, p.x0, max_iter=5, line_search_points=10, cost_tol=0.0, ftol=1e-12,
                         xtol=1e-12, cap=1.0) is None
    assert blocks.run_gn(p, p.x0, max_iter=5, line_search_points=10, cost_tol=0.0, ftol=1e-12,
                         xtol=1e-12, cap=1.0) is None


@pytest.mark.parametrize("opts", [{"max_iter": 3}, {"xtol": 1e-3}, {"cost_tol": 1e-2}, {"step_fraction": 0}])
def test_every_stop_as_newton_words_it(opts, monkeypatch):
    """max_iter, small_step, solved and the uncapped step: the stop, its message, the iterations
    and the trace length of newton() with the per-call kernels; the iterate to 1e-9 relative
    (stopped mid-way, before the convergence that undoes the rounding: see above)."""
    from natsynth.synth.solvers.gauss_newton import gauss_newton

    p = scaled_problem(20)
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    monkeypatch.setattr(blocks, "WHOLE_LOOP", True)
    a = gauss_newton(p, p.x0, **opts)
    monkeypatch.setattr(blocks, "WHOLE_LOOP", False)
    b = gauss_newton(p, p.x0, **opts)
    assert (a.stop_reason, a.message, a.iterations, len(a.trace.x)) == \
        (b.stop_reason, b.message, b.iterations, len(b.trace.x))
    assert np.abs(a.x - b.x).max() <= 1e-9 * np.abs(b.x).max()
    assert a.stop_reason == {"max_iter": "max_iter", "xtol": "small_step", "cost_tol": "solved",
                             "step_fraction": a.stop_reason}[next(iter(opts))]


@pytest.mark.parametrize("which", ["kernel", "all"])
def test_entries_of_compiled_equals_numpy(which):
    """The view's block order by the compiled counting sort: BlockArrow.entries_of's five arrays
    (numpy's stable argsort of the (row, column) keys) exactly, for the kernel's entries and for
    all of J's, and each kernel entry's slot their inverse at its CSR entry."""
    from natsynth.synth.solvers import _block_loop as lk

    p = scaled_problem(40)
    s = p.block_structure
    dest = s.dest[p._kernel_slot] if which == "kernel" else s.dest
    ref = s.entries_of(dest)
    got = lk.entries_of(dest, s.rdest, s.N, s.nb, s.nd, s.mb, s.m0)
    assert len(got) == len(ref) and all(np.array_equal(a, b) and a.dtype == b.dtype for a, b in zip(got, ref))
    e_entry = np.ascontiguousarray(p.kernel.e_entry, np.int64) if which == "kernel" else np.arange(dest.size)
    slot = lk.slots(got[3], e_entry)
    assert np.array_equal(got[3][slot], e_entry)
