"""What natsynth writes (issue 21): provenance in every output, CSVs any reader reads with its
defaults, and a spec's design in the unit the spec is written in."""

from __future__ import annotations

import hashlib
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import natsynth
from natsynth.cli import main

EX = Path(__file__).resolve().parent.parent / "examples"
MM = EX / "fourbar_function_mm.toml"


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def mm_run(tmp_path_factory):
    """``natsynth run`` of the four-bar written in mm (~2 s): the folder and its stdout."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("mm") / "out"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["run", str(MM), "--out", str(out)]) == 0
    return out, buf.getvalue()


def _mjcf_provenance(xml: Path) -> dict:
    node = ET.parse(xml).getroot().find(".//custom/text[@name='natsynth:provenance']")
    assert node is not None, f"{xml}: no natsynth:provenance"
    return json.loads(node.get("data"))


def _check_provenance(p: dict, spec: Path | None) -> None:
    assert p["natsynth"] == natsynth.__version__
    for lib in ("python", "numpy", "scipy", "mujoco", "matplotlib"):
        assert isinstance(p[lib], str) and p[lib], lib
    assert p["spec_sha256"] == (None if spec is None else _sha(spec))


def test_every_output_of_a_run_carries_the_provenance(mm_run):
    out, _ = mm_run
    res = json.load(open(out / "result.json"))
    _check_provenance(res["provenance"], MM)   # the integrator's CI reads exactly this key path
    assert json.load(open(out / "validation.json"))["provenance"] == res["provenance"]
    assert _mjcf_provenance(out / "model.xml") == res["provenance"]
    csvs = sorted(out.glob("*.csv"))
    assert {c.name for c in csvs} >= {"curves_mujoco.csv", "curves_solver.csv"}
    for c in csvs:
        side = json.load(open(f"{c}.json"))
        assert side["provenance"] == res["provenance"], c.name
        assert side["file"] == c.name and side["sha256"] == _sha(c)


def _reads_with_defaults(path: Path) -> None:
    """pandas.read_csv(path) and numpy.genfromtxt(path, delimiter=",", names=True), no options:
    the shape the sidecar states, every column numeric."""
    import pandas as pd  # a declared test dependency: missing, the test fails (no skip)
    side = json.load(open(f"{path}.json"))
    df = pd.read_csv(path)
    assert df.shape == (side["rows"], len(side["columns"])), path.name
    assert list(df.columns) == side["columns"]
    assert all(pd.api.types.is_numeric_dtype(t) for t in df.dtypes), (path.name, df.dtypes.to_dict())
    a = np.genfromtxt(path, delimiter=",", names=True)
    assert a.shape == (side["rows"],) and len(a.dtype.names) == len(side["columns"])
    assert np.isfinite(a[a.dtype.names[0]]).all()
    np.testing.assert_allclose(df.iloc[:, 0].to_numpy(float), a[a.dtype.names[0]])


def test_every_csv_of_a_run_reads_with_pandas_and_genfromtxt_defaults(mm_run):
    out, _ = mm_run
    for c in sorted(out.glob("*.csv")):
        _reads_with_defaults(c)
        head = c.read_text().splitlines()[0]
        assert not head.startswith("#")
        for name in head.split(","):  # the unit in every column name
            assert name.rsplit("_", 1)[-1] in {"mm", "deg"}, (c.name, name)


def test_the_committed_goldens_read_with_pandas_defaults():
    for c in sorted((Path(__file__).parent / "golden").glob("*.csv")):
        _reads_with_defaults(c)


def test_validate_of_a_bare_mjcf_names_its_input_by_sha256(tmp_path, capsys):
    xml = Path(__file__).parent / "golden" / "five_link_original.xml"
    j, c = tmp_path / "v.json", tmp_path / "v.csv"
    assert main(["validate", str(xml), "--points", "11", "-o", str(j), "--csv", str(c)]) == 0
    p = json.load(open(j))["provenance"]
    _check_provenance(p, None)
    assert p["input_sha256"] == _sha(xml)
    assert json.load(open(f"{c}.json"))["provenance"] == p
    _reads_with_defaults(c)


def test_a_spec_in_mm_prints_and_stores_its_design_in_mm(mm_run):
    out, text = mm_run
    row = next(ln.split() for ln in text.splitlines() if ln.split()[:1] == ["a"])
    assert row[1] == "420" and 400 < float(row[2]) < 430 and row[3] == "mm", row
    assert "size 1712 mm" in text   # every printed length in the spec's unit
    res = json.load(open(out / "result.json"))
    assert res["units"]["length"] == "mm" and res["units"]["design"] == {"a": "mm", "b": "mm", "c": "mm"}
    assert res["design_initial"]["a"] == pytest.approx(420.0)
    assert 400 < res["design"]["a"] < 430
    assert res["coordinates"]["1"]["B"] == pytest.approx([1000.0, 0.0])
    # the objective: one line, one definition (the solvers' stop messages carry no value of their own)
    assert sum("ΦᵀΦ" in ln for ln in text.splitlines()) == 1
    assert res["objective"]["definition"].startswith("plain sum of squares")


def test_a_result_in_mm_reads_back_as_the_si_design_it_was(mm_run, tmp_path):
    """natsynth export (and anything using natsynth.result_file) converts the stored mm back to the
    SI the solver works in: the same design as the same four-bar written in metres."""
    from natsynth.synth.synthesis import load_spec, synthesize

    from natsynth.result_file import load_result_file

    out, _ = mm_run
    back = load_result_file(str(out / "result.json"))
    m = load_spec(EX / "fourbar_function_ls.toml")      # the same mechanism in m
    r = synthesize(m)
    for k, v in r.design.items():
        assert back.design[k] == pytest.approx(v, rel=1e-9), k
    for pp, pose in r.coordinates.items():
        for n, xy in pose.items():
            np.testing.assert_allclose(back.coordinates[pp][n], xy, rtol=1e-9, atol=1e-12)
    assert main(["export", str(out / "result.json"), "-o", str(tmp_path / "m.xml")]) == 0
    assert _mjcf_provenance(tmp_path / "m.xml")["spec_sha256"] == _sha(MM)


def test_a_spec_in_metres_and_a_unitless_one_store_what_they_wrote(tmp_path, capsys):
    j = tmp_path / "m.json"
    assert main(["synthesize", str(EX / "fourbar_function_ls.toml"), "-o", str(j)]) == 0
    d = json.load(open(j))
    assert d["units"]["length"] == "m" and 0.40 < d["design"]["a"] < 0.43
    _check_provenance(d["provenance"], EX / "fourbar_function_ls.toml")
    u = tmp_path / "u.json"
    assert main(["synthesize", str(EX / "fourbar_path.toml"), "-o", str(u)]) == 0
    d = json.load(open(u))
    assert "units" not in d and not any(math.isnan(v) for v in d["design"].values())


def test_a_spec_in_mm_is_plotted_in_mm(tmp_path, monkeypatch, capsys):
    """The coupler-path figure of a spec in mm is drawn in mm (SI inside), axes labelled."""
    from natsynth import plots

    text = (EX / "fourbar_path.toml").read_text()
    spec = tmp_path / "fourbar_path_mm.toml"
    spec.write_text(text.replace("[mechanism]\n", '[mechanism]\nunits = "mm"\n', 1))
    seen = {}
    monkeypatch.setattr(plots, "coupler_path", lambda *a, **k: seen.update(args=a, kw=k))
    monkeypatch.setenv("NATSYNTH_FIGURES", "inline")  # the call is seen in this process
    main(["run", str(spec), "--out", str(tmp_path / "o"), "--steps", "31"])  # its branch verdict is not the point
    _, _, solver, mujoco_xy, targets, fixed, _ = seen["args"]
    assert seen["kw"]["unit"] == "mm"
    np.testing.assert_allclose(fixed["B"][:2], [10.0, 0.0])    # B = [10, 0] in the spec: 10 mm, not 0.01
    assert 3 < np.max(targets[:, 1]) < 12 and 3 < np.max(solver[:, 1]) < 13 and 3 < np.max(mujoco_xy[:, 1]) < 13


def test_spec_units_round_trip_every_design_field():
    """result_to_si(result_to_spec_units(d)) == d for every design-like field and the points'
    coordinates (vectors and non-length values untouched); a unitless spec's dict is left alone."""
    from natsynth.synth.spec.units import result_to_si, result_to_spec_units
    from natsynth.synth.synthesis import load_spec

    m = load_spec(MM)
    d = {"design": {"a": 0.42, "b": 1.05, "c": 0.92}, "design_synthesised": {"a": 0.4},
         "perturbation": {"a": 0.001}, "coordinates": {"1": {"A": [0.0, 0.0], "B": [1.0, 0.0]}, "2": None},
         "objective": {"final": 1e-4}}
    mm = result_to_spec_units(m, d)
    assert mm["design"]["a"] == pytest.approx(420) and mm["perturbation"]["a"] == pytest.approx(1.0)
    assert mm["coordinates"]["1"]["B"] == [1000.0, 0.0] and mm["objective"] == d["objective"]
    assert set(mm["units"]["fields"]) == {"design", "design_synthesised", "perturbation", "coordinates"}
    back = result_to_si(m, mm)
    for k in ("design", "design_synthesised", "perturbation"):
        assert back[k] == pytest.approx(d[k]), k
    assert back["coordinates"]["1"]["B"] == pytest.approx([1.0, 0.0]) and back["coordinates"]["2"] is None
    u = load_spec(EX / "fourbar_path.toml")
    assert result_to_spec_units(u, d) is d and result_to_si(u, d) is d
