"""tests/expected_verdicts.toml covers every bundled example (the README's table of verdicts is
generated from it by benchmarks.docs and checked by tests/test_docs_numbers.py)."""

from __future__ import annotations

from verdict_harness import ROOT, load_table


def test_every_bundled_example_has_an_expected_verdict():
    listed = {ex["file"] for ex in load_table()}
    bundled = {str(f.relative_to(ROOT)) for f in (ROOT / "examples").rglob("*.toml")}
    assert listed == bundled, (sorted(bundled - listed), sorted(listed - bundled))
