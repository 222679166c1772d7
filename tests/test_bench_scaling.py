"""benchmarks/run.py group_scaling times build and compile as it times the solve: the median of
its repeats' fresh builds, not the first one alone (whose once-per-process costs — the kinds'
traced templates, first calls — a single timing charged to whichever N ran first)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))
from benchmarks import run  # noqa: E402


def test_build_and_compile_are_the_median_of_the_repeats(monkeypatch):
    real = run._scaled_problem
    # scripted (build s, compile s) per call: the first is the slow first-in-process one
    script = iter([(0.9, 0.8), (0.1, 0.3), (0.2, 0.1)])

    def timed(N, poses):
        model, problem, *_ = real(N, poses)
        b, c = next(script)
        return model, problem, b, c, b, c

    monkeypatch.setattr(run, "_scaled_problem", timed)
    monkeypatch.setattr(run, "_kernels_for_scaling", lambda: ["numpy"])
    tab = run.Table()
    run.group_scaling(tab, reps=3, quick=True, sizes=[3])
    row = next(r for r in tab.rows if r.get("N") == 3)
    assert row["build_repeats"] == 3
    assert (row["build_s"], row["compile_s"]) == (0.2, 0.3)  # each column's median of three
    assert (row["build_first_s"], row["compile_first_s"]) == (0.9, 0.8)
    assert row["total_s"] == 0.2 + 0.3 + row["solve_s"]


def test_every_size_is_a_median_of_at_least_three():
    # N = 10,000 was one run: a noisy minute decided the acceptance line alone
    assert [run.scaling_repeats(N, 7) for N in (3, 300, 1000, 10000)] == [7, 7, 3, 3]
    assert [run.scaling_repeats(N, 1) for N in (3, 1000, 10000)] == [1, 1, 1]  # --repeats 1 asks for one
