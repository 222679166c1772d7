"""Problem families on the vectorised tracker: the five-point path family's system against path5's
polynomials and finite differences, its recognition by roles, its stored start set, and Example 1
solved from that set against the stored Bertini reference (benchmarks/homotopy_example1_*)."""

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.core.problem import Problem
from natsynth.synth.homotopy import path5, startstore
from natsynth.synth.homotopy.certified import _same, family_endpoints, solve_family
from natsynth.synth.homotopy.families import FAMILIES, family_of
from natsynth.synth.homotopy.tracker import dedupe, relative_residual
from natsynth.synth.synthesis import load_spec

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE1 = ROOT / "examples/fourbar_path.toml"
FAM = FAMILIES["fourbar-path5-fixed-pivots-v1"]


def test_family_system_is_path5s_polynomials_with_exact_derivatives():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((3, 12)) + 1j * rng.standard_normal((3, 12))
    p = rng.standard_normal((3, 14)) + 1j * rng.standard_normal((3, 14))
    f, fx, fp = FAM.F(x, p)
    for i in range(3):
        d = path5.PathData(p[i, 0:2], p[i, 2:4], p[i, 4:].reshape(5, 2))
        ref = np.array([q.evaluate(x[i]) for q in _complex_equations(d)])
        assert np.abs(f[i] - ref).max() < 1e-12
    e = 1e-6   # central differences of a quadratic: exact up to rounding (~1e-10 here)
    for j in range(12):
        dx = np.zeros(12)
        dx[j] = e
        assert np.abs((FAM.F(x + dx, p)[0] - FAM.F(x - dx, p)[0]) / (2 * e) - fx[:, :, j]).max() < 1e-8
    for j in range(14):
        dp = np.zeros(14)
        dp[j] = e
        assert np.abs((FAM.F(x, p + dp)[0] - FAM.F(x, p - dp)[0]) / (2 * e) - fp[:, :, j]).max() < 1e-8


def _complex_equations(d):
    """path5.equations with complex data (it casts to float): the same rows, written out."""
    from natsynth.synth.homotopy.polynomial import Poly

    u, v = [Poly.var(0), Poly.var(1)], [Poly.var(2), Poly.var(3)]
    out = []
    for j in range(1, 5):
        c, s = Poly.var(4 + 2 * (j - 1)), Poly.var(5 + 2 * (j - 1))
        for w, G in ((u, d.A), (v, d.B)):
            dj, d1 = d.P[j] - G, d.P[0] - G
            rw = [c * w[0] - s * w[1], s * w[0] + c * w[1]]
            out.append(rw[0] * dj[0] + rw[1] * dj[1] - w[0] * d1[0] - w[1] * d1[1] + 0.5 * (dj @ dj - d1 @ d1))
        out.append(c * c + s * s - 1.0)
    return out


def test_example1_is_recognised_by_roles_and_maps_to_the_model():
    from natsynth.synth.homotopy.burmester import burmester_model
    from natsynth.synth.solvers.front import solve

    model = load_spec(EXAMPLE1)
    assert family_of(model) is FAM and family_of(burmester_model()) is None
    # the roles decide, not the names: the crank's pivot renamed is the same family
    text = EXAMPLE1.read_text().replace('"A"', '"G1"').replace("points.A]", "points.G1]")
    spec = ROOT / "tests" / "_tmp_renamed_fourbar.toml"
    try:
        spec.write_text(text)
        assert family_of(load_spec(spec)) is FAM
    finally:
        spec.unlink(missing_ok=True)
    pr = Problem.from_model(model)
    x = solve(pr, method="gn").x
    y = path5.from_model_x(pr, path5.data_of(model), x)
    assert np.abs(FAM.F(y[None], FAM.parameters(model)[None])[0]).max() < 1e-9
    assert np.abs(FAM.to_model_x(pr, y) - x).max() < 1e-9 * np.abs(x).max()


def test_the_bundled_start_set_is_a_fibre_of_the_family():
    s, source = startstore.get(FAM, compute_missing=False)
    assert source == "package" and startstore.check(FAM, s) is None
    assert len(s.x) == 36 and len(dedupe(s.x, 1e-6)) == 36
    assert relative_residual(FAM.F, s.x, s.p).max() < 1e-12


def test_start_store_writes_atomically_and_refuses_another_familys_file(tmp_path, monkeypatch):
    monkeypatch.setenv("NATSYNTH_CACHE", str(tmp_path))
    s, _ = startstore.get(FAM, compute_missing=False)
    path = startstore.cache_dir() / "x.npz"
    s.save(path)
    assert [p.name for p in path.parent.iterdir()] == ["x.npz"]   # no temporary file left
    back = startstore.FamilyStart.load(path)
    assert np.array_equal(back.x, s.x) and back.key == FAM.key
    back.key = "another-family"
    assert "not" in startstore.check(FAM, back)
    back.key, back.x = FAM.key, back.x + 1e-3
    assert "no solution" in startstore.check(FAM, back)


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_example1_from_the_stored_set_is_todays_bertini_set():
    """36 finite, the same points as the stored Bertini monodromy set (a different formulation,
    tracker and start set: an independent computation), and the same on two γ (the note)."""
    from natsynth.synth.homotopy.parameter import parametric_system
    from natsynth.synth.solvers.front import solve

    model = load_spec(EXAMPLE1)
    pr = Problem.from_model(model)
    run = solve_family(FAM, FAM.parameters(model), gamma_seed=0)
    assert len(run.y) == 36 and run.failed == 0 and "the same 36" in run.note
    ps = parametric_system(pr, solve(pr, method="gn").x, seed=5)
    end = family_endpoints(FAM, pr, ps, run)
    U = np.load(ROOT / "benchmarks/homotopy_example1_solutions.npy")
    assert _same(end.x, U, 1e-7) == (0, 0)   # relative; U's own accuracy is ~1e-10 (its test)


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_a_new_instance_from_the_stored_set_solves_the_new_equations():
    import warnings

    rng = np.random.default_rng(7)
    p = FAM.random_instance(rng).astype(complex)
    with warnings.catch_warnings():   # no numpy overflow / invalid-value noise on stderr (issue 26)
        warnings.simplefilter("error")
        run = solve_family(FAM, p, gamma_seed=3, fallback=False)
    assert run.failed == 0 and len(run.y) == 36 and "the same" in run.note
    assert relative_residual(FAM.F, run.y, p).max() < 1e-12


@pytest.mark.long   # minutes: .ci/run --full, or python -m pytest -m long
@pytest.mark.slow   # Bertini's 256-path ab-initio run of the reduced system: 211 s at load 8
def test_a_new_instance_agrees_with_bertini_ab_initio():
    pytest.importorskip("bertini")
    rng = np.random.default_rng(8)
    p = FAM.random_instance(rng)
    run = solve_family(FAM, p.astype(complex), gamma_seed=4, fallback=False)
    ref = FAM.bertini_solutions(p.astype(complex), seed=1)
    assert _same(run.y, dedupe(ref, 1e-6), 1e-6) == (0, 0)


@pytest.mark.long   # minutes: .ci/run --full, or python -m pytest -m long
@pytest.mark.slow   # Bertini's 256-path ab-initio run of the reduced system
def test_paths_lost_on_both_routes_are_recovered_by_the_bertini_fallback(monkeypatch):
    pytest.importorskip("bertini")
    from dataclasses import replace

    import natsynth.synth.homotopy.certified as certified

    real_track = certified.track_parameter
    model = load_spec(EXAMPLE1)
    gone_points = solve_family(FAM, FAM.parameters(model)).y[:2]   # two endpoints both routes lose

    def losing(*a, **kw):
        r = real_track(*a, **kw)
        gone = np.array([np.abs(gone_points - y).max(axis=1).min() < 1e-6 * np.abs(y).max()
                         if np.all(np.isfinite(y)) else False for y in r.x])
        x = r.x.copy()
        x[gone] = np.nan
        return replace(r, x=x, ok=r.ok & ~gone, singular=r.singular & ~gone, failed=r.failed | gone)
    monkeypatch.setattr(certified, "track_parameter", losing)
    run = solve_family(FAM, FAM.parameters(model), gamma_seed=0)
    assert run.from_bertini == 2 and run.failed == 0 and len(run.y) == 36
    assert "Bertini 2 fallback for the lost paths added" in run.note


@pytest.mark.slow   # a monodromy run: ~1 min here
def test_a_family_without_a_bundled_set_computes_and_caches_it(tmp_path, monkeypatch):
    monkeypatch.setattr(startstore, "DATA", tmp_path / "no_package_data")
    monkeypatch.setenv("NATSYNTH_CACHE", str(tmp_path / "cache"))
    s, source = startstore.get(FAM)
    assert source == "computed" and len(s.x) == 36 and startstore.check(FAM, s) is None
    assert (startstore.cache_dir() / FAM.start_file).is_file()
    again, source = startstore.get(FAM)
    assert source == "cache" and np.array_equal(again.x, s.x)
    (startstore.cache_dir() / FAM.start_file).write_bytes(b"damaged")
    assert startstore.get(FAM, compute_missing=False) == (None, "missing")
