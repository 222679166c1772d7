"""The YAML and CSV forms of a hardpoint table (docs/hardpoints.md): the same model as the TOML,
written back by tune in the input's form, and bad input as one line naming the file and the field.

tests/data/suspensions/*.yaml and *.csv were written for these tests from the numbers of the
suspension-explorer-core fixtures (the same numbers as examples/suspensions/*.toml); nothing here
reads outside the project.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.core.errors import SpecError
from natsynth.synth.suspension.hardpoints import load_hardpoints, model_dict, table_text
from natsynth.synth.suspension.metrics import solver_curves

from natsynth.cli import main

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples" / "suspensions"
DATA = ROOT / "tests" / "data" / "suspensions"
ARCHS = ["double_wishbone", "macpherson", "multilink"]
FORMATS = ["yaml", "csv"]


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("arch", ARCHS)
def test_yaml_and_csv_load_to_the_tomls_model(arch, fmt):
    """Same points, rods, tyre, damper; the same model document; the same metric curves to 1e-12
    (they are in fact equal: the three forms give the loader the same numbers)."""
    a, b = load_hardpoints(EX / f"{arch}.toml"), load_hardpoints(DATA / f"{arch}.{fmt}")
    assert set(a.points) == set(b.points)
    for k in a.points:
        assert np.array_equal(a.points[k], b.points[k]), k
    assert (a.architecture, a.side, a.name, a.tyre_radius, a.damper, a.vehicle, a.rods, a.mounts) == \
        (b.architecture, b.side, b.name, b.tyre_radius, b.damper, b.vehicle, b.rods, b.mounts)
    da, db = model_dict(a), model_dict(b)
    assert da["design"] == db["design"] and da["constraint"] == db["constraint"]
    travel = np.linspace(-0.05, 0.05, 5)
    ca, cb = solver_curves(a, travel), solver_curves(b, travel)
    assert ca.keys() == cb.keys()
    for k in ca:
        assert np.allclose(ca[k], cb[k], rtol=0, atol=1e-12, equal_nan=True), k


@pytest.mark.parametrize("fmt", ["toml", "yaml", "yml", "csv"])
@pytest.mark.parametrize("arch", ARCHS)
def test_written_table_reads_back(tmp_path, arch, fmt):
    """The writer of each form is the reader's inverse: the points to the writer's rounding (1e-9 mm,
    below any machining) — a damper end named with a comma, quotes and a colon survives too."""
    h = load_hardpoints(EX / f"{arch}.toml")
    if h.architecture == "multilink":   # its damper ends are its own points, named as the file likes
        odd = 'top, "mount": 1'
        h.points[odd] = h.points.pop(h.damper[0])
        h.damper = (odd, h.damper[1])
    f = tmp_path / f"hp.{fmt}"
    f.write_text(table_text(h, f.suffix, "synthesised from x.toml: a: b\nsecond line"))
    g = load_hardpoints(f)
    assert set(g.points) == set(h.points) and g.damper == h.damper and g.name == h.name
    assert g.mounts == h.mounts
    for k in h.points:
        assert np.max(np.abs(g.points[k] - h.points[k])) < 1e-12, k   # m: 1e-9 mm
    assert abs(g.tyre_radius - h.tyre_radius) < 1e-12


def test_a_failed_csv_table_still_reads():
    """tune heads a FAIL's table with "# FAILED: why": a comment in the CSV form (a fact's key is lowercase)."""
    h = load_hardpoints(EX / "double_wishbone.toml")
    text = "# FAILED: not met: target[0] toe_deg\n" + table_text(h, ".csv", "x")
    from natsynth.synth.suspension.formats_csv import doc_from_csv

    assert doc_from_csv(text)["architecture"] == "double_wishbone"


def _task(tmp: Path, table: Path) -> Path:
    hp = tmp / f"hp{table.suffix}"
    hp.write_bytes(table.read_bytes())
    task = tmp / "task.toml"
    task.write_text(f'hardpoints = "{hp.name}"\n'
                    '[[variable]]\npoint = "trackrod_inboard"\naxes = "yz"\nbound_mm = 100\n'
                    '[[variable]]\npoint = "trackrod_outboard"\naxes = "yz"\nbound_mm = 100\n'
                    '[[target]]\nmetric = "toe_deg"\ntravel_mm = [-50, 50]\nsteps = 5\ntolerance = 0.02\n'
                    '[minimum_change]\nweight = 1e-4\n')
    return task


@pytest.mark.slow  # three whole tune runs, 4-6 s: the default suite has a 150 s budget
def test_tune_writes_the_table_back_in_the_inputs_form(tmp_path, capsys):
    """TOML -> hardpoints.toml, YAML -> hardpoints.yaml, CSV -> hardpoints.csv: the same names, in mm,
    and the three tuned tables are the same corner (the runs solve the same numbers)."""
    tuned = {}
    for fmt, src in (("toml", EX / "double_wishbone.toml"), ("yaml", DATA / "double_wishbone.yaml"),
                     ("csv", DATA / "double_wishbone.csv")):
        d = tmp_path / fmt
        d.mkdir()
        assert main(["tune", str(_task(d, src)), "--steps", "9", "--out", str(d / "o")]) == 0, capsys.readouterr()
        out = d / "o" / f"hardpoints.{fmt}"
        assert out.is_file() and json.loads((d / "o" / "tune.json").read_text())["table"] == out.name
        assert f"wrote {d / 'o' / out.name}" in capsys.readouterr().out
        tuned[fmt] = load_hardpoints(out)
    base = load_hardpoints(EX / "double_wishbone.toml")
    for fmt in ("yaml", "csv"):
        assert set(tuned[fmt].points) == set(base.points)
        for k in base.points:
            assert np.max(np.abs(tuned[fmt].points[k] - tuned["toml"].points[k])) < 1e-12, (fmt, k)
    assert np.max(np.abs(tuned["toml"].points["trackrod_inboard"] - base.points["trackrod_inboard"])) > 1e-3


# -- bad input: one line, the file, the field or row, the problem; exit 2 ---------------------------
def _edit(fmt: str, old: str, new: str) -> str:
    text = (DATA / f"double_wishbone.{fmt}").read_text()
    assert old in text
    return text.replace(old, new, 1)


BAD = {
    "csv": [
        ("missing coordinate", ("trackrod_inboard,50,200,250", "trackrod_inboard,50,200"),
         "line 26, trackrod_inboard.z_mm: missing"),
        ("not a number", ("trackrod_inboard,50,200,250", "trackrod_inboard,50,abc,250"),
         "line 26, trackrod_inboard.y_mm: expected a number, got 'abc'"),
        ("unknown key", ("# side: left", "# sied: left"), "line 4: unknown key 'sied'"),
        ("duplicate name", ("axle_inboard,", "trackrod_inboard,1,2,3\naxle_inboard,"),
         "line 35, trackrod_inboard: the point 'trackrod_inboard' is given twice (line 26)"),
        ("wrong unit", ("name,x_mm,y_mm,z_mm", "name,x_in,y_in,z_in"), "line 19 (header): unit in"),
        ("mixed units", ("name,x_mm,y_mm,z_mm", "name,x_mm,y_mm,z_m"), "line 19 (header): unit m, mm"),
        ("a length in another unit", ("# tyre_size: 270/55 R13", "# tyre_radius_m: 0.3"),
         "line 6: tyre_radius_m: the coordinate columns are in mm: tyre_radius_mm"),
        ("no spin axis", ("axle_inboard,-20,800,308.426", ""), "axle_inboard: missing row"),
    ],
    "yaml": [
        ("missing coordinate", ("chassis_point: [50, 200, 250]", "chassis_point: [50, 200]"),
         "rods[4].chassis_point: expected [x, y, z] numbers, got [50, 200]"),
        ("not a number", ("chassis_point: [50, 200, 250]", "chassis_point: [50, abc, 250]"),
         "rods[4].chassis_point[1]: expected a finite number"),
        ("unknown key", ("rack_held: true", "rack_hold: true"), "rack_hold: unknown field"),
        ("duplicate name", ("rack_held: true", "rack_held: true\nside: right"),
         "key 'side' given twice (first on line 6)"),
        ("wrong unit", ("units: mm", "units: inch"), "units: expected 'mm' or 'm', got 'inch'"),
        ("one point, two places", ("upright_point: [-25, 750, 500]\n    length: 471.6990566028302",
                                   "upright_point: [-25, 751, 500]"),
         "rods[1].upright_point: upper_wishbone_outboard is [-25, 750, 500] here but [-25, 751, 500] at rods[0]"),
        ("a rod's length", ("length: 471.6990566028302", "length: 470"),
         "rods[0].length: 470 but its points are 471.699056603 apart"),
        ("unknown key in a rod", ("  - name: trackrod\n", "  - name: trackrod\n    bogus: 1\n"),
         "rods[4].bogus: unknown field"),
        ("an alias", ("wheel_centre: [-20.0, 950.0, 313.426]", "wheel_centre: &w [-20.0, 950.0, 313.426]\nx: *w"),
         "YAML aliases (*name) are not accepted"),
        ("syntax", ("rack_held: true", "rack_held: [true"), "YAML syntax error"),
    ],
}


@pytest.mark.parametrize("fmt,case", [(f, c) for f, cases in BAD.items() for c in cases], ids=lambda c: str(c[0])
                         if isinstance(c, tuple) else c)
def test_bad_input_is_one_line_naming_file_and_field(tmp_path, capsys, fmt, case):
    _, (old, new), want = case
    f = tmp_path / f"hp.{fmt}"
    f.write_text(_edit(fmt, old, new))
    rc = main(["analyze", str(f), "--travel", "-50", "50", "--steps", "5", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and "Traceback" not in err, err
    assert err.startswith(f"natsynth: error: {f}: ") and want in err, err


def test_wrong_unit_in_toml_is_one_line(tmp_path):
    f = tmp_path / "hp.toml"
    f.write_text((EX / "double_wishbone.toml").read_text().replace('units = "mm"', 'units = "inch"'))
    with pytest.raises(SpecError) as e:
        load_hardpoints(f)
    assert str(e.value) == f"{f}: units: expected 'mm' or 'm', got 'inch'"


def test_yaml_is_imported_only_for_a_yaml_table():
    """PyYAML costs ~23 ms to import: loading a TOML or CSV table must not import it."""
    import subprocess
    import sys

    code = ("import sys; from natsynth.synth.suspension.hardpoints import load_hardpoints; "
            f"load_hardpoints({str(EX / 'macpherson.toml')!r}); load_hardpoints({str(DATA / 'macpherson.csv')!r}); "
            "a = 'yaml' in sys.modules; "
            f"load_hardpoints({str(DATA / 'macpherson.yaml')!r}); print(a, 'yaml' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "True"]


# -- fuzz: any text is a table or a SpecError, never another exception -------------------------------
def _settings():
    from hypothesis import HealthCheck, settings

    # FUZZ_N: a longer search by hand (4000 each found nothing more once the two below were fixed)
    return settings(max_examples=int(os.environ.get("FUZZ_N", 300)), deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


def test_fuzz_csv_text_is_a_table_or_one_spec_error():
    from hypothesis import example, given
    from hypothesis import strategies as st
    from natsynth.synth.suspension.formats_csv import doc_from_csv
    from natsynth.synth.suspension.hardpoints import hardpoints_from_dict

    base = (DATA / "double_wishbone.csv").read_text().splitlines(keepends=True)
    pieces = st.sampled_from(base + ["#", "# mirror: true\n", ",", '"', "\n", "nan", "1e999", "x_m", "name", " "])
    line = st.lists(st.one_of(pieces, st.text(max_size=6)), max_size=20).map("".join)

    @_settings()
    @given(line)
    @example("name,x_mm,y_mm,z_mm\n\r0")   # a lone CR: csv.Error from the csv module once
    @example('name,x_mm,y_mm,z_mm\n"a')
    def check(text):
        try:
            hardpoints_from_dict(doc_from_csv(text))
        except SpecError:
            pass

    check()


def test_fuzz_yaml_is_a_table_or_one_spec_error():
    from hypothesis import example, given
    from hypothesis import strategies as st
    from natsynth.synth.suspension.formats import doc_from_yaml, parse_yaml
    from natsynth.synth.suspension.hardpoints import hardpoints_from_dict

    base = (DATA / "macpherson.yaml").read_text().splitlines(keepends=True)
    pieces = st.sampled_from(base + ["- ", ": ", "[", "]", "{", "}", "&a ", "*a", "!!set ", "? ", "\n", "  ", "1e3",
                                     ".inf", "2001-01-01"])
    text = st.lists(st.one_of(pieces, st.text(max_size=4)), max_size=25).map("".join)

    @_settings()
    @given(text)
    @example("!!set architecture: macpherson\n")   # a tag on a scalar reached construct_mapping once
    @example("a: !!binary x\n")
    def check(src):
        try:
            hardpoints_from_dict(doc_from_yaml(parse_yaml(src.encode("utf-8", "surrogatepass"))))
        except SpecError:
            pass

    check()
