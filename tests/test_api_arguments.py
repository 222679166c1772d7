"""The Python API's entry points under wrong types, None, strings for numbers and wrong shapes:
each raises the documented error of its library naming the field (README, "Python"):
SpecError (natsynth.synth: Model, synthesize, homotopy_solutions), ExportError (export_mjcf),
ModelError (natsynth.validate.sweep) — never AttributeError / IndexError / TypeError from deep
inside. Numpy arrays and scalars of the right shape are accepted where a list or a number is.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from natsynth.mjcf_export import export_mjcf
from natsynth.mjcf_export.errors import ExportError
from natsynth.synth import Model, SpecError
from natsynth.synth.core.problem import Problem
from natsynth.synth.synthesis import synthesize
from natsynth.validate import sweep
from natsynth.validate.model import ModelError

from natsynth.export_pose import export_assembled


def fourbar() -> Model:
    """Example 1 built in code: the one in tests/test_python_api.py."""
    from test_python_api import fourbar_in_code

    return fourbar_in_code()


def _compiled_with(**fields):
    m = fourbar()
    m.add("distance", **fields)
    Problem.from_model(m)


SYNTH = [  # (id, call, field named in the message)
    ("dim_float", lambda: Model(dim=2.0, precision_points=["1"]), "mechanism.dim"),
    ("dim_str", lambda: Model(dim="2", precision_points=["1"]), "mechanism.dim"),
    ("pps_none", lambda: Model(dim=2, precision_points=None), "mechanism.precision_points"),
    ("pps_int", lambda: Model(dim=2, precision_points=5), "mechanism.precision_points"),
    ("pps_str", lambda: Model(dim=2, precision_points="12345"), "mechanism.precision_points"),
    ("fixed_str", lambda: fourbar().point("C", fixed="1,2"), "points.C.fixed"),
    ("fixed_2d_array", lambda: fourbar().point("C", fixed=np.zeros((2, 1))), "points.C.fixed"),
    ("initial_str_numbers", lambda: fourbar().point("C", initial=["1", "2"]), "points.C.initial[0]"),
    ("initial_none_entry", lambda: fourbar().point("C", initial=[1.0, None]), "points.C.initial[1]"),
    ("initial_2d_array", lambda: fourbar().point("C", initial=np.ones((2, 2))), "points.C.initial"),
    ("initial_wrong_length_array", lambda: fourbar().point("C", initial=np.ones(3)), "points.C.initial"),
    ("initial_bool_array", lambda: fourbar().point("C", initial=np.array([True, False])), "points.C.initial[0]"),
    ("prescribed_str", lambda: fourbar().point("C", prescribed="x"), "points.C.prescribed"),
    ("design_value_str", lambda: fourbar().design_variable("Z", "1.0"), "design.Z.value"),
    ("design_value_none", lambda: fourbar().design_variable("Z", None), "design.Z.value"),
    ("design_value_vector", lambda: fourbar().design_variable("Z", np.array([1.0])), "design.Z.value"),
    ("design_fixed_str", lambda: fourbar().design_variable("Z", 1.0, fixed="yes"), "design.Z.fixed"),
    ("add_kind_none", lambda: fourbar().add(None, points=["A", "1"]), "constraint[6].kind"),
    ("add_label_int", lambda: fourbar().add("distance", points=["A", "1"], length="L1A", label=5),
     "constraint[6].label"),
    ("add_at_str", lambda: fourbar().add("distance", points=["A", "1"], length="L1A", at="1"), "constraint[6].at"),
    ("add_points_none", lambda: _compiled_with(points=None, length="L1A"), "constraint[6].points"),
    ("add_length_list", lambda: _compiled_with(points=["A", "1"], length=[1.0]), "constraint[6].length"),
    ("with_design_list", lambda: fourbar().with_design([1, 2]), "design"),
    ("with_design_str_value", lambda: fourbar().with_design({"L1A": "x"}), "design.L1A.value"),
    ("synthesize_none", lambda: synthesize(None), "synthesize.model"),
    ("synthesize_path", lambda: synthesize("examples/fourbar_path.toml"), "synthesize.model"),
    ("synthesize_max_iter_str", lambda: synthesize(fourbar(), max_iter="10"), "synthesize.max_iter"),
    ("synthesize_step_fraction_str", lambda: synthesize(fourbar(), step_fraction="0.1"),
     "synthesize.step_fraction"),
    ("synthesize_max_iter_negative", lambda: synthesize(fourbar(), max_iter=-1), "synthesize.max_iter"),
]


@pytest.mark.parametrize("call, field", [c[1:] for c in SYNTH], ids=[c[0] for c in SYNTH])
def test_synth_entry_points_raise_spec_error_naming_the_field(call, field):
    with pytest.raises(SpecError) as e:
        call()
    assert e.value.field == field, str(e.value)


def test_homotopy_entry_point_raises_spec_error_naming_the_field():
    from natsynth.synth.homotopy import homotopy_solutions

    for kwargs, field in (({"workers": 10**6}, "workers"), ({"workers": 2.0}, "workers"),
                          ({"max_paths": "20000"}, "max_paths"), ({"gamma_seed": -1}, "gamma_seed")):
        with pytest.raises(SpecError) as e:
            homotopy_solutions(fourbar(), **kwargs)
        assert e.value.field == field
    with pytest.raises(SpecError) as e:
        homotopy_solutions("examples/fourbar_path.toml")
    assert e.value.field == "homotopy.model"


def test_numpy_arrays_and_scalars_of_the_right_shape_are_accepted():
    m = Model(dim=np.int64(2), precision_points=np.array(["1", "2"]))
    m.point("A", fixed=np.array([0.0, 0.0]))
    m.point("B", fixed=(np.float32(10.0), np.int32(0)))
    m.point("1", initial=np.array([3, 10]))                       # an integer array
    m.point("P", prescribed={"1": np.array([4.0, 8.0]), "2": np.array([4.5, 10.0])})
    m.design_variable("L", np.float64(10.44), lower=np.array(0.0), fixed=np.bool_(False))
    m.add("distance", points=np.array(["A", "1"]), length="L", weight=np.float64(1.0), at=("1", "2"))
    assert m.entities["1"].initial["2"].tolist() == [3.0, 10.0]
    assert isinstance(m.design["L"].value, float) and m.design["L"].fixed is False
    Problem.from_model(m)


@pytest.fixture(scope="module")
def solved():
    from natsynth.synth import load_spec

    m = load_spec(Path(__file__).resolve().parent.parent / "examples" / "fourbar_path.toml")
    r = synthesize(m)
    return m, r.design, r.coordinates["1"]


EXPORT = [
    ("model_none", lambda m, d, p: export_mjcf(None, d, p), "model"),
    ("model_path", lambda m, d, p: export_mjcf("examples/fourbar_path.toml", d, p), "model"),
    ("design_list", lambda m, d, p: export_mjcf(m, [1.0, 2.0], p), "design"),
    ("design_str_value", lambda m, d, p: export_mjcf(m, {**d, "L1A": "10"}, p), "L1A"),
    ("pose_none", lambda m, d, p: export_mjcf(m, d, None), "pose"),
    ("pose_str_coordinate", lambda m, d, p: export_mjcf(m, d, {**p, "1": ["1", "2"]}), "point '1'"),
    ("drive_range_str", lambda m, d, p: export_mjcf(m, d, p, drive_range="0 1"), "drive_range"),
    ("pose_correction_str", lambda m, d, p: export_mjcf(m, d, p, pose_correction="0.1"), "pose_correction"),
    ("max_correction_str", lambda m, d, p: export_assembled(m, d, p, max_correction="0.1"), "max_correction"),
]


@pytest.mark.parametrize("call, field", [c[1:] for c in EXPORT], ids=[c[0] for c in EXPORT])
def test_export_mjcf_raises_export_error_naming_the_field(call, field, solved):
    with pytest.raises(ExportError, match=field):
        call(*solved)


def test_export_mjcf_takes_numpy_design_and_pose(solved):
    m, d, p = solved
    text = export_mjcf(m, {k: np.float64(v) for k, v in d.items()}, {k: np.asarray(v) for k, v in p.items()},
                       drive_range=np.array([0.0, 0.5]))
    assert text.startswith("<")


SWEEP = [
    ("model_int", {"model": 3}, "model"),
    ("model_none", {"model": None}, "model"),
    ("drive_int", {"drive": 3}, "drive"),
    ("sites_str", {"sites": "1"}, "sites"),
    ("values_str", {"values": "1 2"}, "values"),
    ("points_str", {"points": "5"}, "points"),
]


@pytest.mark.parametrize("kwargs, field", [c[1:] for c in SWEEP], ids=[c[0] for c in SWEEP])
def test_validate_sweep_raises_model_error_naming_the_argument(kwargs, field, solved, tmp_path):
    m, d, p = solved
    xml = tmp_path / "m.xml"
    xml.write_text(export_mjcf(m, d, p, drive_range=(0.0, 0.5)))
    kwargs = {"model": str(xml), **kwargs}
    with pytest.raises(ModelError, match=field):
        sweep(kwargs.pop("model"), **kwargs)
