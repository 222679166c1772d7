"""What a compiled problem does not hold (issue 28, item 2: the whole job at N = 10,000 within
300 MiB; benchmarks/jobmem.py measures it): no Jacobian scatter when the fused kernel takes every
row, each group's argument arrays as views of its one gather, and the coordinates built with the
garbage collector paused and left as it was — each with the numbers of the reference assembly."""

from __future__ import annotations

import gc
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.core.problem import Problem

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))
from benchmarks import fivelink  # noqa: E402


def scaled_problem(N: int) -> Problem:
    """The benchmark's scaled five-link (benchmarks/run.py group_scaling): fully fused."""
    model = fivelink.scaled_model(N, fivelink.travel_poses(np.linspace(-0.1, 0.1, N)))
    for k in list(model.design):
        model.add("anchor", design=k, weight=1e-3 * math.sqrt(N), at=[model.precision_points[0]])
    return Problem.from_model(model)


def test_fully_fused_problem_builds_no_scatter_and_its_jacobian_is_the_reference():
    p = scaled_problem(12)
    assert p.kernel is not None and p.kernel.all_rows and not p._rest
    x = p.x0 + np.random.default_rng(3).normal(scale=1e-3, size=p.nx)
    J, ref = p.jacobian(x), p.jacobian_coo(x)
    assert p._scatter is None  # never built: every value came by the kernel's slots
    np.testing.assert_array_equal(J.indptr, ref.indptr)
    np.testing.assert_array_equal(J.indices, ref.indices)
    # the same values; the COO reference sums duplicate entries in its own order (1 ulp each)
    np.testing.assert_allclose(J.data, ref.data, rtol=4 * np.finfo(float).eps, atol=0)


def test_unfused_rows_still_scatter_to_the_reference():
    p = Problem.from_model(scaled_problem(5).model, fuse=False)
    assert p._rest
    x = p.x0 + np.random.default_rng(4).normal(scale=1e-3, size=p.nx)
    J, ref = p.jacobian(x), p.jacobian_coo(x)
    assert p._scatter is not None
    np.testing.assert_array_equal(J.indices, ref.indices)
    np.testing.assert_allclose(J.data, ref.data, rtol=4 * np.finfo(float).eps, atol=0)
    np.testing.assert_allclose(p.jacobian_dense(x), ref.toarray(), rtol=4 * np.finfo(float).eps, atol=0)


def test_group_arguments_are_views_of_the_one_gather():
    p = scaled_problem(6)
    for (_, index, _), (ixcat, cuts, _) in zip(p._groups, p._fused):
        for ix, c in zip(index, cuts):
            assert np.shares_memory(ix, ixcat)
            np.testing.assert_array_equal(ix, ixcat[:, c])


@pytest.mark.parametrize("enabled", [True, False])
def test_coordinates_leave_the_collector_as_they_found_it(enabled):
    p = scaled_problem(4)
    z = p.z(p.x0)
    was = gc.isenabled()
    try:
        (gc.enable if enabled else gc.disable)()
        got = p.coordinates_of(z)
        assert gc.isenabled() is enabled
        # the same values as entity by entity, point by point
        for i, pp in enumerate(p.model.precision_points):
            for name, ix in p.layout.entity_index.items():
                assert got[pp][name] == [float(v) for v in z[ix][i]]
    finally:
        (gc.enable if was else gc.disable)()


def test_whole_job_memory_is_traced_in_one_run():
    """benchmarks/jobmem.py's traced figure covers everything the job allocates: a job that holds
    two arrays at once peaks at their sum, not at the larger one (the figure the old benchmark,
    a max of separately traced parts, reported)."""
    from benchmarks import jobmem

    def job():
        a = np.ones(2**20)  # 8 MiB
        b = np.ones(2**20)
        return a.sum() + b.sum()

    peak = jobmem.traced_peak(job)
    assert 2 * 8 * 2**20 <= peak < 2 * 8 * 2**20 + 2**20


@pytest.mark.slow
def test_whole_job_rss_of_a_small_job():
    """The subprocess's peak RSS above its post-import baseline, for the 3-point job: positive
    and well below the whole process (the baseline is taken after the imports)."""
    from benchmarks import jobmem

    got = jobmem.rss_peak(3, "numpy")
    assert "error" not in got, got
    assert 0 < got["rss_peak_bytes"] < got["baseline_bytes"]
    assert got["peak_bytes"] == got["baseline_bytes"] + got["rss_peak_bytes"]


def test_instance_arguments_are_views_of_their_groups_gather():
    p = scaled_problem(6)
    ref = Problem.from_model(p.model)  # the same build; its gathers compared against each instance
    for inst in p.instances:
        assert any(np.shares_memory(inst.index[0], ixcat) for ixcat, _, _ in p._fused)
    for a, b in zip(p.instances, ref.instances):
        assert all(np.array_equal(u, v) for u, v in zip(a.index, b.index))
    np.testing.assert_array_equal(p.residual(p.x0), ref.residual(ref.x0))


def test_large_problems_kernel_arrays_are_views_not_int64_copies():
    """A problem only the block kernels take (nx > DENSE_LIMIT) gets its kernel arrays as views of
    the fused kernel's int32 ones (compiled.INDEX), no dense-J positions; a small one keeps the
    dense kernels' one specialisation, int64 throughout, with the same values."""
    from natsynth.synth.solvers import compiled
    from natsynth.synth.solvers.common import DENSE_LIMIT

    big = scaled_problem(20)
    assert big.nx > DENSE_LIMIT
    fk, K = big.kernel, compiled.arrays(big.kernel)
    for i, own in ((0, fk.form_cols), (2, fk.form_id), (6, fk.F_stack), (8, fk.term_row), (10, fk.e_q)):
        assert np.shares_memory(K[i], own), i
    assert K[0].dtype == K[6].dtype == K[10].dtype == compiled.INDEX and K[13].size == 0
    small = scaled_problem(3)
    assert small.nx <= DENSE_LIMIT
    Ks = compiled.arrays(small.kernel)
    assert all(a.dtype in (np.int64, np.float64) for a in Ks if isinstance(a, np.ndarray))
    np.testing.assert_array_equal(Ks[13], small.kernel.jac_key[small.kernel.e_entry])
    np.testing.assert_array_equal(Ks[6], np.stack(small.kernel.F))
