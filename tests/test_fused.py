"""The fused kernel (synth/core/fused.py) against each kind's own code and against finite differences:
every kind is either fused and reproduces its residual and Jacobian, or stays on its own code;
a compiled problem gives the same Φ, J, batches, line-search polynomial and solve either way."""

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.core.constraints import KINDS
from natsynth.synth.core.forms import NotFusable, Sym, fusable_terms, trace
from natsynth.synth.core.fused import FusedKernel, GroupLayout, Template
from natsynth.synth.core.problem import Problem
from natsynth.synth.spec.load import solver_options
from natsynth.synth.synthesis import load_spec
from test_jacobians import CASES

EXAMPLES = Path(__file__).parent.parent / "examples"
RNG = np.random.default_rng(17)
#: kinds whose residual is not a sum of products of (1/y, cos y, sin y of) linear forms of at
#: most synth.core.forms.MAX_DEGREE factors: a 6 × 6 determinant (linedet), (p − c)·(u × r)/ρ (joint_angle,
#: four factors since its rows are in angle units)
NOT_POLYNOMIAL = {"linedet", "joint_angle"}


def _group(kind, R: int, n_const: int) -> tuple[GroupLayout | None, np.ndarray, int]:
    """One group of R rows whose arguments are consecutive z entries; the last n_const
    columns of every row are constants (z index ≥ nx)."""
    widths = kind.arg_sizes()
    W = sum(widths)
    nvar = W - n_const
    ix = np.empty((R, W), np.int64)
    ix[:, :nvar] = np.arange(R * nvar).reshape(R, nvar)
    ix[:, nvar:] = R * nvar + np.arange(R * n_const).reshape(R, n_const)
    terms = fusable_terms(kind, widths)
    if terms is None:
        return None, ix, R * nvar
    m = kind.n_eq()
    return GroupLayout(kind, ix, widths, np.arange(R * m), np.ones(R), Template.of(terms, m)), ix, R * nvar


@pytest.mark.parametrize("name,kwargs,dim", CASES, ids=[f"{c[0]}-{c[2]}d" for c in CASES])
def test_kind_fused_or_left_alone(name, kwargs, dim):
    kind = KINDS[name](dim, **kwargs)
    R = 5
    g, ix, nx = _group(kind, R, n_const=1)
    if g is None:
        assert name in NOT_POLYNOMIAL, f"{name} should fuse: its rows are products of linear forms"
        return
    assert name not in NOT_POLYNOMIAL
    k = FusedKernel([g], nx, ix.size, R * kind.n_eq())
    z = RNG.normal(size=ix.size) + 1.5
    args = [z[ix[:, a:b]] for a, b in zip(np.cumsum([0, *kind.arg_sizes()[:-1]]), np.cumsum(kind.arg_sizes()))]
    e = kind.compute_error(args).ravel()
    np.testing.assert_allclose(k.residual(z), e, rtol=0, atol=1e-13 * (1 + np.abs(e).max()))
    # the kind's analytic blocks, scattered by hand, against the kernel's entries
    J = np.zeros((R * kind.n_eq(), ix.size))
    m = kind.n_eq()
    col = 0
    for blk, w in zip(kind.compute_jacobian(args), kind.arg_sizes()):
        blk = np.broadcast_to(blk, (R, m, w))
        for r in range(R):
            for j in range(w):
                J[r * m:(r + 1) * m, ix[r, col + j]] += blk[r, :, j]
        col += w
    got = np.zeros((R * m, nx))
    got[k.jac_rows, k.jac_cols] = k.jacobian(z)
    np.testing.assert_allclose(got, J[:, :nx], rtol=0, atol=1e-12 * (1 + np.abs(J).max()))
    # and against central differences of the kernel's own residual
    h = 1e-6
    fd = np.empty_like(got)
    for j in range(nx):
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        fd[:, j] = (k.residual(zp) - k.residual(zm)) / (2 * h)
    np.testing.assert_allclose(got, fd, rtol=1e-6, atol=1e-7)
    # several points at once equal the single evaluations bit for bit
    Z = z + 0.1 * RNG.normal(size=(4, z.size))
    RZ, JZ = k.residual(Z), k.jacobian(Z)
    for t in range(4):
        np.testing.assert_array_equal(RZ[t], k.residual(Z[t]))
        np.testing.assert_array_equal(JZ[t], k.jacobian(Z[t]))


def test_tracer_refuses_what_is_not_a_product_of_linear_forms():
    u, v = Sym({0: 1.0}), Sym({1: 1.0})
    for bad in (lambda: u / (u * v), lambda: (u * v).cos(), lambda: u ** 0.5, lambda: u * u * u * v,
                lambda: u * u * u * u.cos()):
        with pytest.raises(NotFusable):
            bad()
    assert (u - v).prods == [] and (u - v).lin == {0: 1.0, 1: -1.0}  # a difference stays one form
    assert (u / (u - v)).prods == [(1.0, (("id", ((0, 1.0),)), ("inv", ((0, 1.0), (1, -1.0)))))]
    assert trace(KINDS["angle2d"](2), [2, 2, 1, 1]) is not None
    assert trace(KINDS["linedet"](3), KINDS["linedet"](3).arg_sizes()) is None


def test_a_kind_with_a_wrong_jacobian_is_not_fused():
    """The build-time check compares the trace with the kind's own compute_jacobian."""
    try:
        class Broken(KINDS["distance"]):
            name = "broken_distance_for_test"   # a kind registers by being defined: unregistered below

            def compute_jacobian(self, args):
                blocks = super().compute_jacobian(args)
                return [1.01 * b for b in blocks]

        assert fusable_terms(KINDS["distance"](2), [2, 2, 1]) is not None
        assert fusable_terms(Broken(2), [2, 2, 1]) is None
    finally:
        KINDS.pop("broken_distance_for_test", None)


def _specs():
    # mechanism specs: the top level and the textbook tasks (suspensions/ are hardpoint specs)
    return sorted(EXAMPLES.glob("*.toml")) + sorted(EXAMPLES.glob("textbook/*.toml"))


@pytest.mark.parametrize("spec", _specs(), ids=lambda p: p.stem)
def test_problem_fused_equals_kinds(spec):
    model = load_spec(spec)
    a, b = Problem.from_model(model, fuse=True), Problem.from_model(model, fuse=False)
    assert a.kernel is not None and b.kernel is None
    x = a.x0 * (1 + 0.01 * RNG.normal(size=a.nx)) + 0.01 * RNG.normal(size=a.nx)
    dx = 0.05 * RNG.normal(size=a.nx)

    def close(u, v):
        np.testing.assert_allclose(u, v, rtol=0, atol=1e-13 * (1 + np.abs(v).max()))

    close(a.residual(x), b.residual(x))
    close(a.jacobian_dense(x), b.jacobian_dense(x))
    close(a.jacobian_values(x), b.jacobian_values(x))
    X = x + 0.01 * RNG.normal(size=(6, a.nx))
    close(a.residuals(X), b.residuals(X))
    C = a.consts * (1 + 0.01 * RNG.normal(size=(6, a.consts.size)))
    Z = np.concatenate([X, C], axis=1)
    close(a.residuals_z(Z), b.residuals_z(Z))
    JA, JB = a.jacobians_z(Z), b.jacobians_z(Z)
    assert (JA is None) == (JB is None)
    if JA is not None:
        close(JA, JB)
    ts = np.arange(1, 11) / 10
    close(a.residuals_along(x, dx, ts), b.residuals(x + ts[:, None] * dx))


@pytest.mark.parametrize("spec", ["five_link.toml", "fourbar_path.toml", "wiper_linkage2.toml",
                                  "fourbar_function_ls.toml"])
def test_solve_fused_equals_kinds(spec):
    from natsynth.synth.solvers.front import solve

    model = load_spec(EXAMPLES / spec)
    opts = solver_options(model)
    ra = solve(Problem.from_model(model, fuse=True), **opts)
    rb = solve(Problem.from_model(model, fuse=False), **opts)
    assert ra.outcome == rb.outcome and ra.status_name == rb.status_name
    problem = Problem.from_model(model)
    if problem.m < problem.nx:
        # underdetermined (the paper five-link: 57 rows, 64 unknowns): a rounding-level change of
        # the line search's choice lands elsewhere on the solution manifold; both must be exact
        assert ra.objective_final <= 1e-20 and rb.objective_final <= 1e-20
        return
    for k, v in rb.design.items():
        assert ra.design[k] == pytest.approx(v, rel=1e-8, abs=1e-10), k


def test_kind_key_tells_parameters_apart_exactly():
    """Grouping and the trace cache key a kind by its parameters exactly: two kinds whose array
    parameter differs beyond repr's 8 digits are different kinds."""
    a, b = KINDS["distance"](3), KINDS["distance"](3)
    assert a.key() == b.key()
    a.probe = np.array([0.1234567890123])
    b.probe = np.array([0.1234567890124])
    assert repr(a.probe) == repr(b.probe) and a.key() != b.key()
    assert KINDS["coordinate"](3, axis=0).key() != KINDS["coordinate"](3, axis=1).key()


@pytest.mark.parametrize("spec", _specs(), ids=lambda p: p.stem)
def test_int32_layout_same_numbers_bit_for_bit(spec, monkeypatch):
    """The compile's index arrays in int32 (its memory at 10,000 precision points) index the
    same entries as the int64 layout it replaced: Φ, J (CSR and dense) and Φ along a line equal
    to the bit, and the kernel's arrays equal value for value."""
    from natsynth.synth.core import fused

    model = load_spec(spec)
    a = Problem.from_model(model)
    monkeypatch.setattr(fused, "INDEX_LIMIT", 0)  # every index int64, as before
    b = Problem.from_model(model)
    if a.kernel is None:
        return
    assert a.kernel.e_q.dtype == np.int32 and b.kernel.e_q.dtype == np.int64
    for name in ("form_cols", "form_id", "term_row", "rows", "e_q", "e_entry", "jac_key", "coef", "e_u"):
        np.testing.assert_array_equal(getattr(a.kernel, name), getattr(b.kernel, name))
    x = a.x0 + 1e-3 * np.cos(np.arange(a.nx))
    dx = 1e-2 * np.sin(np.arange(a.nx))
    np.testing.assert_array_equal(a.residual(x), b.residual(x))
    Ja, Jb = a.jacobian(x), b.jacobian(x)
    np.testing.assert_array_equal(Ja.indptr, Jb.indptr)
    np.testing.assert_array_equal(Ja.indices, Jb.indices)
    np.testing.assert_array_equal(Ja.data, Jb.data)
    np.testing.assert_array_equal(a.jacobian_dense(x), b.jacobian_dense(x))
    if a.polynomial_line:
        ts = np.arange(1, 11) / 10.0
        np.testing.assert_array_equal(a.residuals_along(x, dx, ts), b.residuals_along(x, dx, ts))
