"""The compiled Gauss-Newton kernel (synth/solvers/compiled.py, issue 28) against the numpy path.

The kernel's claim is that it is the numpy iteration, compiled: the same iterates, hence the same
designs, iteration counts, stop reasons and verdicts. Measured on every GN example here the
iterates are bit-equal (the kernel adds in the numpy code's order and calls the BLAS/LAPACK
routines numpy calls); the designs are held to 1e-12 relative to the design's own size (a design
value at 0 has no relative error of its own), which leaves room for a libm cos/sin ulp on
another machine and nothing more. Skipped when numba is absent; the kernels are loaded once per
session (numba's cache: seconds only the first time ever on a machine).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth import load_spec, synthesize
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers import compiled
from natsynth.synth.solvers.gauss_newton import gauss_newton
from natsynth.synth.solvers.scaling import _scaled_problem

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SPECS = sorted(EXAMPLES.glob("*.toml")) + sorted((EXAMPLES / "textbook").glob("*.toml"))
#: whole-run motion-strategy examples (seconds each; their solves are not fused: numpy both ways)
SLOW = {"five_link_curve.toml", "five_link_motion.toml", "rssr_function_ls5.toml",
        "fourbar_function_ls6.toml"}
#: the examples the issue's acceptance names: these must run compiled
HEADLINE = {"fourbar_path.toml", "wiper_linkage1.toml", "wiper_linkage2.toml", "five_link.toml"}


@pytest.fixture(scope="session")
def kernel():
    pytest.importorskip("numba")
    if not compiled.ready(wait=True):
        pytest.fail(f"numba is importable but the kernel did not load: {compiled._state['error']}")
    return compiled._state["module"]


def _solve(spec: Path, choice: str, monkeypatch):
    monkeypatch.setenv("NATSYNTH_KERNEL", choice)
    return synthesize(load_spec(spec))


#: A least-squares minimum is where the stationarity test stopped (predicted reduction ≤ ftol ·
#: ΦᵀΦ), not a root: with the compiled sweep in the motion strategy (its own LU, last digits apart
#: from LAPACK's) the stages' path moves by rounding and the stop moves along the minimum's flat
#: valley. Measured 1.8e-9 of the design and 7e-9 of ΦᵀΦ (five_link_curve, five_link_motion;
#: cond(J) 3e3); an exact solve agrees to 1e-12.
LSQ_REL = 1e-7


def _same_design(a: dict[str, float], b: dict[str, float], rel: float = 1e-12) -> None:
    assert a.keys() == b.keys()
    scale = max([abs(v) for v in a.values()] + [1e-300])
    for k in a:
        assert abs(a[k] - b[k]) <= rel * max(abs(a[k]), scale), (k, a[k], b[k])


@pytest.mark.parametrize("spec", [pytest.param(s, id=s.name, marks=[pytest.mark.slow] if s.name in SLOW else [])
                                  for s in SPECS])
def test_kernel_equals_numpy_on_every_example(spec, kernel, monkeypatch):
    a = _solve(spec, "numpy", monkeypatch)
    b = _solve(spec, "compiled", monkeypatch)
    assert a.kernel == "numpy"
    if spec.name in HEADLINE:
        assert b.kernel == "compiled"
    lsq = a.outcome == "least_squares_minimum"
    _same_design(a.design, b.design, LSQ_REL if lsq else 1e-12)
    assert (a.outcome, a.solved, a.accepted, a.warnings) == (b.outcome, b.solved, b.accepted, b.warnings)
    if lsq:  # the verdict and the minimum, not the path to it (LSQ_REL)
        assert a.stop_reason == b.stop_reason
        assert b.objective_final == pytest.approx(a.objective_final, rel=LSQ_REL)
        return
    assert (a.iterations, a.status, a.stop_reason, a.message) == (b.iterations, b.status, b.stop_reason, b.message)
    assert len(a.history) == len(b.history)
    # ΦᵀΦ along the way: at round-off (1e-17 .. 1e-30) a last-ulp change of x is all there is,
    # so the absolute floor is the rounding of the largest ΦᵀΦ summed
    np.testing.assert_allclose(b.cost_history, a.cost_history, rtol=1e-9, atol=1e-15 * max(a.cost_history))
    assert a.assessment.to_dict()["hard_ok"] == b.assessment.to_dict()["hard_ok"]


def _scaled(name: str) -> Problem:
    model = load_spec(EXAMPLES / name)
    p = Problem.from_model(model)
    return _scaled_problem(model, p)[1] or p


@pytest.mark.parametrize("name", sorted(HEADLINE))
def test_compiled_residual_and_jacobian_equal_numpy(name, kernel):
    p = _scaled(name)
    K = compiled.arrays(p.kernel)
    rng = np.random.default_rng(7)
    for _ in range(3):
        x = p.x0 + 0.05 * rng.standard_normal(p.nx)
        z = p.z(x)
        np.testing.assert_allclose(kernel.residual(z, K), p.residual(x), rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(kernel.jacobian(z, K, p.nx), p.jacobian_dense(x), rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(compiled.dense_jacobian(p, x), p.jacobian_dense(x), rtol=1e-14, atol=1e-15)
        if p.kernel.polynomial:  # the line search's expansion in t against the evaluated points
            dx, ts = 0.1 * rng.standard_normal(p.nx), np.arange(1, 11) / 10.0
            np.testing.assert_allclose(kernel.along(z, dx, K, ts), p.residuals(x + ts[:, None] * dx),
                                       rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("name", sorted(HEADLINE))
def test_every_iterate_equals_numpy(name, kernel):
    """The iteration alone, iterate by iterate: 1e-12 of the iterate's size (measured here:
    bit-equal, the same BLAS/LAPACK routines as numpy; the room is for libm's cos/sin elsewhere)."""
    from natsynth.synth.spec.load import solver_options

    p = _scaled(name)
    opts = {k: v for k, v in solver_options(load_spec(EXAMPLES / name)).items() if k != "method"}
    a, b = gauss_newton(p, p.x0, kernel="numpy", **opts), gauss_newton(p, p.x0, kernel="compiled", **opts)
    assert (b.kernel, b.iterations, b.stop_reason) == ("compiled", a.iterations, a.stop_reason)
    assert len(a.trace.x) == len(b.trace.x) == a.iterations + 1
    for xa, xb in zip(a.trace.x, b.trace.x):
        assert np.max(np.abs(xa - xb)) <= 1e-12 * np.max(np.abs(xa))


def test_every_stop_reason_words_as_newton(kernel):
    """max_iter, stationary (a least-squares minimum), small_step and line-search failure: the
    compiled loop stops where newton() does, with its message."""
    p = _scaled("fourbar_path.toml")
    cases = [dict(max_iter=3), dict(max_iter=40, ftol=2.0), dict(cost_tol=0.0, ftol=0.0),
             dict(cost_tol=0.0, ftol=0.0, xtol=0.0, max_iter=60), dict(step_fraction=0, line_search_points=1)]
    seen = set()
    for kw in cases:
        a, b = gauss_newton(p, p.x0, kernel="numpy", **kw), gauss_newton(p, p.x0, kernel="compiled", **kw)
        assert b.kernel == "compiled"
        assert (a.stop_reason, a.iterations, a.message) == (b.stop_reason, b.iterations, b.message), kw
        np.testing.assert_array_equal(a.x, b.x)
        seen.add(a.stop_reason)
    assert {"max_iter", "stationary", "small_step", "line_search_failed"} <= seen, seen


def test_a_problem_with_an_unfused_kind_falls_back(kernel, monkeypatch):
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    rssr = load_spec(EXAMPLES / "rssr_function.toml")  # a kind the fused kernel does not trace
    assert Problem.from_model(rssr)._rest and not compiled.eligible(Problem.from_model(rssr))
    assert synthesize(rssr).kernel == "numpy"
    unfused = Problem.from_model(load_spec(EXAMPLES / "fourbar_path.toml"), fuse=False)
    assert not compiled.eligible(unfused)
    assert gauss_newton(unfused, unfused.x0).kernel == "numpy"


def test_the_environment_switch_and_the_per_call_override(kernel, monkeypatch):
    p = _scaled("wiper_linkage1.toml")
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    assert gauss_newton(p, p.x0).kernel == "numpy"
    assert gauss_newton(p, p.x0, kernel="compiled").kernel == "compiled"
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    assert gauss_newton(p, p.x0).kernel == "compiled"
    assert gauss_newton(p, p.x0, kernel="numpy").kernel == "numpy"
    monkeypatch.setenv("NATSYNTH_KERNEL", "fast")
    with pytest.raises(ValueError, match="NATSYNTH_KERNEL"):
        gauss_newton(p, p.x0)


def _fresh(monkeypatch) -> None:
    monkeypatch.setattr(compiled, "_state", {"thread": None, "module": None, "error": None, "auto": None})


def test_unset_is_numpy_and_starts_no_load(kernel, monkeypatch):
    monkeypatch.delenv("NATSYNTH_KERNEL", raising=False)
    _fresh(monkeypatch)
    monkeypatch.setattr(compiled, "build_in_background", lambda: pytest.fail("a build was started"))
    p = _scaled("wiper_linkage1.toml")
    assert gauss_newton(p, p.x0).kernel == "numpy"
    assert compiled._state["thread"] is None


@pytest.mark.parametrize("is_warm", [True, False])
def test_auto_is_decided_once_per_process(kernel, monkeypatch, is_warm):
    """auto: the first eligible solve decides for the whole process — the kernel when its cache
    is warm (loaded then), else numpy and one background build, and numpy even once it is warm."""
    monkeypatch.setenv("NATSYNTH_KERNEL", "auto")
    _fresh(monkeypatch)
    builds = []
    monkeypatch.setattr(compiled, "build_in_background", lambda: builds.append(1) or True)
    monkeypatch.setattr(compiled, "warm", lambda: is_warm)
    p = _scaled("wiper_linkage1.toml")
    rssr = Problem.from_model(load_spec(EXAMPLES / "rssr_function.toml"))
    assert gauss_newton(rssr, rssr.x0).kernel == "numpy" and compiled._state["auto"] is None  # not eligible
    first = gauss_newton(p, p.x0).kernel
    assert first == ("compiled" if is_warm else "numpy")
    assert builds == ([] if is_warm else [1])
    monkeypatch.setattr(compiled, "warm", lambda: not is_warm)  # a build finished meanwhile
    assert [gauss_newton(p, p.x0).kernel for _ in range(2)] == [first] * 2
    assert builds == ([] if is_warm else [1])


def test_the_warm_marker_follows_the_source(kernel, monkeypatch, tmp_path, capsys):
    """build_kernel marks the cache warm for these sources (every compiled module: the GN loop's,
    the block-arrow and sweep kernels'), numba and Python; a changed source of any is cold again
    (numba would compile it again: not in a user's foreground)."""
    from natsynth import build_kernel

    src, other = tmp_path / "_kernels.py", tmp_path / "_block_kernels.py"
    src.write_text("x = 1\n")
    other.write_text("y = 1\n")
    monkeypatch.setattr(compiled, "_SOURCES", (str(src), str(other)))
    (tmp_path / "file").write_text("")  # a directory that cannot be made: the next one is used
    monkeypatch.setattr(compiled, "_marker_dirs", lambda: [str(tmp_path / "file" / "d"), str(tmp_path / "cache")])
    assert not compiled.warm()
    lock = tmp_path / "build.lock"
    lock.write_text("1")
    assert build_kernel.main(["--quiet", "--lock", str(lock)]) == 0
    assert capsys.readouterr().out == "" and not lock.exists()
    assert compiled.warm()
    src.write_text("x = 22\n")
    assert not compiled.warm()
    assert build_kernel.main(["--quiet"]) == 0 and compiled.warm()
    other.write_text("y = 22\n")
    assert not compiled.warm()


def test_one_background_build_at_a_time(monkeypatch, tmp_path):
    import subprocess

    started = []
    monkeypatch.setattr(compiled, "_marker_dirs", lambda: [str(tmp_path)])
    monkeypatch.setattr(subprocess, "Popen", lambda cmd, **kw: started.append((cmd, kw)))
    monkeypatch.setenv("NATSYNTH_BACKGROUND_BUILD", "0")  # the switch (the test session sets it)
    assert not compiled.build_in_background() and not started and not list(tmp_path.iterdir())
    monkeypatch.setenv("NATSYNTH_BACKGROUND_BUILD", "1")
    assert compiled.build_in_background()
    assert not compiled.build_in_background()  # the first one's lock is held
    cmd, kw = started[0]
    assert cmd[1:4] == ["-m", "natsynth.build_kernel", "--quiet"] and Path(cmd[-1]).exists()
    assert kw["start_new_session"] and kw["stdout"] is subprocess.DEVNULL and kw["stderr"] is subprocess.DEVNULL
    Path(cmd[-1]).unlink()  # what build_kernel does when done
    assert compiled.build_in_background() and len(started) == 2


def test_bulk_means_auto_unless_chosen(monkeypatch):
    # setenv first: monkeypatch then restores the variable's state before the test (bulk() sets
    # it through os.environ, and a leaked "auto" would load numba in every later subprocess)
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    monkeypatch.delenv("NATSYNTH_KERNEL")
    compiled.bulk()
    assert compiled.selected() == "auto"
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    compiled.bulk()
    assert compiled.selected() == "numpy"


def _x2_plus_1() -> tuple:
    """:func:`compiled.arrays`' flat arrays of Φ(x) = x·x + 1·1 (forms x and the constant 1)."""
    i, f = (lambda *a: np.array(a, np.int64)), (lambda *a: np.array(a, float))
    return (i(0), f(1.0), i(0), f(0.0, 1.0), i(), i(), np.array([[0, 1], [0, 1]], np.int64), f(1.0, 1.0),
            i(0, 0), 1, i(0, 2), f(1.0, 1.0), i(), i(0, 0), True, i(0), i(0), f(1.0))


def test_a_singular_system_stops_as_numpy_does(kernel):
    """Φ = x² + 1 at x = 0: J = 0, so JᵀJ without the floor is exactly singular — LAPACK's
    info > 0 is the stop numpy's NaN solve (common.dense_solve's LinAlgError) gives."""
    from natsynth.synth.solvers.common import dense_solve

    K = _x2_plus_1()
    z = np.array([0.0])
    assert kernel.residual(z, K)[0] == 1.0 and kernel.jacobian(z, K, 1)[0, 0] == 0.0
    np.testing.assert_array_equal(kernel.jacobian(np.array([3.0]), K, 1), [[6.0]])  # the arrays are x² + 1
    with pytest.raises(np.linalg.LinAlgError):
        dense_solve(np.zeros((1, 1)), np.zeros(1), floor=0.0)
    args = (K, np.zeros(0), np.full(1, -np.inf), np.full(1, np.inf), np.arange(1, 11) / 10.0, True, 1e-24, 5,
            1e-12, 1e-12, 1.0)
    out = kernel.gn_loop(z, *args, 0.0)
    assert (out[3], out[4]) == (1, kernel.SINGULAR)
    assert kernel.gn_loop(z, *args, 1e-12)[4] != kernel.SINGULAR  # the floor makes it solvable, as numpy's


_FALLBACK = """import glob, sys
glob.glob = lambda *a, **k: []  # as on a numpy without its own OpenBLAS: scipy's LP64 routines
from natsynth.synth import load_spec, synthesize
from natsynth.synth.solvers import _kernels
r = synthesize(load_spec(sys.argv[1]), kernel="compiled")
print(r.kernel, r.iterations, r.stop_reason, repr(r.design))
"""


@pytest.mark.slow
def test_the_scipy_blas_fallback_gives_the_same_solve(kernel):
    """Without numpy's scipy-openblas64 the kernel binds scipy's cython_blas / cython_lapack (LP64
    integers from the int64 work array): the same cached code, the same design and iterations
    (a fresh process: the routines are bound when _kernels is imported)."""
    import subprocess
    import sys

    spec = EXAMPLES / "wiper_linkage1.toml"
    out = subprocess.run([sys.executable, "-c", _FALLBACK, str(spec)], capture_output=True, text=True,
                         cwd=EXAMPLES.parent, check=True).stdout.split(maxsplit=3)
    ref = synthesize(load_spec(spec), kernel="numpy")
    assert out[:3] == ["compiled", str(ref.iterations), ref.stop_reason]
    _same_design(ref.design, eval(out[3]))  # noqa: S307 (our own child's repr of a dict of floats)
