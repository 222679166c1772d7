"""Run a bundled example as the CLI does and compare it with tests/expected_verdicts.toml.

Shared by tests/test_expected_verdicts.py (each example once) and tests/test_perturbed_verdicts.py
(each example under natsynth.jitter). The table is the only place an expected value lives; this
module only runs, reads and compares.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "tests" / "expected_verdicts.toml"
#: the verdict word of the table -> the exit status natsynth gives it (README: exit statuses)
EXIT_OF = {"PASS": 0, "FAIL": 1, "NOT SOLVED": 1}


#: what a user reads as failure: none of it may appear in a PASS run's output (issue 22: a PASS
#: printed "MISSED" x9 and "the design does not assemble exactly" about an intermediate stage)
ALARM = re.compile(r"MISSED|FAIL|NOT (MET|SOLVED|CHECKED|VERIFIED|RUN|SETTLED)|not converged|does not assemble|"
                   r"outside (its|their) tolerance|DIFFER|error:|cannot|not settled|unsettled|WARNING|diverge")


def alarming_lines(stdout: str) -> list[str]:
    """The lines of a run's output that read as failure (see :data:`ALARM`)."""
    return [ln for ln in stdout.splitlines() if ALARM.search(ln)]


def load_table(path: Path = TABLE) -> list[dict[str, Any]]:
    """Every example of the table, each checked for the fields a comparison needs (a typo in the
    table must fail loudly, not compare nothing)."""
    with open(path, "rb") as f:
        examples = tomllib.load(f)["example"]
    names = [ex.get("name") for ex in examples]
    assert len(set(names)) == len(names), f"{path}: duplicate example names"
    for ex in examples:
        missing = {"name", "command", "file", "exit", "verdict", "phrase", "number"} - set(ex)
        assert not missing, f"{path}: example {ex.get('name')}: missing {sorted(missing)}"
        extra = set(ex) - {*FIELDS, *OPTIONAL}
        assert not extra, f"{path}: example {ex['name']}: unknown field(s) {sorted(extra)}"
        assert ex["command"] in ("run", "check", "analyze", "tune", "axle"), f"{ex['name']}: command {ex['command']!r}"
        assert (ROOT / ex["file"]).is_file(), f"{ex['name']}: no file {ex['file']}"
        assert EXIT_OF[ex["verdict"]] == ex["exit"], f"{ex['name']}: verdict {ex['verdict']} is not exit {ex['exit']}"
        assert 1 <= len(ex["number"]) <= 3, f"{ex['name']}: 1-3 headline numbers, not {len(ex['number'])}"
        for n in ex["number"]:
            lack = {"name", "file", "path", "value", "tol", "why"} - set(n)
            assert not lack, f"{ex['name']}: number {n.get('name')}: missing {sorted(lack)}"
            unknown = set(n) - {"name", "file", "path", "value", "tol", "why", "select", "agg", "scale", "unit"}
            assert not unknown, f"{ex['name']}: number {n['name']}: unknown field(s) {sorted(unknown)}"
            assert n.get("agg") in (None, *AGGS), f"{ex['name']}: number {n['name']}: agg {n.get('agg')!r}"
            assert n["tol"] >= 0 and n["why"].strip(), f"{ex['name']}: number {n['name']}: a tol needs its why"
    return examples


FIELDS = ("name", "command", "file", "exit", "verdict", "phrase", "number")
OPTIONAL = ("args", "perturbed_args", "perturbed_phrase", "known_failure", "perturbed_known_failure")
AGGS = ("max", "min", "max_abs", "failed")


@dataclass
class Outcome:
    """What one run gave: its exit status, its stdout and the folder holding its files."""

    code: int
    stdout: str
    out: Path


def argv_of(ex: dict[str, Any], out: Path, jitter: str | None = None, reduced: bool = False) -> list[str]:
    """The command line of ``ex`` (``reduced``: its cheaper ``perturbed_args`` if it has them)."""
    args = ex.get("perturbed_args", ex.get("args", [])) if reduced else ex.get("args", [])
    argv = [ex["command"], str(ROOT / ex["file"]), "--out", str(out), *args]
    return argv + (["--jitter", jitter] if jitter else [])


def run_example(ex: dict[str, Any], out: Path, jitter: str | None = None, reduced: bool = False) -> Outcome:
    """``natsynth.cli.main`` in this process (no interpreter start per run), stdout captured."""
    from natsynth import cli, pipeline

    buf = io.StringIO()
    # the figures are no verdict and cost a third of a run; tests time runs the same way
    with contextlib.redirect_stdout(buf), _no_plots(pipeline):
        code = cli.main(argv_of(ex, out, jitter, reduced))
    return Outcome(code, buf.getvalue(), out)


@contextlib.contextmanager
def _no_plots(pipeline):
    saved, mode = pipeline._plots, os.environ.get("NATSYNTH_FIGURES")
    pipeline._plots = lambda ctx: None
    os.environ["NATSYNTH_FIGURES"] = "inline"  # no worker forked (and importing matplotlib) per run
    try:
        yield
    finally:
        pipeline._plots = saved
        if mode is None:
            os.environ.pop("NATSYNTH_FIGURES", None)
        else:
            os.environ["NATSYNTH_FIGURES"] = mode


def read_number(outcome: Outcome, spec: dict[str, Any]) -> float:
    """One headline number: ``path`` (``a.b[0].c``) into the run's JSON file, or ``column[i]`` of a
    CSV; ``select`` (with a JSON list: the one element whose ``name`` contains it, then the rest of
    the path after ``|``); then ``agg`` (max, min, max_abs over a dict's values or a list; failed:
    how many of a check list's requirements are not ok) and ``scale`` (log10). ``unit``: the unit the
    table's value is in, which the file's ``units`` must give that design variable (or its length)."""
    f = outcome.out / spec["file"]
    if f.suffix == ".csv":
        col, idx = re.fullmatch(r"([^\[\]]+)\[(-?\d+)\]", spec["path"]).groups()  # a column may be "2.x_mm"
        with open(f) as fh:
            # provenance may sit in leading '#' lines (before it moves to a sidecar) or not at all
            lines = [ln for ln in fh if not ln.startswith("#")]
        value: Any = float(list(csv.DictReader(lines))[int(idx)][col])
        doc: Any = {}
    else:
        doc = json.loads(f.read_text())
        head, _, tail = spec["path"].partition("|")
        value = _walk(doc, head)
        if "select" in spec:
            hits = [e for e in value if spec["select"] in e.get("name", "")]
            if len(hits) != 1:
                raise KeyError(f"select {spec['select']!r} matches {len(hits)} entries, not one")
            value = _walk(hits[0], tail) if tail else hits[0]
    agg = spec.get("agg")
    if agg == "failed":
        value = sum(1 for c in value if c.get("requirement", True) and not c["ok"])
    elif agg:
        vals = list(value.values()) if isinstance(value, dict) else list(value)
        value = {"max": max, "min": min}[agg](vals) if agg != "max_abs" else max(abs(v) for v in vals)
    value = float(value)
    if "unit" in spec:
        _check_unit(doc, spec)
    return math.log10(abs(value)) if spec.get("scale") == "log10" else value


def _check_unit(doc: Any, spec: dict[str, Any]) -> None:
    """The file stores the number in the table's unit: result.json's ``units`` names each design
    variable's unit (``design``) and the spec's length unit; a file without ``units`` is SI."""
    units = doc.get("units", {}) if isinstance(doc, dict) else {}
    name = spec["path"].split(".")[-1]
    stored = units.get("design", {}).get(name, units.get("length", "m"))
    if stored != spec["unit"]:
        raise ValueError(f"{spec['file']} stores {spec['path']} in {stored!r}, "
                         f"the table's value is in {spec['unit']!r}")


def _walk(doc: Any, path: str) -> Any:
    for part in path.split("."):
        m = re.fullmatch(r"([^\[\]]+)((?:\[-?\d+\])*)", part)
        doc = doc[m.group(1)]
        for i in re.findall(r"\[(-?\d+)\]", m.group(2)):
            doc = doc[int(i)]
    return doc


def numbers(ex: dict[str, Any], outcome: Outcome) -> dict[str, float]:
    """Every headline number of ``outcome`` that can be read (a missing one is left out)."""
    out = {}
    for n in ex["number"]:
        with contextlib.suppress(OSError, KeyError, IndexError, TypeError, ValueError):
            out[n["name"]] = read_number(outcome, n)
    return out


def compare(ex: dict[str, Any], outcome: Outcome, phrase: str | None = None,
            values: dict[str, float] | None = None) -> list[str]:
    """Every disagreement of ``outcome`` with the table entry ``ex`` (empty: it agrees); ``phrase``
    and ``values`` (number name -> expected value) replace the table's, e.g. by those of an
    unjittered run of the same cheaper command line."""
    bad = []
    phrase = ex["phrase"] if phrase is None else phrase
    if outcome.code != ex["exit"]:
        bad.append(f"exit {outcome.code}, expected {ex['exit']} ({ex['verdict']})")
    if phrase not in outcome.stdout:
        bad.append(f"stdout lacks the verdict phrase {phrase!r}")
    for n in ex["number"]:
        want = n["value"] if values is None else values.get(n["name"])
        try:
            got = read_number(outcome, n)
        except (OSError, KeyError, IndexError, TypeError, ValueError) as e:
            bad.append(f"{n['name']}: not found ({n['file']}:{n['path']}: {type(e).__name__} {e})")
            continue
        if want is None or not abs(got - want) <= n["tol"]:
            bad.append(f"{n['name']} = {got!r}, expected {want!r} ± {n['tol']!r} ({n['why']})")
    return bad


def report(ex: dict[str, Any], outcome: Outcome, bad: list[str]) -> str:
    """The failure message: what differed, and the tail of stdout that says why."""
    tail = "\n".join(outcome.stdout.strip().splitlines()[-12:])
    return f"{ex['name']}:\n  " + "\n  ".join(bad) + f"\n--- stdout (tail) ---\n{tail}"
