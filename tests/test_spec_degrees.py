"""Angles in degrees wherever a spec gives one: an angle design variable's value and bounds
(``value_deg``, ``lower_deg``, ``upper_deg``) are read in degrees and held in rad."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from natsynth.synth.core.errors import SpecError
from natsynth.synth.spec.load import model_from_dict, read_toml

EX = Path(__file__).resolve().parent.parent / "examples"


def _doc():
    doc = read_toml(EX / "slider_crank_inclined.toml")
    doc["design"]["psi"] = {"value_deg": 30.0, "lower_deg": -90, "upper_deg": 90.0}
    doc["constraint"][3].pop("angle_deg")
    doc["constraint"][3]["angle"] = "psi"
    doc["constraint"][3]["at"] = ["1"]
    return doc


def test_design_variable_in_degrees_is_rad_inside():
    m = model_from_dict(_doc())
    v = m.design["psi"]
    assert v.value == pytest.approx(math.radians(30.0), abs=1e-15)
    assert (v.lower, v.upper) == pytest.approx((-math.pi / 2, math.pi / 2), abs=1e-15)


@pytest.mark.parametrize("body,field", [
    ({"value": 0.5, "value_deg": 30.0}, "design.psi.value_deg"),
    ({"value_deg": "thirty"}, "design.psi.value_deg"),
    ({"value_deg": 30.0, "lower_deg": float("nan")}, "design.psi.lower_deg"),
])
def test_bad_degrees_name_the_field(body, field):
    doc = _doc()
    doc["design"]["psi"] = body
    with pytest.raises(SpecError) as e:
        model_from_dict(doc)
    assert e.value.field == field
