"""The nine-point family solved (synth/homotopy/ninepoint_solve.py): the stored generic set, orbit
bookkeeping, and tracking from the stored set to examples/fourbar_path_nine_points.toml (a subset
by default; the whole instance and a monodromy run are slow)."""

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth import load_spec
from natsynth.synth.core.problem import Problem
from natsynth.synth.homotopy import ninepoint as nine
from natsynth.synth.homotopy import ninepoint_model as nm
from natsynth.synth.homotopy import ninepoint_solve as ns

SPEC = Path(__file__).resolve().parents[1] / "examples" / "fourbar_path_nine_points.toml"


def test_invariant_is_constant_on_an_orbit_and_merge_keeps_one_per_orbit():
    y, _ = nine.start_pair(np.random.default_rng(1))
    z, _ = nine.start_pair(np.random.default_rng(2))
    orb = nine.orbit(y[None])[0]
    inv = ns.invariant(orb)
    assert np.abs(inv - inv[0]).max() <= 1e-12 * np.abs(inv).max()
    known = ns.merge_orbits(np.zeros((0, 8), complex), orb)
    assert len(known) == 1
    both = ns.merge_orbits(known, np.concatenate([nine.orbit(z[None])[0], orb, [[np.nan] * 8]]))
    assert len(both) == 2


def test_generic_set_round_trip_and_refusals(tmp_path):
    y, p = nine.start_pair(np.random.default_rng(3))
    g = ns.Generic(p, y[None], {"loops": 3.0}, [1])
    g.save(tmp_path / "s.npz")
    h = ns.Generic.load(tmp_path / "s.npz")
    np.testing.assert_array_equal(h.x, g.x)
    np.testing.assert_array_equal(h.p, g.p)
    assert h.stats == {"loops": 3.0} and h.history == [1] and h.count == 6
    bad = dict(np.load(tmp_path / "s.npz"))
    bad["family"] = np.array("fourbar-path5-fixed-pivots-v1")
    np.savez(tmp_path / "bad.npz", **bad)
    with pytest.raises(ValueError, match="bad.npz: family: expected"):
        ns.Generic.load(tmp_path / "bad.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="junk.npz: not a start set"):
        ns.Generic.load(tmp_path / "junk.npz")


@pytest.fixture(scope="module")
def stored():
    return ns.Generic.load()


def test_stored_set_is_the_published_count_of_distinct_nonsingular_solutions(stored):
    # 1442 orbit representatives = 8652 solutions (WMS 1992), each a root at the stored p to
    # rounding (relative to its terms), each orbit distinct (invariants apart), each nonsingular
    assert len(stored.x) == ns.ORBITS and stored.count == nine.GENERIC_COUNT
    assert nine.relative_residual(stored.x, stored.p).max() <= 1e-12
    inv = ns.invariant(stored.x)
    for i in range(0, len(inv), 200):
        d = np.abs(inv[i:i + 200, None] - inv[None]).max(axis=2) / (1 + np.abs(inv).max(axis=1))[None]
        d[np.arange(d.shape[0]), np.arange(i, i + d.shape[0])] = np.inf
        assert d.min() > 1e-6
    fx = nine.F(stored.x, stored.p)[1]
    s = np.linalg.svd(fx, compute_uv=False)
    assert (s[:, -1] / s[:, 0]).min() > 1e-12


@pytest.fixture(scope="module")
def subset(stored):
    # 8 of the stored representatives tracked to the example (a few seconds)
    model = load_spec(SPEC)
    return model, ns.solve(nm.parameters(model), ns.Generic(stored.p, stored.x[:8]))


def test_a_subset_tracked_to_the_example_satisfies_every_equation(subset):
    # the acceptance bound: relative residual ≤ 1e-10 after polishing, family and model rows
    model, inst = subset
    assert inst.tracked_ok + inst.recovered >= 7 and len(inst.x) == 6 * inst.triples
    assert inst.residual.max() <= 1e-10
    pr = Problem.from_model(model)
    P = nm.precision_points(model)
    for y in inst.x:
        x = nm.to_model_x(pr, P, y)
        assert np.abs(pr.residual(x)).max() <= 1e-9 * max(1.0, np.abs(x).max()) ** 2


@pytest.mark.long   # minutes: .ci/run --full, or python -m pytest -m long
@pytest.mark.slow
def test_whole_instance_holds_the_hand_built_fourbar(stored):
    # ~3 min on two cores: every stored path tracked; the spec's own four-bar (an exact solution
    # by construction) must be among the real endpoints
    model = load_spec(SPEC)
    inst = ns.solve(nm.parameters(model), stored)
    assert inst.residual.max() <= 1e-10
    # every stored path accounted for (synth/homotopy/pathcheck.py): this instance reaches the
    # published generic count once the jumped paths are re-tracked and the ill-conditioned one
    # settled by the Cauchy endgame (benchmarks/ninepoint_instance.json)
    assert inst.complete and len(inst.x) == nine.GENERIC_COUNT and inst.lost == 0
    assert "certified complete" in ns.account(inst)[1]
    built = nm.from_model_x(Problem.from_model(model), nm.precision_points(model), _built(model))
    d = np.abs(inst.x - built).max(axis=1)
    assert d.min() <= 1e-8 * (1 + np.abs(built).max())


def _built(model):
    from natsynth.synth.solvers.front import solve

    return solve(Problem.from_model(model), method="gn").x


@pytest.mark.long   # minutes: .ci/run --full, or python -m pytest -m long
@pytest.mark.slow
def test_monodromy_from_another_seed_reaches_the_same_count():
    # ~5 min on two cores: an independent start pair and loops close on 1442 orbits again
    g = ns.monodromy_orbits(seed=1, loops=3)
    assert len(g.x) == ns.ORBITS


def test_one_family_key_for_the_registry_the_store_and_the_outputs(subset):
    from natsynth.synth.homotopy.families.ninepoint import NinePoint

    assert NinePoint.key == nine.FAMILY == "fourbar-path9-free-pivots-wms1992-v1"
    with np.load(ns.DATA) as z:
        assert z["family"].item() == nine.FAMILY
    model, inst = subset
    assert nine.FAMILY in nm.model_report(model, inst, classify=False).note


def test_the_subset_accounts_for_every_path(subset):
    # 8 stored paths: each a distinct regular orbit, a singular end or at infinity, and the
    # verdict line says which; no path unresolved
    _, inst = subset
    lines, verdict = ns.account(inst)
    assert inst.triples + len(inst.singular_ends) + inst.at_infinity == inst.n_paths == 8
    assert verdict.startswith("certified complete") and "= 8 of 8 paths" in verdict
    assert any(line.startswith("  non-degenerate solutions: 48 (8 cognate triples)") for line in lines)


def test_degeneracy_names_the_vanishing_links():
    y, _ = nine.start_pair(np.random.default_rng(3))
    assert nine.degeneracy(y) == []
    z = y.copy()
    z[2:4] = z[0:2]                     # a = x: the crank has no length
    z[4:6] = z[0:2]                     # y = x: one ground pivot
    assert nine.degeneracy(z) == ["zero crank (x = a)", "coincident ground pivots (x = y)"]


def test_the_bertini_fallback_says_why_it_offers_nothing(monkeypatch, stored):
    from natsynth.synth.homotopy import ninepoint_bertini as nb

    monkeypatch.setattr(nb, "available", lambda: False)
    got = nb.fallback(stored, nm.parameters(load_spec(SPEC)), np.arange(2))
    assert isinstance(got, str) and "not installed" in got


@pytest.mark.slow
def test_the_bertini_fallback_tracks_stored_starts_to_the_instance(stored):
    # Bertini 2's own parameter homotopy (adaptive precision, ~5 s a path here): regular endpoints
    # that satisfy the family's equations to the acceptance bound, 1e-10 relative
    from natsynth.synth.homotopy import ninepoint_bertini as nb
    from natsynth.synth.homotopy.engine import available

    if not available():
        pytest.skip("Bertini 2 not installed")
    p = nm.parameters(load_spec(SPEC))
    x, ok, note = nb.fallback(stored, p, np.array([0, 1]))
    assert ok.all() and "2 regular endpoints" in note
    assert nine.relative_residual(x, p).max() <= 1e-10


def test_model_report_groups_triples_and_polishes_the_real_ones(subset):
    # classification itself (seconds per design) is left to the slow run
    model, inst = subset
    rep = nm.model_report(model, inst, classify=False)
    assert rep.finite == len(inst.x) == 6 * inst.triples
    triples = {}
    for s in rep.solutions:
        triples.setdefault(s.flags["triple"], []).append((s.flags["cognate"], s.flags["swapped"]))
    assert all(sorted(v) == sorted((c, w) for c in range(3) for w in (False, True)) for v in triples.values())
    assert all(s.polished for s in rep.real)
    # a real orbit is real throughout (the maps send real designs to real designs)
    real_triples = {s.flags["triple"] for s in rep.real}
    assert len(rep.real) == 6 * len(real_triples)


@pytest.mark.long   # minutes: .ci/run --full, or python -m pytest -m long
@pytest.mark.slow
def test_explore_end_to_end(tmp_path):
    # the whole command (minutes to half an hour on two shared cores, benchmarks/ninepoint_explore.json:
    # tracking, then seconds of circuit traces per real solution on 2 Dask workers): the list,
    # the known four-bar among the real rows, atlas.png drawn
    import csv
    import json

    from natsynth import cli

    out = tmp_path / "nine"
    assert cli.main(["explore", str(SPEC), "--method", "homotopy", "--workers", "2", "--out", str(out)]) == 0
    summary = json.loads((out / "homotopy.json").read_text())
    # this instance: all 1442 orbits once every path is settled (benchmarks/ninepoint_instance.json)
    assert summary["complete"] is True and summary["completeness"].startswith("certified complete")
    assert summary["finite"] == nine.GENERIC_COUNT and summary["real"] > 0
    assert (out / "atlas.png").stat().st_size > 10_000
    rows = [r for r in csv.DictReader(line for line in (out / "solutions.csv").open() if not line.startswith("#"))]
    assert any(abs(float(r["L12"]) - 3.5) < 1e-8 and abs(float(r["xB"]) - 4.0) < 1e-8 for r in rows)
