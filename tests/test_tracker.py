"""The vectorised tracker (synth.homotopy.tracker) against systems whose roots are known in
closed form or by brute force: a double root and a root at infinity classified, a dense random
quadratic system's Bézout count, the parameter path's derivative against finite differences,
batched tracking equal to one path at a time, and monodromy recovering a known fibre."""

import numpy as np
import pytest
from natsynth.synth.homotopy.tracker import (
    _ParameterPath,
    dedupe,
    monodromy,
    newton_polish,
    start_pair,
    total_degree,
    track_homotopy,
    track_parameter,
)


def _cubic(x):
    """(x − 2)² (x + 1): a double root at 2, a simple one at −1."""
    y = x[:, 0]
    return ((y - 2) ** 2 * (y + 1))[:, None], (2 * (y - 2) * (y + 1) + (y - 2) ** 2)[:, None, None]


def test_double_root_and_root_at_infinity_are_classified():
    # tracked from the degree-4 start x⁴ − 1: four paths, one must go to infinity (degree 3)
    H, x0 = total_degree(_cubic, [4], seed=1)
    r = track_homotopy(H, x0)
    assert r.ok.sum() == 1 and abs(r.x[r.ok][0, 0] + 1) < 1e-12
    assert r.singular.sum() == 2 and r.diverged.sum() == 1 and not r.failed.any()
    # a double root's paths approach as √(1 − t): stopped at 1 − t = 1e-10 and polished
    # linearly, they are within 1e-6 of 2 (not 1e-12: that is what singular means here)
    assert np.abs(r.x[r.singular][:, 0] - 2).max() < 1e-6


def _bivariate(x):
    """x² − y = 0, x y − 1 = 0: three finite roots (x³ = 1), total degree 4 (one at infinity)."""
    a, b = x[:, 0], x[:, 1]
    f = np.stack([a * a - b, a * b - 1], axis=1)
    J = np.zeros((len(a), 2, 2), complex)
    J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1] = 2 * a, -1, b, a
    return f, J


def test_bivariate_roots_of_unity_and_one_at_infinity():
    H, x0 = total_degree(_bivariate, [2, 2], seed=2)
    r = track_homotopy(H, x0)
    assert r.ok.sum() == 3 and r.diverged.sum() == 1
    want = np.exp(2j * np.pi * np.arange(3) / 3)
    want = np.stack([want, want ** 2], axis=1)   # x³ = 1, y = x²
    assert _same_set(r.x[r.ok], want, 1e-12)


def _dense_quadratic(n, seed):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n, n)) + 1j * rng.standard_normal((n, n, n))
    B = rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))
    c = rng.standard_normal(n) + 1j * rng.standard_normal(n)

    def q(x):
        v = np.einsum("ijk,mj,mk->mi", A, x, x) + x @ B.T + c
        J = np.einsum("ijk,mk->mij", A, x) + np.einsum("ikj,mk->mij", A, x) + B[None]
        return v, J
    return q


@pytest.mark.parametrize("n", [3, 5])
def test_dense_random_quadratic_system_has_its_bezout_count(n):
    # a dense system with random complex coefficients has 2ⁿ isolated, nonsingular roots
    q = _dense_quadratic(n, n)
    H, x0 = total_degree(q, [2] * n, seed=n)
    r = track_homotopy(H, x0)
    assert r.ok.sum() == 2 ** n and len(dedupe(r.x[r.ok])) == 2 ** n
    assert np.abs(q(r.x[r.ok])[0]).max() < 1e-10 and r.residual[r.ok].max() < 1e-13


def _param_system(x, p):
    """x_i² − p_i + p_{i+1} x_{i+1}: a coupled square system with derivatives in x and p."""
    n = x.shape[1]
    nxt = np.roll(np.arange(n), -1)
    f = x * x - p[:, :n] + p[:, n:] * x[:, nxt]
    fx = np.zeros((x.shape[0], n, n), complex)
    fp = np.zeros((x.shape[0], n, 2 * n), complex)
    i = np.arange(n)
    fx[:, i, i] = 2 * x
    fx[:, i, nxt] += p[:, n:]
    fp[:, i, i] = -1
    fp[:, i, n + i] = x[:, nxt]
    return f, fx, fp


def test_parameter_path_derivative_matches_finite_differences():
    rng = np.random.default_rng(4)
    m, n = 3, 3
    x = rng.standard_normal((m, n)) + 1j * rng.standard_normal((m, n))
    p0, p1 = (rng.standard_normal((m, 2 * n)) + 1j * rng.standard_normal((m, 2 * n)) for _ in range(2))
    H = _ParameterPath(_param_system, p0, p1, np.exp(0.7j), m)
    s = np.array([0.2, 0.5, 0.9])
    h, hx, ht = H(np.arange(m), x, s)
    e = 1e-6   # central differences: error O(e²) ≈ 1e-12, far below the 1e-8 asked
    hp, _, _ = H(np.arange(m), x, s + e)
    hm, _, _ = H(np.arange(m), x, s - e)
    assert np.abs((hp - hm) / (2 * e) - ht).max() < 1e-8
    for j in range(n):
        dx = np.zeros((m, n))
        dx[:, j] = e
        fd = (H(np.arange(m), x + dx, s)[0] - H(np.arange(m), x - dx, s)[0]) / (2 * e)
        assert np.abs(fd - hx[:, :, j]).max() < 1e-8


def _fibre(p):
    """Every root of _param_system at p for n = 3 by a total-degree run (the reference set)."""
    H, x0 = total_degree(lambda x: _param_system(x, np.broadcast_to(p, (x.shape[0], p.size)))[:2], [2, 2, 2], seed=9)
    r = track_homotopy(H, x0)
    assert r.ok.sum() == 8
    return r.x[r.ok]


def _same_set(a, b, tol=1e-9):
    return len(a) == len(b) and all(np.abs(b - y).max(axis=1).min() < tol for y in a)


def test_parameter_homotopy_batched_equals_one_by_one_and_reaches_the_target_fibre():
    rng = np.random.default_rng(5)
    p0, p1 = (rng.standard_normal(6) + 1j * rng.standard_normal(6) for _ in range(2))
    S0, S1 = _fibre(p0), _fibre(p1)
    r = track_parameter(_param_system, S0, p0, p1, seed=1)
    assert r.ok.all() and _same_set(r.x, S1)
    one = [track_parameter(_param_system, S0[i:i + 1], p0, p1, seed=1) for i in range(len(S0))]
    assert np.abs(np.concatenate([o.x for o in one]) - r.x).max() < 1e-12
    b = track_parameter(_param_system, S0, p0, p1, seed=1, batch=3)
    assert np.abs(b.x - r.x).max() < 1e-12 and (b.steps == r.steps).all()
    polished, res = newton_polish(_param_system, r.x, p1)
    assert res.max() < 1e-14


def test_monodromy_from_one_point_finds_the_whole_fibre():
    x, p = start_pair(_param_system, 3, 6, seed=2)
    assert np.abs(_param_system(x[None], p[None])[0]).max() < 1e-12
    S, stats = monodromy(_param_system, x[None], p, seed=4)   # stall = 5 quiet loops
    assert _same_set(S, _fibre(p), 1e-8) and stats["loops"] >= 3 and stats["paths"] > 0


def test_dask_batches_give_the_single_process_endpoints():
    distributed = pytest.importorskip("distributed")
    from natsynth.synth.homotopy.tracker import track_parameter_dask
    rng = np.random.default_rng(6)
    p0, p1 = (rng.standard_normal(6) + 1j * rng.standard_normal(6) for _ in range(2))
    S0 = _fibre(p0)
    here = track_parameter(_param_system, S0, p0, p1, seed=2)
    with distributed.Client(processes=False, n_workers=2, threads_per_worker=1, dashboard_address=":0") as c:
        track_parameter_dask(c, _param_system, S0[:2], p0, p1, batch=1, seed=2)   # a first call, then:
        there = track_parameter_dask(c, _param_system, S0, p0, p1, batch=3, seed=2)   # (it lost F once)
    assert there.ok.all() and np.abs(there.x - here.x).max() < 1e-12
