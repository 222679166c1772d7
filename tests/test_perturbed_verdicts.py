"""No verdict hangs on the last bits (issue 21): every bundled example with every start and the
solved design jittered (natsynth.jitter) by 1e-12 relative and by 1e-9, ten seeds each, gives the
table's exit status and verdict phrase, and headline numbers within the table's tolerances of an
unjittered run of the same command line (``perturbed_args``: fewer stations, to keep 21 x 21 runs
affordable; the 20 jittered runs of an example go to two worker processes, one per core of the CI
machine). Slow; the jitter hook itself has a fast test below."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from verdict_harness import ROOT, compare, load_table, numbers, report, run_example

TABLE = load_table()
JITTERS = [(rel, seed) for rel in (1e-12, 1e-9) for seed in range(10)]


def _param(ex):
    why = ex.get("known_failure", ex.get("perturbed_known_failure"))
    marks = [pytest.mark.xfail(strict=False, reason=why)] if why else []
    return pytest.param(ex, id=ex["name"], marks=marks)


@pytest.fixture(scope="module")
def pool():
    """Two workers for the whole module (spawned once: each pays the numpy / MuJoCo imports once)."""
    n = max(1, min(2, os.cpu_count() or 1))
    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn")) as ex:
        yield ex


@pytest.mark.slow
@pytest.mark.parametrize("ex", [_param(ex) for ex in TABLE])
def test_perturbed_verdict(ex, tmp_path, pool):
    phrase = ex.get("perturbed_phrase", ex["phrase"])
    runs = {(rel, seed): pool.submit(run_example, ex, tmp_path / f"j{rel:g}_{seed}", f"{rel}:{seed}", True)
            for rel, seed in JITTERS}
    base = run_example(ex, tmp_path / "base", reduced=True)  # meanwhile, here
    bad = compare(ex, base, phrase=phrase, values=numbers(ex, base))
    assert not bad, "unjittered " + report(ex, base, bad)
    want = numbers(ex, base)
    failures = []
    for (rel, seed), fut in runs.items():
        out = fut.result()
        bad = compare(ex, out, phrase=phrase, values=want)
        if bad:
            failures.append(f"--jitter {rel}:{seed}: " + report(ex, out, bad))
    assert not failures, f"{len(failures)} of {len(JITTERS)} jittered runs differ:\n" + "\n".join(failures)


# -- the hook itself (fast) -----------------------------------------------------------------------

def _model():
    from natsynth.synth.synthesis import load_spec

    return load_spec(str(ROOT / "examples" / "wiper_linkage1.toml"))


def test_jitter_moves_every_start_and_zeros_reproducibly():
    from natsynth.jitter import jitter

    m = _model()
    a, b, c = jitter(m, 1e-9, 3), jitter(m, 1e-9, 3), jitter(m, 1e-9, 4)
    free = [k for k, dv in m.design.items() if not dv.fixed]
    held = [k for k, dv in m.design.items() if dv.fixed]
    assert free
    for k in free:
        x0, x1 = m.design[k].value, a.design[k].value
        assert x1 != x0 and abs(x1 - x0) <= 1e-8 * max(abs(x0), 1.0), (k, x0, x1)
        assert a.design[k].value == b.design[k].value != c.design[k].value  # per seed, reproducibly
    for k in held:
        assert a.design[k].value == m.design[k].value  # a held value is data, not a start
    zeros = 0
    for name, e in m.entities.items():
        for pp, x in e.initial.items():
            x0, x1 = np.asarray(x, float), np.asarray(a.entities[name].initial[pp], float)
            if e.kind == "moving":
                assert np.all(x1 != x0), (name, pp, x0, x1)  # zeros included
                assert np.all(np.abs(x1 - x0) <= 1e-8 * np.maximum(np.abs(x0), 1.0))
                zeros += int(np.sum(x0 == 0.0))
                assert np.array_equal(x1, np.asarray(b.entities[name].initial[pp], float))
            else:
                assert np.array_equal(x1, x0)
    assert zeros, "the example should have an exact zero among its starts, to test that it moves"
    assert m.design[free[0]].value == _model().design[free[0]].value  # the model itself is untouched


def test_jitter_moves_the_solved_design_and_poses():
    from natsynth.jitter import Jitter, jitter_design, jitter_poses

    m = _model()
    design = {k: dv.value for k, dv in m.design.items()}
    design[next(k for k, dv in m.design.items() if not dv.fixed)] = 0.0  # a zero design value moves too
    moving = [n for n, e in m.entities.items() if e.kind == "moving"]
    poses = {pp: {n: [0.0, 1.5] for n in moving} for pp in m.precision_points}
    j1, j2 = Jitter(1e-12, 7), Jitter(1e-12, 7)
    d1, d2 = jitter_design(m, design, j1), jitter_design(m, design, j2)
    assert d1 == d2
    for k, dv in m.design.items():
        assert (d1[k] == design[k]) == bool(dv.fixed), k
    p1 = jitter_poses(m, poses, j1)
    assert p1 == jitter_poses(m, poses, j2)
    for pp in poses:
        for n in moving:
            assert all(u != v for u, v in zip(p1[pp][n], poses[pp][n])), (pp, n)


@pytest.mark.parametrize("text", ["1e-2:1", "0:1", "nan:1", "x:1", "1e-9:y"])
def test_jitter_option_refuses_bad_values(text):
    from natsynth.errors import CLIError
    from natsynth.jitter import parse

    with pytest.raises(CLIError):
        parse(text)
