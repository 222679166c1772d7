"""Every bundled example's verdict against tests/expected_verdicts.toml (issue 21): one test per
example, ``test_expected_verdict[<name>]``, each the command the README gives it (``natsynth run``,
``analyze`` or ``tune``) run in this process, so a FAIL like wiper stage 2's cannot hide again.
Slow (the whole set is ~25 s on two cores): ``python -m pytest -m slow -k expected_verdict``."""

from __future__ import annotations

import pytest
from verdict_harness import alarming_lines, compare, load_table, report, run_example

TABLE = load_table()


def _param(ex):
    marks = [pytest.mark.xfail(strict=False, reason=ex["known_failure"])] if "known_failure" in ex else []
    return pytest.param(ex, id=ex["name"], marks=marks)


@pytest.mark.slow
@pytest.mark.parametrize("ex", [_param(ex) for ex in TABLE])
def test_expected_verdict(ex, tmp_path):
    outcome = run_example(ex, tmp_path / "out")
    bad = compare(ex, outcome)
    assert not bad, report(ex, outcome, bad)
    if ex["verdict"] == "PASS":   # a PASS reads as one: no line of its output reads as failure
        assert not alarming_lines(outcome.stdout), alarming_lines(outcome.stdout)
