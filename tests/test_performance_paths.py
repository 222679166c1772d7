"""The fast paths of the core (cached CSR structure, batched residuals, block-arrow normal
equations, block rank) give the same numbers as the plain ones. No timing here: speed is measured
by ``benchmarks/run.py``."""

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from natsynth.synth import Model, solve
from natsynth.synth.core.blockarrow import BlockArrow
from natsynth.synth.core.constraints import KINDS
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers.common import normal_step
from natsynth.synth.solvers.result import _rank_block, rank_report
from natsynth.synth.synthesis import load_spec

EXAMPLES = Path(__file__).parent.parent / "examples"
RNG = np.random.default_rng(11)


def _spatial_model(N: int = 6) -> Model:
    """A small spatial guidance problem: two points on rods, a prescribed axis, a lincomb
    (an unknown named twice in one equation: duplicate Jacobian entries), a design anchor."""
    pps = [str(i) for i in range(N)]
    t = np.linspace(-1, 1, N)
    m = Model(3, pps, name="toy")
    m.point("A", fixed=[0.0, 0.0, 1.0])
    m.point("B", fixed=[0.2, -0.1, -1.0])
    m.point("P", initial={p: [1.0 + 0.1 * t[i], 0.0, 0.5] for i, p in enumerate(pps)})
    m.point("R", initial={p: [1.1, 0.1, -0.5 + 0.1 * t[i]] for i, p in enumerate(pps)})
    m.point("W", prescribed={p: [1.2, 0.0, 0.3 * t[i]] for i, p in enumerate(pps)})
    m.point("V", prescribed={p: [1.2, -0.1, 0.3 * t[i]] for i, p in enumerate(pps)})
    for k, v in {"L1": 1.1, "L2": 1.2, "LP": 0.5, "D": 0.01, "c1": 0.3, "c2": 0.2}.items():
        m.design_variable(k, v)
    m.add("distance", points=["A", "P"], length="L1")
    m.add("distance", points=["B", "R"], length="L2")
    m.add("distance", points=["W", "P"], length="LP")
    m.add("dot", a=["W", "P"], b=["P", "R"], value="D")
    m.add("lincomb", point="R", origin="W", basis=[["W", "P"], ["W", "V"]],
          coefficients=["c1", "c2"])
    m.add("anchor", design="L1", weight=0.1)
    return m


def _problems():
    out = [("fourbar", Problem.from_model(load_spec(EXAMPLES / "fourbar_path.toml"))),
           ("wiper1", Problem.from_model(load_spec(EXAMPLES / "wiper_linkage1.toml"))),
           ("toy", Problem.from_model(_spatial_model()))]
    five = EXAMPLES / "five_link.toml"
    if five.exists():
        out.append(("five_link", Problem.from_model(load_spec(five))))
    return out


PROBLEMS = _problems()
IDS = [n for n, _ in PROBLEMS]


@pytest.mark.parametrize("name,p", PROBLEMS, ids=IDS)
def test_cached_csr_jacobian_equals_coo_assembly(name, p):
    for _ in range(3):
        x = p.x0 + RNG.normal(scale=0.05, size=p.nx)
        J, ref = p.jacobian(x), p.jacobian_coo(x)
        assert J.shape == ref.shape
        assert J.has_canonical_format
        ref.sum_duplicates()
        np.testing.assert_array_equal(J.indptr, ref.indptr)
        np.testing.assert_array_equal(J.indices, ref.indices)
        np.testing.assert_allclose(J.data, ref.data, rtol=1e-15, atol=0)


def test_duplicate_entries_are_summed():
    p = Problem.from_model(_spatial_model())
    # the lincomb names W and P in two basis operands: more Jacobian values than CSR slots
    # (every row fused: the kernel's own values, summed into its entries; else the scatter's)
    assert (p.kernel.e_q.size if p._slot is None else p._slot.size) > p._csr_indices.size
    x = p.x0 + RNG.normal(scale=0.05, size=p.nx)
    np.testing.assert_allclose(p.jacobian(x).toarray(), p.jacobian_coo(x).toarray(), rtol=1e-15)


@pytest.mark.parametrize("name,p", PROBLEMS, ids=IDS)
def test_batched_residuals_equal_single(name, p):
    X = p.x0 + RNG.normal(scale=0.05, size=(7, p.nx))
    R = p.residuals(X)
    assert R.shape == (7, p.m)
    for t in range(7):
        np.testing.assert_array_equal(R[t], p.residual(X[t]))


def test_batched_residuals_chunked(monkeypatch):
    import natsynth.synth.core.batch as batch_module

    p = Problem.from_model(_spatial_model())
    X = p.x0 + RNG.normal(scale=0.05, size=(5, p.nx))
    full = p.residuals(X)
    monkeypatch.setattr(batch_module, "BATCH_ROWS", p.m * 2)  # 5 points > 2 m rows: per point
    np.testing.assert_array_equal(p.residuals(X), full)


def test_every_kind_is_row_wise():
    """residuals() stacks trial points as extra rows: every kind must treat rows independently."""
    from test_jacobians import _cases

    for name, kwargs, dims in _cases():
        for dim in dims:
            kind = KINDS[name](dim, **kwargs)
            args = [RNG.normal(size=(6, s)) + (1.5 if s == 1 else 0.0) for s in kind.arg_sizes()]
            whole = kind.compute_error(args)
            for r in range(6):
                np.testing.assert_array_equal(kind.compute_error([a[r:r + 1] for a in args]),
                                              whole[r:r + 1], err_msg=name)


def test_block_structure_detection():
    assert Problem.from_model(load_spec(EXAMPLES / "fourbar_path.toml")).block_structure is not None
    # the wiper's alignment ties precision points 1 and 2: no block-arrow structure
    assert Problem.from_model(load_spec(EXAMPLES / "wiper_linkage1.toml")).block_structure is None


@pytest.mark.parametrize("damping", [0.0, 1e-3, 1.0])
@pytest.mark.parametrize("name,p", [(n, p) for n, p in PROBLEMS if p.block_structure is not None],
                         ids=[n for n, p in PROBLEMS if p.block_structure is not None])
def test_block_normal_step_equals_sparse(name, p, damping):
    bs = p.block_structure
    assert isinstance(bs, BlockArrow)
    x = p.x0 + RNG.normal(scale=0.05, size=p.nx)
    J, r = p.jacobian(x), p.residual(x)
    dx, g = bs.normal_step(J.data, r, damping=damping)
    # reference: the assembled normal equations, dense
    A = (J.T @ J).toarray()
    d = np.diag(A)
    scale = d.max()
    A = A + np.diag(damping * np.maximum(d, 1e-12 * scale) + 1e-12 * scale)
    ref = np.linalg.solve(A, -(J.T @ r))
    np.testing.assert_allclose(g, J.T @ r, rtol=1e-12, atol=1e-12 * np.abs(g).max())
    # both solve the same system to rounding (backward error); the paper's five-link system is
    # underdetermined (cond ~ 1e12 with the floor), so compare residuals, then values loosely
    nrm = np.linalg.norm(A, 2) * np.linalg.norm(ref)
    assert np.linalg.norm(A @ dx + J.T @ r) <= 1e-10 * nrm
    tol = 1e-6 if np.linalg.cond(A) < 1e8 else 1e-2
    np.testing.assert_allclose(dx, ref, rtol=tol, atol=tol * np.abs(ref).max())


def test_sparse_fallback_normal_step_large(monkeypatch):
    """Above DENSE_LIMIT the unstructured path factorises with SuperLU."""
    import natsynth.synth.solvers.common as common

    p = Problem.from_model(_spatial_model(12))
    x = p.x0 + RNG.normal(scale=0.05, size=p.nx)
    J, r = p.jacobian(x), p.residual(x)
    dense, _ = normal_step(J, r)
    monkeypatch.setattr(common, "DENSE_LIMIT", 0)
    sparse, _ = normal_step(J, r)
    np.testing.assert_allclose(sparse, dense, rtol=1e-8, atol=1e-10 * np.abs(dense).max())


def test_all_zero_normal_equations_give_a_zero_step():
    J = sp.csr_matrix(np.zeros((3, 2)))
    dx, _ = normal_step(J, np.ones(3))  # the floor keeps an all-zero system solvable
    assert np.all(dx == 0)


@pytest.mark.parametrize("dense", [True, False])
def test_singular_normal_equations_raise(monkeypatch, dense):
    """A Jacobian that is not finite makes the step non-finite: LinAlgError, which the methods
    turn into stop reason "singular"."""
    import natsynth.synth.solvers.common as common

    if not dense:
        monkeypatch.setattr(common, "DENSE_LIMIT", 0)
    J = sp.csr_matrix(np.array([[np.nan, 0.0], [0.0, 1.0], [1.0, 1.0]]))
    with pytest.raises(np.linalg.LinAlgError):
        normal_step(J, np.ones(3))


@pytest.mark.parametrize("name,p", [(n, p) for n, p in PROBLEMS if p.block_structure is not None],
                         ids=[n for n, p in PROBLEMS if p.block_structure is not None])
def test_block_rank_equals_dense(name, p):
    x = p.x0 + RNG.normal(scale=0.01, size=p.nx)
    dense = rank_report(p, x, dense_limit=10**9)
    block = _rank_block(p, x, p.block_structure)
    assert (block.rank, block.redundant_equations, block.undetermined_directions) == \
        (dense.rank, dense.redundant_equations, dense.undetermined_directions)
    assert block.undetermined_design == dense.undetermined_design


def test_rank_deficient_block_rank():
    """A design variable that no equation sees is undetermined in both reports."""
    m = _spatial_model()
    m.design_variable("unused", 1.0)
    m.add("dot", a=["W", "P"], b=["W", "V"], value="unused", weight=0.0 + 1.0)
    m.design_variable("ghost", 2.0)
    m.add("anchor", design="ghost", weight=1.0)
    m.add("anchor", design="ghost", weight=2.0)  # redundant row
    p = Problem.from_model(m)
    dense = rank_report(p, p.x0, dense_limit=10**9)
    block = _rank_block(p, p.x0, p.block_structure)
    assert block.rank == dense.rank
    assert block.redundant_equations == dense.redundant_equations


@pytest.mark.parametrize("method", ["gn", "lm"])
def test_solvers_agree_with_and_without_structure(method, monkeypatch):
    """The same solve with the block path disabled reaches the same design. The toy has 42
    unknowns, below DENSE_LIMIT: the limit is lowered to 0 so that the block path is really
    taken (counted), and then the general sparse (SuperLU) path."""
    import importlib

    # numpy's block elimination is what is counted (the compiled kernels have their own tests)
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    # the package re-exports the functions under the modules' names: fetch the modules themselves
    for name in ("common", "gauss_newton", "levenberg_marquardt"):
        monkeypatch.setattr(importlib.import_module(f"natsynth.synth.solvers.{name}"), "DENSE_LIMIT", 0)
    p = Problem.from_model(_spatial_model())
    assert p.block_structure is not None
    calls = []
    real = BlockArrow.normal_step

    def counted(self, *args, **kwargs):
        calls.append(1)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(BlockArrow, "normal_step", counted)
    fast = solve(p, method=method)
    assert len(calls) >= fast.iterations > 0  # every step went through the block elimination
    p._block_structure = None  # force the general sparse path
    calls.clear()
    plain = solve(p, method=method)
    assert calls == []
    assert fast.status == plain.status
    assert abs(fast.objective_final - plain.objective_final) <= 1e-10 + 1e-6 * plain.objective_final
    for k in plain.design:
        assert fast.design[k] == pytest.approx(plain.design[k], rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("name,p", PROBLEMS, ids=IDS)
def test_grouped_evaluation_equals_per_instance(name, p):
    """Instances of one kind are stacked into one call; the residual is unchanged bit for bit
    (kinds on their own code), and the fused kernel agrees to rounding."""
    assert len(p._groups) <= len(p.instances)
    x = p.x0 + RNG.normal(scale=0.05, size=p.nx)
    per_instance = np.concatenate([e.ravel() for e in p._errors(p.z(x), p.instances)]) * p._weights
    plain = Problem(p.layout, p.instances, p.checks, fuse=False)
    np.testing.assert_array_equal(plain.residual(x), per_instance)
    np.testing.assert_allclose(p.residual(x), per_instance, rtol=0, atol=1e-14 * (1 + np.abs(per_instance).max()))


@pytest.mark.parametrize("name,p", PROBLEMS, ids=IDS)
def test_dense_jacobian_equals_sparse(name, p):
    x = p.x0 + RNG.normal(scale=0.05, size=p.nx)
    np.testing.assert_array_equal(p.jacobian_dense(x), p.jacobian(x).toarray())


def test_block_and_dense_rank_name_the_same_undetermined_design():
    """The undetermined design variables are read from the null space itself (the projection's
    length), not from one basis of it: the dense SVD and the block report choose different bases,
    and by a largest-component rule they disagreed at 28 of 200 points near the five-link start."""
    five = EXAMPLES / "five_link.toml"
    p = Problem.from_model(load_spec(five))
    rng = np.random.default_rng(0)
    for _ in range(40):
        x = p.x0 + rng.normal(scale=0.01, size=p.nx)
        dense = rank_report(p, x, dense_limit=10**9)
        block = _rank_block(p, x, p.block_structure)
        assert (block.rank, block.undetermined_design) == (dense.rank, dense.undetermined_design)
