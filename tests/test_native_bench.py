"""The C twin of the numba Gauss-Newton loop (benchmarks/native/, issue 28 item 1's measurement).

benchmarks/native.py compares numba's ``gn_loop`` with a C translation; the comparison is only
worth its numbers if the two run the same iteration. The slow test builds the extension (Cython
+ gcc, ~10 s) and holds its iterates to numba's on Example 1 — the same iteration count, stop
code and trace, x and every iterate on the way to 1e-12 of its size (tests/test_kernel.py's
rule: room for a libm cos/sin ulp on another machine; measured here: bit-equal) — from the start
natsynth uses, and on the two paths that start does not reach: finite bounds (projected trial
points, no expansion in t) and an iteration limit (the MAX_ITER stop). The fast test checks that
the agreement rule itself fails on a real difference, so the slow one cannot pass by comparing
nothing (and a 1e-9 change of gn.c's step fractions fails it: checked by hand).
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import native


def _result(x, it=5, code=1, nt=6):
    X = np.tile(x, (nt, 1))
    return (x, np.zeros(3), 0.0, it, code, 0.0, X, np.zeros(nt), nt)


def test_agreement_rule_sees_differences():
    x = np.array([0.0, 1.0, -2.5, 3.0])
    assert native.agree(_result(x), _result(x.copy()), 1)["agree"]
    assert native.agree(_result(x), _result(x.copy()), 1)["trace_bit_equal"]
    moved = x.copy()
    moved[2] *= 1 + 1e-10  # 100× the tolerance
    assert not native.agree(_result(x), _result(moved), 1)["agree"]
    assert not native.agree(_result(x), _result(x.copy(), it=6), 1)["agree"]
    assert not native.agree(_result(x), _result(x.copy(), code=3), 1)["agree"]
    path = _result(x.copy())
    path[6][2, 1] += 1e-9  # the same end point by another path
    assert not native.agree(_result(x), path, 1)["agree"]
    ulp = x.copy()
    ulp[3] = np.nextafter(ulp[3], 4.0)  # one ulp: agrees (1e-12), but is not bit-equal
    r = native.agree(_result(x), _result(ulp), 1)
    assert r["agree"] and not r["trace_bit_equal"] and 0 < r["x_rel"] < 1e-15


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    why = native.missing_tools()
    if why:
        pytest.skip(why)
    numba_kernels = pytest.importorskip("natsynth.synth.solvers._kernels")  # numba absent: skip
    b = native.build(tmp_path_factory.mktemp("native"), "native")
    return native.load(b["path"]), numba_kernels


def _variant(args: tuple, how: str) -> tuple:
    a = list(args)
    if how == "bounded":  # finite bounds far from the path: projection, no polynomial line search
        a[3], a[4] = a[0] - 1e3, a[0] + 1e3
    elif how == "max_iter":
        a[8] = 3
    return tuple(a)


@pytest.mark.slow
@pytest.mark.parametrize("how", ["as natsynth runs it", "bounded", "max_iter"])
def test_c_loop_has_numbas_iterates_on_example1(built, how):
    ext, k = built
    args, nq = native.loop_args("fourbar_path.toml")
    args = _variant(args, how)
    a, b = k.gn_loop(*args), ext.gn_loop(*args)
    assert a[3] >= 3 and a[8] >= 4, "the loop must iterate, or the comparison says nothing"
    r = native.agree(a, b, nq)
    assert r["agree"], r
    assert (a[3], a[4], a[8]) == (b[3], b[4], b[8])
    # ΦᵀΦ along the way (agreeing x agree in it; at round-off a last-ulp change of x is all there is)
    np.testing.assert_allclose(b[7][:b[8]], a[7][:a[8]], rtol=1e-9, atol=1e-15 * float(np.max(a[7][:a[8]])))
    if how == "max_iter":
        assert b[4] == k.MAX_ITER and b[3] == 3
    else:
        assert b[4] == k.SOLVED and b[2] <= args[7]
    assert not np.array_equal(b[0], args[0]), "the C loop moved nothing"
