"""Verdicts that hung on the last bits of a solved design (issue 21, found by the jitter runs of
tests/test_perturbed_verdicts.py), each pinned here by a fast test of its cause."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.analysis.branches import branch_report
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.spec.load import solver_options
from natsynth.synth.synthesis import load_spec, synthesize

from natsynth.sweeps import EDGE_REL, in_range

EX = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def guidance():
    m = load_spec(EX / "fourbar_guidance.toml")
    r = synthesize(m, **solver_options(m))
    return m, r, Drive.from_meta(m.meta["drive"])


def _nudged(m, design, rel):
    """Every free design variable x (1 + rel): the redundant rows then disagree by ~rel."""
    return {k: v * (1 + rel) if not m.design[k].fixed else v for k, v in design.items()}


@pytest.mark.parametrize("rel", [1e-12, 1e-9, 3e-9])
def test_a_design_whose_redundant_rows_disagree_within_the_solved_tolerance_assembles(guidance, rel):
    # fourbar_guidance has 4 redundant rows: its design variables over-determine the coupler.
    # Consistent to 1e-9 (a design printed to 9 digits, or jittered), the analysis said "start
    # configuration does not assemble" (its tolerance was 1e-12 x size^2) and the run FAILed.
    m, r, drive = guidance
    d = _nudged(m, r.design, rel)
    d[next(k for k in d if not m.design[k].fixed)] *= 1 + rel  # not a pure scaling: inconsistent
    an = Analysis(m, d, r.coordinates["1"], drive)
    out = an.sweep(np.radians(np.linspace(40.0, 90.0, 26)))
    assert out.complete, out.message
    rep = branch_report(m, d, r.coordinates, drive)
    assert sorted(round(lm["drive_deg"], 5) for lm in rep["limit_positions"]) == [-97.90321, 97.90321]
    assert rep["defects"] == []


def test_a_design_inconsistent_beyond_the_solved_tolerance_still_does_not_assemble(guidance):
    m, r, drive = guidance
    d = _nudged(m, r.design, 1e-4)  # far beyond 1e-8 x size
    an = Analysis(m, d, r.coordinates["1"], drive)
    assert an.tol == 1e-12
    out = an.sweep(np.radians(np.linspace(40.0, 90.0, 26)))
    assert not out.complete and "does not assemble" in out.message


def test_an_exact_design_keeps_the_tight_tolerance(guidance):
    m, r, drive = guidance
    assert Analysis(m, r.design, r.coordinates["1"], drive).tol == 1e-12


def test_a_sweep_end_is_an_end_up_to_edge_rel_of_the_range():
    # five_link_curve: an equilibrium jittered 1e-9 m off zero put the -100 mm target 1e-6 mm outside
    # the swept travel, and the target failed as "outside the swept travel"
    assert in_range(-100.0 - 1e-6, -100.0, 100.0) and in_range(0.1 + 1e-10, -0.1, 0.1)
    assert not in_range(-100.0 - 1e-3, -100.0, 100.0)
    # never one station of two: below half the finest spacing (100 000 steps)
    assert EDGE_REL < 0.5 / 100_000
    assert math.isclose(EDGE_REL, 1e-6)


_SLOW = pytest.mark.slow  # the fast suite keeps the one fix without a unit test above (README: < 150 s)


@pytest.mark.parametrize("spec, jitter", [
    pytest.param("fourbar_guidance.toml", "1e-9:1", marks=_SLOW),          # does not assemble
    pytest.param("fourbar_path_free_pivots.toml", "1e-9:1", marks=_SLOW),  # does not assemble
    ("fourbar_path_free_pivots.toml", "1e-9:6"),                           # circuit trace tolerance
    pytest.param("five_link_curve.toml", "1e-9:1", marks=_SLOW)])          # outside the swept travel
def test_the_jittered_runs_that_flipped_pass(tmp_path, spec, jitter):
    # the runs of tests/test_perturbed_verdicts.py that found the three causes above, each ~1 s
    from verdict_harness import run_example

    ex = {"command": "run", "file": f"examples/{spec}", "args": ["--steps", "41"]}
    out = run_example(ex, tmp_path / "out", jitter=jitter)
    assert out.code == 0 and "RESULT: PASS" in out.stdout, out.stdout[-2000:]
