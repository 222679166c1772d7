"""The compiled sweep's anchor inverse (synth/solvers/_sweep_linalg.py) and its start of each
chord from the points just corrected (_sweep_kernels._extrapolate), against independent
references: the inverse by its column solves (lu_apply, to the bit) and by A·X = I, the
quartic's exactness on a quartic. Skipped when numba is absent."""

from __future__ import annotations

import numpy as np
import pytest

numba = pytest.importorskip("numba")
from natsynth.synth.solvers import _sweep_kernels as sk  # noqa: E402
from natsynth.synth.solvers import _sweep_linalg as sl  # noqa: E402


def test_lu_inverse_into_is_the_column_solves():
    rng = np.random.default_rng(11)
    for n in (1, 3, 21):
        A = rng.standard_normal((n, n)) + np.diag(rng.uniform(-3, 3, n))
        X = np.empty((n, n))
        sl.lu_inverse_into(A, X)
        LU, perm, regular = sl.lu_factor(A)
        assert regular
        cols = np.column_stack([sl.lu_apply(LU, perm, e) for e in np.eye(n)])
        assert np.array_equal(X, cols)
        # A X = I to the round-off of a solve: ε κ(A) (κ ≤ ~1e3 for these)
        np.testing.assert_allclose(A @ X, np.eye(n), rtol=0, atol=1e-16 * n * np.linalg.cond(A) * 10)
    S = np.ones((3, 3))
    X = np.zeros((3, 3))
    sl.lu_inverse_into(S, X)
    assert np.all(np.isnan(X))


def test_extrapolate_is_exact_on_a_quartic():
    vals = np.array([0.0, 0.1, 0.25, 0.3, 0.42, 0.5, 0.61])
    f = np.column_stack([1 + 2 * vals - vals**2 + 3 * vals**3 - 5 * vals**4, vals**4])
    qs = f.copy()
    qs[5:] = 0.0
    assert not sk._extrapolate(vals, qs, 4)                 # fewer than five before
    assert sk._extrapolate(vals, qs, 5)
    np.testing.assert_allclose(qs[5], f[5], rtol=0, atol=1e-13)   # exact but for rounding
    dup = vals.copy()
    dup[2] = dup[1]
    before = qs[6].copy()
    assert not sk._extrapolate(dup, qs, 6) and np.array_equal(qs[6], before)
