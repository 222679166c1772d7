"""Every input export_mjcf cannot export is one ExportError line naming the entity or field.

Never a KeyError, IndexError, numpy error or a MuJoCo parse error later: a hand-built Model, a
hand-edited result file (a missing variable, a string, a NaN) or a mechanism MuJoCo cannot hold.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from natsynth.mjcf_export import ExportError, export_mjcf
from natsynth.mjcf_export.topology import MAX_DEPTH
from natsynth.synth.core.model import Model

POSE = {"A": [0.0, 0.0], "1": [1.0, 2.0], "2": [4.0, 3.0], "B": [5.0, 0.0]}


def fourbar(drive: bool = True) -> Model:
    """Crank A-1, coupler 1-2 (length a design variable), rocker 2-B; exactly assembled at POSE."""
    m = Model(2, ["1"], name="fourbar")
    m.point("A", fixed=POSE["A"])
    m.point("B", fixed=POSE["B"])
    m.point("1", initial=POSE["1"])
    m.point("2", initial=POSE["2"])
    m.design_variable("L12", float(np.linalg.norm(np.subtract(POSE["1"], POSE["2"]))))
    m.add("distance", points=["A", "1"], length=float(np.hypot(1.0, 2.0)), label="crank")
    m.add("distance", points=["1", "2"], length="L12", label="coupler")
    m.add("distance", points=["2", "B"], length=float(np.hypot(1.0, 3.0)), label="rocker")
    m.meta = {"body": [{"name": "crank", "points": ["A", "1"]}, {"name": "coupler", "points": ["1", "2"]},
                       {"name": "rocker", "points": ["2", "B"]}]}
    if drive:
        m.meta["drive"] = {"kind": "crank", "pivot": "A", "point": "1"}
    return m


DESIGN = {"L12": float(np.hypot(3.0, 1.0))}


def refused(model: Model, design: dict, pose: dict, *names: str, **kw) -> str:
    """The ExportError message; it must be one line, not absurdly long, and name every ``names``."""
    with pytest.raises(ExportError) as err:
        export_mjcf(model, design, pose, **kw)
    msg = str(err.value)
    assert "\n" not in msg and len(msg) < 400, msg
    for n in names:
        assert n in msg, msg
    return msg


def test_the_reference_exports() -> None:
    """The base case of every test below exports: each refusal is caused by its one change."""
    ET.fromstring(export_mjcf(fourbar(), DESIGN, POSE))


def test_constraint_between_bodies_is_refused() -> None:
    m = fourbar()
    m.add("cross2d", points=["A", "1", "B"], value=-10.0, label="between_bodies")  # holds at POSE
    msg = refused(m, DESIGN, POSE, "'between_bodies'", "no single [[body]]")
    assert "strict=False" in msg


def test_point_on_line_other_than_a_coordinate_slider_is_refused() -> None:
    m = fourbar(drive=False)
    m.point("C", fixed=[3.0, 6.0])  # on the line B-2 of the pose: 2 may slide along it
    m.add("cross2d", points=["B", "C", "2"], value=0.0, label="slide")
    refused(m, DESIGN, POSE, "'slide'", "point '2' on a line", "coordinate")


@pytest.mark.parametrize("where", ["pose", "design", "fixed"])
def test_non_finite_values_are_refused(where: str) -> None:
    m, design, pose = fourbar(), dict(DESIGN), copy.deepcopy(POSE)
    if where == "pose":
        pose["2"] = [float("nan"), 3.0]
        refused(m, design, pose, "point '2'", "finite")
    elif where == "design":
        design["L12"] = float("inf")
        refused(m, design, pose, "design variable 'L12'", "finite")
    else:
        del pose["B"]
        m.entities["B"].value = [5.0, float("inf")]
        refused(m, design, pose, "fixed point 'B'", "finite")


def test_pose_missing_an_entity_is_refused() -> None:
    refused(fourbar(), DESIGN, {k: v for k, v in POSE.items() if k != "2"}, "point '2'", "no coordinates")
    m = fourbar()
    m.vector("u", initial=[1.0, 0.0])
    m.add("unit", vector="u", label="u_unit")
    refused(m, DESIGN, POSE, "vector 'u'", "no coordinates")


def test_design_missing_wrong_or_unknown_variable_is_refused() -> None:
    refused(fourbar(), {}, POSE, "design variable 'L12'", "no value")
    refused(fourbar(), {"L12": "3.16"}, POSE, "design variable 'L12'", "expected a number")
    refused(fourbar(), {**DESIGN, "L99": 1.0}, POSE, "design variable 'L99'", "not in mechanism")
    held = fourbar()
    held.design["L12"].fixed = True  # a held variable may be left out: it has its value
    ET.fromstring(export_mjcf(held, {}, POSE))


def test_empty_model_is_refused() -> None:
    refused(Model(2, ["1"], name="nothing"), {}, {}, "'nothing'", "no points")


def test_bad_export_metadata_is_refused() -> None:
    m = fourbar()
    m.meta["drive"]["point"] = "Q"
    refused(m, DESIGN, POSE, "drive.point", "'Q'")
    m = fourbar()
    m.meta["output"] = [{"name": "path", "kind": "point", "point": "nowhere"}]
    refused(m, DESIGN, POSE, "output 'path'", "'nowhere'")
    m = fourbar()
    m.meta["wheel"] = {"centre": "1", "axis_point": "1"}
    refused(m, DESIGN, POSE, "wheel", "coincide")


def test_bad_pose_shapes_are_refused() -> None:
    refused(fourbar(), DESIGN, {**POSE, "1": [1.0, 2.0, 3.0]}, "point '1'", "2 finite coordinates")
    refused(fourbar(), DESIGN, {**POSE, "1": "1 2"}, "point '1'")
    refused(fourbar(), DESIGN, {**POSE, "1": [1.0, "2"]}, "point '1'", "expected a number")


def test_too_deep_a_tree_is_refused() -> None:
    """A serial chain deeper than MuJoCo's XML parser nests: refused before writing, not a parse error."""
    n = MAX_DEPTH + 1
    m = Model(2, ["1"], name="chain")
    m.point("p0", fixed=[0.0, 0.0])
    pose = {"p0": [0.0, 0.0]}
    for i in range(1, n + 1):
        pose[f"p{i}"] = [float(i), 0.0]
        m.point(f"p{i}", initial=pose[f"p{i}"])
    m.meta = {"body": [{"name": f"b{i}", "points": [f"p{i}", f"p{i + 1}"]} for i in range(n)]}
    refused(m, {}, pose, f"{n} bodies deep", str(MAX_DEPTH))
    m.meta["body"] = m.meta["body"][:MAX_DEPTH]
    m.meta["body"].append({"name": "tip", "points": ["p0", f"p{n}"]})  # the last point hangs from ground
    assert mujoco.MjModel.from_xml_string(export_mjcf(m, {}, pose)).nbody == MAX_DEPTH + 2  # the limit loads


def test_long_names_stay_short_in_messages_and_whole_in_the_file() -> None:
    """A 100,000-character name: the message quotes a prefix; the file holds it whole (linear work)."""
    long = "x" * 100_000
    m = fourbar()
    m.name = long
    m.meta["body"][1]["name"] = long
    xml = export_mjcf(m, DESIGN, POSE)
    assert f'<body name="{long}"' in xml
    refused(m, {}, POSE, "'L12'")  # the mechanism name is not in this message at all
    refused(Model(2, ["1"], name=long), {}, {}, "100000 characters")


def test_bad_options_and_huge_coordinates_are_refused() -> None:
    refused(fourbar(), DESIGN, POSE, "pose_correction", pose_correction=float("nan"))
    refused(fourbar(), DESIGN, POSE, "drive_range", drive_range=(0.0, float("inf")))
    refused(fourbar(), DESIGN, POSE, "rods", rods="tendon")
    refused(fourbar(), DESIGN, {**POSE, "2": [4.0, 1e300]}, "point '2'", "out of range")


def test_an_unforeseen_failure_inside_is_still_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    """The safety net: a bug below the checks surfaces as one ExportError line, the cause kept for --debug."""
    def broken(*args, **kwargs):
        raise IndexError("list index out of range\nsecond line \x07")

    monkeypatch.setattr("natsynth.mjcf_export.export.plan", broken)
    with pytest.raises(ExportError) as err:
        export_mjcf(fourbar(), DESIGN, POSE)
    assert "\n" not in str(err.value) and "\x07" not in str(err.value)
    assert "unexpected IndexError" in str(err.value) and isinstance(err.value.__cause__, IndexError)


def test_a_body_whose_points_coincide_is_one_line_naming_them() -> None:
    # MuJoCo refuses a capsule shorter than 1e-7 ("fromto points too close in geom"): an exit 3
    # from the CLI once; the body is named instead, with its points
    pose = {**POSE, "2": list(POSE["1"])}
    msg = refused(fourbar(), DESIGN, pose, "[[body]] 'coupler'", "'1' and '2' coincide", check_pose=False)
    assert "(0 apart)" in msg


def test_two_close_points_of_a_longer_body_get_no_capsule_mujoco_refuses() -> None:
    from natsynth.mjcf_export.writer import MIN_FROMTO

    m = fourbar()
    near = list(np.asarray(POSE["2"], float) + [MIN_FROMTO / 2, 0.0])
    m.point("3", initial=near)
    m.add("distance", points=["2", "3"], length=MIN_FROMTO / 2, label="tag")
    m.meta["body"][1]["points"] = ["1", "2", "3"]
    mujoco.MjModel.from_xml_string(export_mjcf(m, DESIGN, {**POSE, "3": near}, check_pose=False))


def test_cli_export_errors_offer_no_python_keyword() -> None:
    from natsynth.errorpath import describe

    m = fourbar()
    m.add("cross2d", points=["A", "1", "B"], value=-10.0, label="between_bodies")
    with pytest.raises(ExportError) as e:
        export_mjcf(m, DESIGN, POSE)
    assert "strict=False" in str(e.value) and "strict=False" in e.value.api
    assert "strict=False" not in e.value.reason and "[[body]]" in e.value.reason
    line, code = describe(e.value)
    assert code == 2 and "export: " in line and "strict=False" not in line
    with pytest.raises(ExportError) as e:
        export_mjcf(fourbar(), DESIGN, {**POSE, "1": [1.5, 2.5]})   # does not assemble
    assert "check_pose=False" in e.value.api and "check_pose=False" not in describe(e.value)[0]
