"""The wide rank report's factorisation from one copy (:func:`synth.solvers._lapack._wide_inverse`):
R⁻¹ of Jᵀ = QR bit for bit the one of ``_triangular_inverse(_qr_r(J.T))`` (the same dgeqrf on
the same copy, the same dtrtri on the same triangle), ‖R‖_F² as the sum over R's triangle to
rounding (‖R‖_F = ‖J‖_F: Q is orthogonal; the sums differ by a few ulps, m·n·ε at most), None
for what the public route takes (a NaN, a singular R, a tall J); and the rank report it serves
is the one the public route gives."""

import numpy as np
import pytest
from natsynth.synth.solvers import _lapack, result


def _public(J):
    R = _lapack._qr_r(J.T)
    return _lapack._triangular_inverse(R), float((R * R).sum())


def test_wide_inverse_is_the_public_routes_numbers():
    if _lapack._dtrtri() is None or _lapack._qr_r_raw is None:
        pytest.skip("numpy without the bundled dtrtri or the QR gufunc: the public route only")
    rng = np.random.default_rng(4)
    shapes = [(57, 64), (1, 2), (6, 9), (30, 31), (12, 40)]
    for m, n in shapes:
        J = rng.standard_normal((m, n)) * rng.uniform(0.01, 100, n)
        J[rng.random((m, n)) < 0.6] = 0.0  # sparse as a Jacobian (exact zeros through the QR)
        J[np.arange(m), np.arange(m)] += 1.0  # full row rank
        Ri, fro = _lapack._wide_inverse(J)
        want, want_fro = _public(J)
        assert Ri.shape == (m, m) and Ri.tobytes() == np.ascontiguousarray(want).tobytes()
        assert abs(fro - want_fro) <= m * n * 2.3e-16 * want_fro
        assert np.array_equal(np.tril(Ri, -1), np.zeros((m, m)))
    J = rng.standard_normal((5, 8))
    J[2] = 0.0  # a zero row: R singular
    assert _lapack._wide_inverse(J) is None and _public(J)[0] is None
    J[2, 3] = np.nan
    assert _lapack._wide_inverse(J) is None
    assert _lapack._wide_inverse(rng.standard_normal((8, 5))) is None  # tall: not this case


def test_the_wide_rank_report_is_the_public_routes(monkeypatch):
    """rank_of_dense on wide matrices (proven full, ill-conditioned, rank-deficient) says what it
    said through the public route (_wide_inverse refused)."""
    class Cols:
        layout = type("L", (), {"design_index": {f"d{i}": i for i in range(12)}})()

    rng = np.random.default_rng(8)
    U, _ = np.linalg.qr(rng.standard_normal((7, 7)))
    V, _ = np.linalg.qr(rng.standard_normal((12, 12)))
    cases = []
    for s in ([1, 2, 3, 4, 5, 6, 7], [1, 1, 1, 1, 1, 1, 1e-7], [1, 1, 1, 1, 1, 1, 1e-12]):
        J = (U * np.asarray(s, float)) @ V[:7]
        J[:, 11] = 0.0
        cases.append(J)
    fast = [result.rank_of_dense(Cols(), J) for J in cases]
    monkeypatch.setattr(result, "_wide_inverse", lambda J: None)
    slow = [result.rank_of_dense(Cols(), J) for J in cases]
    assert fast == slow
    assert [k.rank for k in fast] == [7, 7, 6] and all("d11" in k.undetermined_design for k in fast)
