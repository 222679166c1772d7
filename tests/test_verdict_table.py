"""The README's table of expected verdicts is the one benchmarks/verdict_table.py generates from
tests/expected_verdicts.toml (fast: no example is run), and the table itself is well-formed."""

from __future__ import annotations

import subprocess
import sys

from verdict_harness import ROOT, load_table


def test_readme_verdict_table_is_current():
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "verdict_table.py"), "--check"],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr


def test_check_fails_on_a_stale_table(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("x\n<!-- table:verdicts -->\nstale\n<!-- /table -->\n")
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "verdict_table.py"), "--check",
                        "--readme", str(readme)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 1 and "differs" in p.stderr


def test_every_bundled_example_has_an_expected_verdict():
    listed = {ex["file"] for ex in load_table()}
    bundled = {str(f.relative_to(ROOT)) for f in (ROOT / "examples").rglob("*.toml")}
    assert listed == bundled, (sorted(bundled - listed), sorted(listed - bundled))
