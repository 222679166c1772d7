"""docs/hardpoints.md is enough to write a table: every key the schemas accept is documented in its
form's section, and every example file in it loads (a doc that drifts from the code fails here)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from natsynth.synth.suspension import formats, formats_csv, schema
from natsynth.synth.suspension.hardpoints import load_hardpoints, required_points
from natsynth.synth.suspension.tuning import load_task

ROOT = Path(__file__).resolve().parent.parent
DOC = (ROOT / "docs" / "hardpoints.md").read_text(encoding="utf-8")


def _section(title: str) -> str:
    """The text of the ``## title`` section, up to the next ``## ``."""
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", DOC, re.S | re.M)
    assert m, f"docs/hardpoints.md has no section '## {title}'"
    return m.group(1)


def _documented(key: str, text: str) -> bool:
    """Named in backticks (alone, or as ``[key]`` / ``NAME.key`` / ``key.NAME``), or written as a key in a
    code block (``key =``, ``key:``, ``# key:``, ``[key]``, ``[[key]]``)."""
    k = re.escape(key)
    return bool(re.search(rf"`(?:\[\[?)?(?:[\w.\[\]]+\.)?{k}(?:\]\]?)?(?:\.[\w*]+)?`", text)
                or re.search(rf"^\s*(?:#\s*|-\s*)?(?:\[\[?)?{k}(?:\]\]?|\s*[=:])", text, re.M))


SECTIONS = {
    "Hardpoint table (TOML)": [schema.TOP, schema.SPIN_AXIS, schema.TYRE, schema.STEERING, schema.DAMPER,
                               schema.VEHICLE, schema.MOUNT],
    "Hardpoint table (YAML)": [formats.YAML_TOP, formats.ROD, formats.YAML_SPIN_AXIS, formats.YAML_TYRE,
                               formats.YAML_STRUT],
    "Hardpoint table (CSV)": [{k.format(u=u): None for k in formats_csv.CSV_FACTS for u in ("mm", "m")}],
    "Tune task": [schema.TASK, schema.VARIABLE, schema.TARGET, schema.MINIMUM_CHANGE],
}


@pytest.mark.parametrize("title", list(SECTIONS))
def test_every_key_the_schema_accepts_is_documented(title):
    text = _section(title)
    missing = sorted({k for keys in SECTIONS[title] for k in keys if not _documented(k, text)})
    assert not missing, f"docs/hardpoints.md '## {title}' does not name: {', '.join(missing)}"


def test_every_point_name_and_metric_is_documented():
    text = _section("Hardpoint table (TOML)")
    for arch in schema.ARCHITECTURES:
        assert _documented(arch, text)
        for p in required_points(arch):
            assert f"`{p}`" in text, (arch, p)
    for r in (x[0] for rods in schema.RODS.values() for x in rods):
        assert f"`{r}`" in _section("Hardpoint table (YAML)"), r

    class Everything:   # a corner with every optional section: every metric a target can take
        vehicle = {"wheelbase": 1, "cg_height": 1, "brake_front_fraction": 1, "drive_rear_fraction": 1}
        damper = ("a", "b")

    metrics = set(schema.available_metrics(Everything()))
    metrics.add("anti_squat_pct")
    tune = _section("Tune task")
    spelled = {m for m in metrics if f"`{m}`" in tune}
    braced = {f"{a}_{x}_mm" for a, xs in (("wheel_centre", "xyz"), ("contact", "xyz"), ("fvic", "yz"), ("svic", "xz"))
              for x in xs}
    assert metrics - spelled <= braced, sorted(metrics - spelled - braced)


def _example_files() -> list[tuple[str, str]]:
    """(file name, text) of every fenced block whose first line is ``# NAME.ext...``."""
    out = []
    for _lang, body in re.findall(r"^```(toml|yaml|csv)\n(.*?)^```", DOC, re.S | re.M):
        m = re.match(r"#\s*([\w.-]+\.(?:toml|yaml|yml|csv))\b", body)
        if m:
            out.append((m.group(1), body))
    return out


def test_the_docs_example_files_load(tmp_path):
    files = _example_files()
    names = [n for n, _ in files]
    assert {"dw.toml", "mp.toml", "ml.toml", "mp.yaml", "dw.csv", "corner.toml", "toe.toml"} <= set(names)
    assert len(names) == len(set(names))
    for name, body in files:
        (tmp_path / name).write_text(body, encoding="utf-8")
    for name, body in files:
        if "hardpoints =" in body:
            t = load_task(tmp_path / name)
            assert t.variables and t.targets
        else:
            h = load_hardpoints(tmp_path / name)
            assert not h.warnings, (name, h.warnings)
    # the same corner in two forms is the same corner
    a, b = load_hardpoints(tmp_path / "mp.toml"), load_hardpoints(tmp_path / "mp.yaml")
    assert {k: list(v) for k, v in a.points.items()} == {k: list(v) for k, v in b.points.items()}
    assert (a.tyre_radius, a.damper, a.vehicle) == (b.tyre_radius, b.damper, b.vehicle)
    c, d = load_hardpoints(tmp_path / "dw.toml"), load_hardpoints(tmp_path / "dw.csv")
    assert {k: list(v) for k, v in c.points.items()} == {k: list(v) for k, v in d.points.items()}


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_a_table_written_from_the_docs_alone_analyses(tmp_path, capsys):
    """tests/data/suspensions/new_user_rear_right.toml was written from this page only (a corner not in
    examples/: right side, rear axle, metres, centre + direction, anti-squat): it loads without a
    warning and `natsynth analyze` agrees with MuJoCo on it (exit 0)."""
    from natsynth.cli import main

    table = ROOT / "tests" / "data" / "suspensions" / "new_user_rear_right.toml"
    assert not load_hardpoints(table).warnings
    rc = main(["analyze", str(table), "--travel", "-60", "60", "--steps", "7", "--out", str(tmp_path / "o")])
    out = capsys.readouterr()
    assert rc == 0 and "AGREE" in out.out, out
    header = (tmp_path / "o" / "curves_solver.csv").read_text().splitlines()[0].split(",")
    assert "anti_squat_pct" in header and "anti_dive_pct" not in header
