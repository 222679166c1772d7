"""The nearest defect-free exact design of Example 1 with its pivots free (issue 26, item 5).

Independent references: the family's derivatives against central differences; the found
design's equations in natsynth's own natural-coordinate rows; its classification against the
closed-form four-bar (tests/fourbar_closed_form.py: circle intersections and the input's range,
nothing of natsynth); the generated spec proved by ``natsynth run`` (MuJoCo).
"""

from __future__ import annotations

import functools
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.core.problem import Problem
from natsynth.synth.homotopy import nearest
from natsynth.synth.homotopy import nearest_path5 as fam
from natsynth.synth.synthesis import load_spec

from natsynth.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fourbar_closed_form import classify, configuration  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "examples" / "fourbar_path.toml"
NEAREST = ROOT / "examples" / "fourbar_path_nearest.toml"
PAPER = np.array([0.0, 0.0, 10.0, 0.0])


@functools.cache
def _model():
    return load_spec(SPEC)


@functools.cache
def _start():
    return nearest.start_set(_model())


def _closed_form(design: dict, p: np.ndarray) -> dict:
    m = _model()
    P = {pp: m.entities["3"].initial[pp] for pp in m.precision_points}
    cfgs = [configuration(design, p[0:2], p[2:4], P[pp]) for pp in m.precision_points]
    return classify(cfgs, "A", "1", "2", "B")


def _clean(design: dict, p: np.ndarray) -> bool:
    try:
        return not _closed_form(design, p)["defects"]
    except ValueError:   # a design the closed form cannot assemble at some point: not clean
        return False


def _equations_hold(c: nearest.Candidate) -> float:
    """max |Φ| of the natural-coordinate rows of Example 1 at the candidate's pivots, relative."""
    mp = fam.model_at(_model(), c.p)
    pr = Problem.from_model(mp.with_design(c.design))
    x = np.zeros(pr.nx)
    for n, table in pr.layout.entity_index.items():
        for i, pp in enumerate(mp.precision_points):
            ix = table[i]
            x[ix[ix < pr.nx]] = np.asarray(c.coordinates[pp][n])[ix < pr.nx]
    for n, i in pr.layout.design_index.items():
        if i < pr.nx:
            x[i] = c.design[n]
    return float(np.abs(pr.residual(x)).max()) / max(abs(v) for v in c.design.values()) ** 2


def test_start_set_is_complete_and_solves_the_family():
    st = _start()
    x = st.x0
    assert x.shape == (36, 12)     # the five-point count (36 of path5's 256 multihomogeneous paths in Bertini)
    assert np.abs(st.F(x, np.broadcast_to(st.q0, (36, len(st.q0))))[0]).max() <= 1e-9 * np.abs(x).max()


# ~5 s: a search over a small neighbourhood (instances solved and classified); slow set
@pytest.mark.slow
def test_small_neighbourhood_bisection_moves_toward_the_pivots():
    """Fast: one instance at xA + 0.6 solved completely, its defect-free designs bisected toward
    the paper's pivots (bracket 0.02): nearer, still defect-free by the closed form."""
    S = nearest._Search(_model(), _start(), [0], 0, None)
    p = PAPER + np.array([0.6, 0, 0, 0])
    ys = S.solve_instance(p)
    assert S.res.instances == 1 and len(ys) >= 2
    # the designs whose closed-form classification is clean (the reference picks, not natsynth)
    mp = fam.model_at(_model(), p)
    free = [y for y in ys if _clean(fam.design_of(mp, y)[0], p)]
    assert free
    c = S.check(p, free[0], "shell")
    assert c is not None and c.shift2 == pytest.approx(0.36)
    b = nearest.bisect_to_boundary(S, c, 0.02)
    assert b.shift2 < 0.36 and not b.defects
    assert not _closed_form(b.design, b.p)["defects"]
    assert _equations_hold(b) <= 1e-10


@pytest.mark.long   # minutes: .ci/run --full, or python -m pytest -m long
@pytest.mark.slow
def test_whole_search_finds_a_design_within_half_a_unit_squared():
    """The boundary design (``best``) and the one the command returns (``chosen``, ``margin`` beyond)
    both clean by the closed form; the boundary is the Grashof change point (s + l = p + q, to 1e-4),
    on whose non-Grashof side the trace once called a linkage with limits fully turning (the
    classifier's consistency check, nearest_path5.defects, keeps the search off that side)."""
    r = nearest.nearest_defect_free(_model(), _start(), workers=2)   # the command's defaults
    b, c = r.best, r.chosen
    assert b is not None and c is not None and b.shift2 <= c.shift2 <= 0.5
    for d in (b, c):
        assert _equations_hold(d) <= 1e-10
        cf = _closed_form(d.design, d.p)
        assert not cf["defects"] and len({q["branch"] for q in cf["points"]}) == 1
    s = sorted(_closed_form(b.design, b.p)["links"].values())
    assert -1e-4 < s[0] + s[3] - s[1] - s[2] < 0
    assert r.instances >= 9 and r.classified >= r.instances


@pytest.mark.long   # minutes: .ci/run --full, or python -m pytest -m long
@pytest.mark.slow
def test_the_best_design_is_stable_under_a_1e9_start_perturbation():
    """The same best (boundary) and chosen (margin) designs, to 1e-8, from pivots moved by 1e-9:
    every γ is seeded, and no bisection decision falls within 1e-9 of the boundary."""
    kw = dict(radius=0.6, shells=1, rays=2, workers=2)
    ra = nearest.nearest_defect_free(_model(), _start(), **kw)
    moved = fam.model_at(_model(), PAPER + 1e-9 * np.array([1.0, -1.0, 1.0, 1.0]))
    rb = nearest.nearest_defect_free(moved, _start(), **kw)
    for a, b in ((ra.best, rb.best), (ra.chosen, rb.chosen)):
        assert a is not None and b is not None and a.stage == b.stage
        np.testing.assert_allclose(b.p, a.p, atol=1e-8)
        for n, v in a.design.items():
            assert b.design[n] == pytest.approx(v, rel=1e-8, abs=1e-8)


# a whole natsynth run (MuJoCo); the verdict table runs it again; slow set
@pytest.mark.slow
def test_generated_example_is_near_and_proved_by_run(tmp_path, capsys):
    """examples/fourbar_path_nearest.toml (written by the command): Σ shift² ≤ 0.5 from the
    paper's pivots, clean by the closed form, and natsynth run passes (P1..P5 in order, one branch)."""
    doc = tomllib.loads(NEAREST.read_text())
    p = np.array(doc["points"]["A"]["fixed"] + doc["points"]["B"]["fixed"], float)
    assert float(((p - PAPER) ** 2).sum()) <= 0.5
    assert "Generated by `natsynth explore" in NEAREST.read_text()
    design = {n: (v["value"] if isinstance(v, dict) else v) for n, v in doc["design"].items()}
    cf = _closed_form(design, p)
    assert not cf["defects"] and len({q["branch"] for q in cf["points"]}) == 1
    assert main(["run", str(NEAREST), "--out", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "RESULT: PASS" in out and "P1 → P2 → P3 → P4 → P5" in out


@pytest.mark.parametrize("argv, words", [
    (["--vary", "xA,zA"], "--vary xA,zA"),
    (["--radius", "0"], "--radius 0"),
    (["--shells", "0"], "--shells 0"),
])
def test_bad_options_are_one_line_exit_2(tmp_path, capsys, argv, words):
    code = main(["explore", str(SPEC), "--nearest-defect-free", *argv, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and words in err and "Traceback" not in err


def test_a_guarded_spec_is_refused_naming_the_row(tmp_path, capsys):
    spec = ROOT / "examples" / "fourbar_path_free_pivots.toml"
    code = main(["explore", str(spec), "--nearest-defect-free", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "branch_guard" in err and len(err.strip().splitlines()) == 1
