"""Malformed specs fail with one readable line and exit status 2; a failed run destroys nothing.

Every file in ``tests/bad_specs`` is listed in ``tests/bad_specs/EXPECTED.toml`` with the field its
error must name. Most cases run ``natsynth.cli_synthesize.main`` in-process; a handful run the real command in a
subprocess to prove no traceback escapes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from natsynth.synth.core.problem import Problem

from natsynth.cli_synthesize import main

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
    assert len(files) >= 190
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
    p = subprocess.run([sys.executable, "-m", "natsynth.cli_synthesize", "synthesize", spec], cwd=ROOT, env=env,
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


# --- special inputs, generated here (not committed): devices, FIFOs, loops, deep and wide `from` ---

def _one_line(rc: int, stdout: str, stderr: str, spec: str, field: str, problem: str) -> None:
    assert rc == 2, f"exit status {rc}\n{stdout}\n{stderr}"
    assert "Traceback" not in stderr + stdout
    lines = stderr.splitlines()
    assert len(lines) == 1, f"stderr is not one line: {stderr[:2000]!r}"
    assert lines[0].startswith(f"{PREFIX}{spec}: {field}: "), lines[0]
    assert problem in lines[0], f"{lines[0]!r} lacks {problem!r}"


def _subprocess(spec: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    # a timeout, so a regression (reading /dev/zero, blocking on a FIFO) fails instead of hanging
    return subprocess.run([sys.executable, "-m", "natsynth.cli_synthesize", "synthesize", spec], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)


def _small_spec(values: dict[str, str]) -> str:
    """Three points at known positions and three rod lengths to find (each exactly 1, √2, 2)."""
    design = "\n".join(f"{k} = {v}" for k, v in values.items())
    return f"""[mechanism]
dim = 2
precision_points = ["1"]
[points.O]
fixed = [0.0, 0.0]
[points.P]
initial = [1.1, 0.1]
[points.Q]
initial = [0.9, 1.1]
[points.R]
initial = [0.1, 2.1]
[design]
{design}
""" + "".join(f"""[[constraint]]
kind = "distance"
points = ["O", "{p}"]
length = "{v}"
[[constraint]]
kind = "position"
point = "{p}"
target = {t}
""" for p, v, t in (("P", "a", "[1.0, 0.0]"), ("Q", "b", "[1.0, 1.0]"), ("R", "c", "[0.0, 2.0]")))


@pytest.mark.parametrize("special", ["dev_zero", "fifo"])
def test_unreadable_special_file_subprocess(tmp_path, special):
    if special == "dev_zero":
        spec = "/dev/zero"
    else:
        spec = str(tmp_path / "spec.toml")
        os.mkfifo(spec)
    p = _subprocess(spec)
    _one_line(p.returncode, p.stdout, p.stderr, spec, "file", "not a regular file")


@pytest.mark.parametrize("special, problem", [
    ("symlink_loop", "cannot open: a symlink loop"), ("directory", "is a directory"), ("missing", "file not found"),
    ("too_big", "more than the 4 MiB accepted"), ("dev_null", "not a regular file")])
def test_unreadable_input_in_process(tmp_path, capsys, special, problem):
    spec = tmp_path / "spec.toml"
    if special == "symlink_loop":
        os.symlink(tmp_path / "other.toml", spec)
        os.symlink(spec, tmp_path / "other.toml")
    elif special == "directory":
        spec.mkdir()
    elif special == "too_big":
        with open(spec, "wb") as fh:  # sparse: 5 MiB of nothing, never read in full
            fh.truncate(5 * 2**20)
    elif special == "dev_null":
        spec = Path("/dev/null")
    rc = main(["synthesize", str(spec)])
    out, err = capsys.readouterr()
    _one_line(rc, out, err, str(spec), "file", problem)


@pytest.mark.parametrize("target, problem", [("fifo", "not a regular file"), ("loop", "cannot open"),
                                             ("dir", "directory")])
def test_from_special_file(tmp_path, capsys, target, problem):
    if target == "fifo":
        os.mkfifo(tmp_path / "fifo")
    elif target == "loop":
        os.symlink(tmp_path / "loop2", tmp_path / "loop")
        os.symlink(tmp_path / "loop", tmp_path / "loop2")
    else:
        (tmp_path / "dir").mkdir()
    spec = tmp_path / "spec.toml"
    spec.write_text(_small_spec({"a": f'{{ from = {{ spec = "{target}", variable = "a" }} }}',
                                 "b": "1.4", "c": "2.1"}))
    rc = main(["synthesize", str(spec)])
    out, err = capsys.readouterr()
    _one_line(rc, out, err, str(spec), "design.a.from", problem)


def test_deep_from_chain_is_refused_in_one_line(tmp_path, capsys):
    n = 40  # deeper than MAX_FROM_DEPTH (a 400-deep chain was a RecursionError traceback)
    for k in range(n):
        a = f'{{ from = "f{k + 1}.toml" }}' if k < n - 1 else "0.9"
        (tmp_path / f"f{k}.toml").write_text(_small_spec({"a": a, "b": "1.4", "c": "2.1"}))
    spec = str(tmp_path / "f0.toml")
    rc = main(["synthesize", spec])
    out, err = capsys.readouterr()
    _one_line(rc, out, err, spec, "design.a.from", "deeper than 32 specs")
    assert "f1.toml → f2.toml" in err  # the chain, compressed into the one line


def test_from_fan_out_is_synthesised_once_per_file(tmp_path, capsys, monkeypatch):
    """12 files, each taking three values from the next: 3^11 syntheses without the memo."""
    import importlib

    solve_module = importlib.import_module("natsynth.synth.synthesis")
    n, calls = 12, []
    real = solve_module.synthesize

    def counting(model, **kw):
        calls.append(model.name)
        assert len(calls) <= 2 * n, "the from graph is synthesised again and again"  # fail fast
        return real(model, **kw)

    monkeypatch.setattr(solve_module, "synthesize", counting)
    for k in range(n):
        ref = f'{{ from = "f{k + 1}.toml" }}'
        vals = {v: ref for v in "abc"} if k < n - 1 else {"a": "0.9", "b": "1.3", "c": "2.2"}
        (tmp_path / f"f{k}.toml").write_text(_small_spec(vals).replace(
            "dim = 2", f'name = "f{k}"\ndim = 2'))
    assert main(["synthesize", str(tmp_path / "f0.toml")]) == 0
    out = capsys.readouterr().out
    assert sorted(calls[:-1]) == sorted(f"f{k}" for k in range(1, n))  # each referenced spec once
    assert calls[-1] == "f0"
    assert "status: SOLVED" in out and "NOT SOLVED" not in out


def test_too_many_precision_points(tmp_path, capsys):
    pps = ", ".join(f'"{i}"' for i in range(100_001))
    spec = tmp_path / "spec.toml"
    spec.write_text(_small_spec({"a": "0.9", "b": "1.4", "c": "2.1"}).replace(
        'precision_points = ["1"]', f"precision_points = [{pps}]"))
    rc = main(["synthesize", str(spec)])
    out, err = capsys.readouterr()
    _one_line(rc, out, err, str(spec), "mechanism.precision_points", "at most 100000")


@pytest.mark.parametrize("name", ["nesting_5000_deep.toml", "int_5000_digits.toml", "mechanism_name_100k.toml",
                                  "from_dev_zero.toml", "solver_line_search_huge.toml"])
def test_new_bad_spec_subprocess(name):
    spec = str(BAD / name)
    p = _subprocess(spec)
    _check(name, p.returncode, p.stdout, p.stderr, spec)


# --- the same checks for a model built in Python ------------------------------------------------

def _api_model():
    from natsynth.synth import Model

    m = Model(2, ["1", "2"], name="api")
    m.point("A", fixed=[0.0, 0.0])
    m.point("B", initial=[1.0, 0.0])
    m.vector("u", fixed=[1.0, 0.0])
    m.design_variable("L", 1.0, lower=0.5, upper=2.0)
    return m


@pytest.mark.parametrize("build, field, problem", [
    (lambda m: m.add("distance", points=["A", "u"], length="L"), "constraint[0].points[1]", "is a vector"),
    (lambda m: m.add("distance", points=["A", "B"], length="L", at=["1", "1"]), "constraint[0].at", "twice"),
    (lambda m: m.add("distance", points=["A", "B"], length="L", label="a\nb"), "constraint[0].label", "control"),
    (lambda m: m.add("unit", vector="B"), "constraint[0].vector", "is a point"),
])
def test_model_api_refuses_at_compile(build, field, problem):
    from natsynth.synth import SpecError

    m = _api_model()
    build(m)
    with pytest.raises(SpecError) as e:
        Problem.from_model(m)
    assert e.value.field == field and problem in e.value.problem
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("build, field, problem", [
    (lambda m: m.design_variable("H", 3.0, lower=0.0, upper=1.0, fixed=True), "design.H.value", "held value"),
    (lambda m: m.point("P\x00", fixed=[0.0, 1.0]), "points.P\x00", "control character"),
    (lambda m: m.point("p" * 201, fixed=[0.0, 1.0]), "points." + "p" * 201, "at most 200"),
])
def test_model_api_refuses_at_once(build, field, problem):
    from natsynth.synth import SpecError

    with pytest.raises(SpecError) as e:
        build(_api_model())
    assert e.value.field == field and problem in e.value.problem
    assert "\x00" not in str(e.value) and len(str(e.value)) < 1000


def test_bad_mechanism_name_and_too_many_precision_points():
    """The spec loader restricts the mechanism name (a Model built in code may carry any string:
    every output escapes it, tests/test_mjcf_injection.py); the precision-point count is bounded
    for both."""
    from natsynth.synth import Model, SpecError
    from natsynth.synth.spec.load import model_from_dict

    with pytest.raises(SpecError, match="control character"):
        model_from_dict({"mechanism": {"name": "four\x07bar", "dim": 2, "precision_points": ["1"]}})
    with pytest.raises(SpecError, match="at most 100000"):
        Model(2, [str(i) for i in range(100_001)])
