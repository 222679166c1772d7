"""A PASS reads as one (issue 22 item 4): what a least-squares compromise or a refinement stage
prints says what it is, never that the design failed. The whole-run check over every bundled
example is tests/test_expected_verdicts.py (slow; verdict_harness.ALARM)."""

from __future__ import annotations

from pathlib import Path

from natsynth.synth.spec.load import solver_options
from natsynth.synth.synthesis import load_spec, synthesize
from verdict_harness import ALARM, alarming_lines

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _solve(name: str):
    m = load_spec(EXAMPLES / name)
    return synthesize(m, **solver_options(m))


def test_a_guard_past_its_bound_is_not_an_assembly_failure():
    # five_link_motion's compromise leaves its one-sided assembly-mode guard 2.4e-8 past -3e-5;
    # it printed "the design does not assemble exactly" in a run that PASSes in MuJoCo
    r = _solve("five_link_motion.toml")
    assert r.outcome == "least_squares_minimum"
    guard = [w for w in r.warnings if "assembly_guard" in w]
    assert guard and "guard row" in guard[0] and "past its bound" in guard[0]
    assert not any("does not assemble" in w for w in r.warnings)
    assert r.assessment.worst_hard["role"] == "guard"


def test_a_polish_stopped_by_its_cap_does_not_read_as_not_converged():
    r = _solve("five_link_curve.toml")
    assert "polish (anchors x 0.1)" in r.message
    assert "not converged" not in r.message


def test_the_alarm_lexicon_catches_what_users_read_as_failure():
    for line in ("  1: toe_travel off by 0.04 — MISSED", "9 of 9 target rows outside their tolerance",
                 "warning: ... the design does not assemble exactly", "RESULT: FAIL", "DIFFER: camber_deg",
                 "polish: not converged in 20 iterations", "natsynth: error: x", "NOT VERIFIED in MuJoCo"):
        assert ALARM.search(line), line
    ok = "worst |camber error| over the travel (solver): 0.1018 deg\nRESULT: PASS\n  [ok  ] mujoco settled"
    assert alarming_lines(ok) == []
