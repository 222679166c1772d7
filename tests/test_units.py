"""Units end to end: a spec in mm is the same problem as the spec in m (SI inside), outputs say
their unit, the MJCF states its length unit and validate reads it (never assumes metres)."""

from __future__ import annotations

import copy
from pathlib import Path

import mujoco
import numpy as np
import pytest
from natsynth.mjcf_export import export_mjcf
from natsynth.synth.core.errors import SpecError
from natsynth.synth.spec.load import model_from_dict, read_toml
from natsynth.synth.spec.units import length_label, length_to_mm, length_to_spec, to_si
from natsynth.synth.synthesis import load_spec, synthesize
from natsynth.validate.model import output_lengths, read_metadata

EX = Path(__file__).resolve().parent.parent / "examples"


def _mm_doc(doc: dict) -> dict:
    """The spec ``doc`` (in m) rewritten by hand in mm: an independent ×1000 of every length the
    four-bar specs hold (coordinates, link-length design variables)."""
    d = copy.deepcopy(doc)
    d["mechanism"]["units"] = "mm"
    for body in d["points"].values():
        for k in ("fixed", "initial"):
            if k in body:
                v = body[k]
                body[k] = ({p: [1000.0 * x for x in c] for p, c in v.items()} if isinstance(v, dict)
                           else [1000.0 * x for x in v])
    for v in d["design"].values():
        for k in ("value", "lower", "upper"):
            if isinstance(v, dict) and k in v:
                v[k] *= 1000.0
    return d


@pytest.mark.parametrize("method", ["gn", "lm", "trf"])
def test_fourbar_ls_mm_equals_m(method):
    """examples/fourbar_function_mm.toml is fourbar_function_ls.toml in mm: same design to 1e-9
    relative, same iterations, same verdicts."""
    rm = synthesize(load_spec(EX / "fourbar_function_ls.toml"), method=method)
    rmm = synthesize(load_spec(EX / "fourbar_function_mm.toml"), method=method)
    assert rm.accepted and rmm.accepted
    assert rm.iterations == rmm.iterations
    assert (rm.outcome, rm.solved, rm.accepted) == (rmm.outcome, rmm.solved, rmm.accepted)
    for k in rm.design:
        assert rmm.design[k] == pytest.approx(rm.design[k], rel=1e-9, abs=0)


@pytest.mark.parametrize("method", ["gn", "lm", "trf"])
def test_exact_fourbar_mm_equals_m(method):
    """The paper's wiper four-bar (exact synthesis), in m and in mm, with every method."""
    doc = read_toml(EX / "wiper_linkage1.toml")
    doc["mechanism"]["units"] = "m"
    doc["solver"] = {"method": method}
    rm = synthesize(model_from_dict(doc), method=method)
    rmm = synthesize(model_from_dict(_mm_doc(doc)), method=method)
    assert rm.iterations == rmm.iterations
    assert (rm.outcome, rm.solved) == (rmm.outcome, rmm.solved)
    assert rm.solved or method == "trf"  # trf stops short on this start in m and in mm alike
    for k in rm.design:
        assert rmm.design[k] == pytest.approx(rm.design[k], rel=1e-9, abs=0)


def test_conversion_of_fields():
    doc = read_toml(EX / "fourbar_function_mm.toml")
    si = to_si(doc)
    assert si["points"]["B"]["fixed"] == [1.0, 0.0]
    assert si["design"]["a"]["value"] == pytest.approx(0.42) and si["design"]["a"]["lower"] == pytest.approx(0.05)
    # angles are not lengths; the tolerance of an angle row is in degrees
    assert si["constraint"][3]["angle_deg"] == doc["constraint"][3]["angle_deg"]
    assert si["constraint"][4]["tolerance"] == doc["constraint"][4]["tolerance"]
    assert doc["points"]["B"]["fixed"] == [1000.0, 0.0]  # the parsed spec is not changed


def test_unit_errors():
    doc = read_toml(EX / "fourbar_function_mm.toml")
    doc["mechanism"]["units"] = "furlong"
    with pytest.raises(SpecError, match="mechanism.units"):
        model_from_dict(doc)
    doc = read_toml(EX / "fourbar_function_mm.toml")
    doc["constraint"][4]["length"] = "a"  # a used as the rocker length too: still a length, fine
    model_from_dict(doc)


def test_output_factors():
    m = load_spec(EX / "fourbar_function_mm.toml")
    assert m.meta["units"] == "m" and m.meta["spec_units"] == "mm"
    assert length_to_mm(m) == 1000.0 and length_to_spec(m) == pytest.approx(1000.0)
    assert length_label(m) == (1000.0, "mm")
    u = load_spec(EX / "wiper_linkage1.toml")  # no units: nothing claims mm
    assert length_to_mm(u) is None and length_label(u) == (1.0, "u") and length_to_spec(u) == 1.0


def test_mjcf_states_its_length_unit(tmp_path):
    for spec, unit, factor in (("fourbar_function_mm.toml", "m", (1000.0, "mm")),
                               ("wiper_linkage1.toml", "", (1.0, "u"))):
        model = load_spec(EX / spec)
        res = synthesize(model)
        p = tmp_path / f"{spec}.xml"
        p.write_text(export_mjcf(model, res.design, res.coordinates[model.precision_points[0]]))
        mj = mujoco.MjModel.from_xml_path(str(p))
        md = read_metadata(mj)
        assert md.length_unit == unit
        assert output_lengths(md.length_unit) == factor
        # the unit survives MuJoCo's own save and reload
        out = tmp_path / "saved.xml"
        mujoco.mj_saveLastXML(str(out), mj)
        assert read_metadata(mujoco.MjModel.from_xml_path(str(out))).length_unit == unit


def test_validate_columns_follow_the_file_unit(tmp_path):
    from natsynth.validate import sweep

    model = load_spec(EX / "fourbar_function_mm.toml")
    res = synthesize(model)
    p = tmp_path / "m.xml"
    p.write_text(export_mjcf(model, res.design, res.coordinates["1"]))
    meas = sweep(p, values=np.radians(np.linspace(40, 120, 9)))
    cols = meas.curves()
    assert "A_x_mm" in cols and cols["B_x_mm"][0] == pytest.approx(1000.0)
    meas.length_unit = ""  # a file that states no unit: its own numbers, never ×1000
    cols = meas.curves()
    assert "B_x_u" in cols and cols["B_x_u"][0] == pytest.approx(1.0)


@pytest.mark.parametrize("method", ["gn", "lm", "trf"])
def test_unitless_fourbar_times_1000_is_the_same_design(method):
    """The least-squares four-bar without a unit, as written and ×1000 (the issue's case: solved
    as written, the ×1000 copy gave trf a = 572 instead of 693.3 and gn / lm did not converge).
    Unitless specs are scaled too (synth.solvers.scaling.UNITLESS), so the two are one problem."""
    doc = read_toml(EX / "fourbar_function_ls.toml")
    del doc["mechanism"]["units"]
    big = _mm_doc(doc)
    del big["mechanism"]["units"]  # the same ×1000 numbers, still without a unit
    r1 = synthesize(model_from_dict(doc), method=method)
    r1000 = synthesize(model_from_dict(big), method=method)
    assert r1.accepted and r1000.accepted
    assert r1.iterations == r1000.iterations
    assert (r1.outcome, r1.solved) == (r1000.outcome, r1000.solved)
    for k in r1.design:
        assert r1000.design[k] == pytest.approx(1000.0 * r1.design[k], rel=1e-9, abs=0)
