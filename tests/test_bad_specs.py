"""Malformed specs fail with one readable line and exit status 2; a failed run destroys nothing.

Every file in ``tests/bad_specs`` is listed in ``tests/bad_specs/EXPECTED.toml`` with the field its
error must name. Most cases run ``synth.cli.main`` in-process; a handful run the real command in a
subprocess to prove no traceback escapes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

from synth.cli import main

ROOT = Path(__file__).parent.parent
BAD = Path(__file__).parent / "bad_specs"
EXPECTED = tomllib.loads((BAD / "EXPECTED.toml").read_text(encoding="utf-8"))
PREFIX = "natsynth: error: "
SUBPROCESS_CASES = ["syntax_unclosed_list.toml", "empty.toml", "non_utf8.toml",
                    "contradictory_fixed_distance.toml", "from_circular_a.toml"]


def _check(name: str, rc: int, stdout: str, stderr: str, spec: str) -> None:
    want = EXPECTED[name]
    assert rc == 2, f"{name}: exit status {rc}\n{stdout}\n{stderr}"
    assert "Traceback" not in stderr and "Traceback" not in stdout
    lines = stderr.splitlines()
    assert len(lines) == 1, f"{name}: stderr is not one line: {stderr!r}"
    line = lines[0]
    assert line.startswith(PREFIX + spec + ": "), line
    assert name in line
    rest = line[len(PREFIX + spec + ": "):]
    field, _, problem = rest.partition(": ")
    assert field == want["field"], f"{name}: names field {field!r}, expected {want['field']!r}"
    assert problem.strip(), line
    assert want.get("problem", "") in problem, f"{name}: {problem!r} lacks {want['problem']!r}"


def test_corpus_and_manifest_agree():
    files = {p.name for p in BAD.glob("*.toml")} - {"EXPECTED.toml"}
    assert files == set(EXPECTED), "every bad spec needs an EXPECTED.toml entry and vice versa"
    assert len(files) >= 35
    for name, want in EXPECTED.items():
        assert set(want) <= {"field", "problem"} and want["field"], name
        head = (BAD / name).read_bytes()[:400]
        if b"# expect: " in head:  # the header comment, where a file has one, says the same
            assert f"# expect: {want['field']}\n".encode() in head, name


def test_non_utf8_case_really_is_not_utf8():
    with pytest.raises(UnicodeDecodeError):
        (BAD / "non_utf8.toml").read_bytes().decode("utf-8")


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_spec_in_process(name, capsys):
    spec = str(BAD / name)
    rc = main(["synthesize", spec])
    out, err = capsys.readouterr()
    _check(name, rc, out, err, spec)


@pytest.mark.parametrize("name", SUBPROCESS_CASES)
def test_bad_spec_subprocess(name):
    spec = str(BAD / name)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, "-m", "synth.cli", "synthesize", spec], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=120)
    _check(name, p.returncode, p.stdout, p.stderr, spec)


# --- honest failure ---------------------------------------------------------------------------

def _spec_with(tmp_path: Path, extra_solver: str = "", extra_design: str = "") -> Path:
    text = (ROOT / "examples" / "fourbar_path.toml").read_text(encoding="utf-8")
    text = text.replace("[solver]\n", "[solver]\n" + extra_solver, 1)
    text = text.replace("[design]", "[design]\n" + extra_design, 1)
    p = tmp_path / "spec.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_bad_spec_leaves_existing_output_alone(tmp_path, capsys):
    out = tmp_path / "result.json"
    out.write_text('{"previous": true}\n')
    rc = main(["synthesize", str(BAD / "negative_design_length.toml"), "-o", str(out)])
    assert rc == 2
    assert out.read_text() == '{"previous": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]
    assert capsys.readouterr().err.startswith(PREFIX)


def test_not_converged_exits_1_and_keeps_existing_output(tmp_path, capsys):
    spec = _spec_with(tmp_path, extra_solver="max_iter = 1\n")
    out = tmp_path / "result.json"
    out.write_text('{"previous": true}\n')
    rc = main(["synthesize", str(spec), "-o", str(out)])
    stdout, stderr = capsys.readouterr()
    assert rc == 1
    assert "status: NOT SOLVED (stop reason max_iter" in stdout
    assert "objective ΦᵀΦ" in stdout and "L1A" in stdout  # the figures are still printed
    assert stderr == ""
    assert out.read_text() == '{"previous": true}\n'  # a failed run does not replace a result
    failed = json.loads((tmp_path / "result.failed.json").read_text())
    assert failed["solved"] is False and failed["stop_reason"] == "max_iter"
    assert failed["iterations"] == 1


def test_converged_run_replaces_output(tmp_path, capsys):
    spec = _spec_with(tmp_path)
    out = tmp_path / "result.json"
    out.write_text('{"previous": true}\n')
    assert main(["synthesize", str(spec), "-o", str(out)]) == 0
    assert json.loads(out.read_text())["solved"] is True
    assert not (tmp_path / "result.failed.json").exists()
    assert "status: SOLVED (" in capsys.readouterr().out


def test_singular_jacobian_is_reported(tmp_path, capsys):
    # a design variable that appears in no equation: a zero column of J
    spec = _spec_with(tmp_path, extra_design="UNUSED = { value = 1.0 }\n")
    main(["synthesize", str(spec)])
    out = capsys.readouterr().out
    assert "rank deficient: rank of J 26 < 27 unknowns" in out
    assert "not fixed by the equations: UNUSED" in out


def test_method_override_drops_other_methods_options(tmp_path, capsys):
    # the spec's Gauss-Newton options (step_fraction, line_search_points) must not crash lm
    spec = _spec_with(tmp_path)
    assert main(["synthesize", str(spec), "--method", "lm"]) == 0
    assert "(method lm," in capsys.readouterr().out
