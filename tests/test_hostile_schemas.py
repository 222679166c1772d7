"""Issue 23's hostile corpus, item 3: the schemas of hardpoint tables and tune tasks
(synth/suspension/schema.py), field by field and fuzzed, and docs/hardpoints.md kept equal to them.
Each case is one SpecError naming the field (the CLI's one line and exit 2), never exit 3.
"""

from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hostile import DW, EX, ML, ROOT, TASK, one_line
from natsynth.synth.core.errors import SpecError
from natsynth.synth.suspension.hardpoints import hardpoints_from_dict, load_hardpoints
from natsynth.synth.suspension.schema import available_metrics
from natsynth.synth.suspension.tuning import load_task

from natsynth.cli import main


# ---- item 3: the hardpoint table schema ------------------------------------------------------------
def _dw() -> dict:
    return tomllib.loads(DW.read_text())


def _with(doc: dict, path: str, value) -> dict:
    """``doc`` with ``value`` at dotted ``path`` (``None`` deletes)."""
    d = copy.deepcopy(doc)
    *head, last = path.split(".")
    t = d
    for k in head:
        t = t.setdefault(k, {})
    if value is None:
        t.pop(last, None)
    else:
        t[last] = value
    return d


HARDPOINT_CASES = [
    ("mirror", "yes", "mirror"), ("mirror", 1, "mirror"), ("units", "cm", "units"), ("side", "up", "side"),
    ("architecture", 1, "architecture"), ("architecture", "de_dion", "architecture"),
    ("architecture", None, "architecture"), ("mirorr", True, "mirorr"), ("name", 1, "name"), ("name", "", "name"),
    ("name", "n" * 201, "name"), ("description", 3, "description"), ("source", ["a"], "source"),
    ("hardpoints", 1, "hardpoints"), ("hardpoints", None, "hardpoints"),
    ("hardpoints.trackrod_inboard", [1, 2], "hardpoints.trackrod_inboard"),
    ("hardpoints.trackrod_inboard", [1, 2, "a"], "hardpoints.trackrod_inboard[2]"),
    ("hardpoints.trackrod_inboard", [1, 2, True], "hardpoints.trackrod_inboard[2]"),
    ("hardpoints.trackrod_inboard", [1, 2, 1e300], "hardpoints.trackrod_inboard[2]"),
    ("hardpoints.trackrod_inboard", None, "hardpoints.trackrod_inboard"),
    ("hardpoints.strut_top", [0, 0, 0], "hardpoints.strut_top"),
    ("hardpoints.wheel_centre", [0, 0, 0], "hardpoints.wheel_centre"),
    ("hardpoints.bad\nname", [0, 0, 0], "hardpoints.bad\nname"),
    ("spin_axis", None, "spin_axis"), ("spin_axis", "x", "spin_axis"),
    ("spin_axis.centre", [0, 950, 313], "spin_axis"), ("spin_axis.middle", [0, 0, 0], "spin_axis.middle"),
    ("spin_axis.inboard", None, "spin_axis.inboard"), ("spin_axis.outboard", [-20, 700, 308], "spin_axis.outboard"),
    ("tyre", None, "tyre"), ("tyre.radius", 313.6, "tyre"), ("tyre.width", 200, "tyre.width"),
    ("tyre.size", 270, "tyre.size"), ("tyre.size", "big", "tyre.size"),
    ("steering", "held", "steering"), ("steering.rack", "swept", "steering.rack"),
    ("steering.column", 1, "steering.column"),
    ("damper", {"top": "trackrod_inboard", "bottom": "trackrod_inboard"}, "damper.bottom"),
    ("damper", {"top": "trackrod_inboard"}, "damper"),
    ("damper", {"top": "trackrod_inboard", "bottom": "nowhere"}, "damper.bottom"),
    ("damper", {"top": "trackrod_inboard", "bottom": "trackrod_outboard", "rate": 3}, "damper.rate"),
    ("vehicle", {"mass": 1200}, "vehicle.mass"),
    ("vehicle", {"brake_front_fraction": 1.5}, "vehicle.brake_front_fraction"),
    ("vehicle", {"wheelbase": -1}, "vehicle.wheelbase"), ("vehicle", {"wheelbase": 1e9}, "vehicle.wheelbase"),
    ("vehicle", {"axle": "middle"}, "vehicle.axle"), ("vehicle", {"cg_height": "low"}, "vehicle.cg_height"),
]


@pytest.mark.parametrize("path, value, field", HARDPOINT_CASES,
                         ids=[f"{c[0]}={c[1]!r}"[:60] for c in HARDPOINT_CASES])
def test_hardpoint_table_schema(path, value, field):
    doc = _dw()
    if path == "tyre.radius":  # a radius beside the file's size: two tyres
        doc["tyre"]["radius"] = value
    else:
        doc = _with(doc, path, value)
    with pytest.raises(SpecError) as e:
        hardpoints_from_dict(doc)
    assert e.value.field == field, str(e.value)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("radius, ok", [(313.6, True), (0, False), (-1, False), ("313", False), (1e5, False)])
def test_tyre_radius_type_and_range(radius, ok):
    doc = _with(_dw(), "tyre", {"radius": radius})
    if ok:
        assert hardpoints_from_dict(doc).tyre_radius == pytest.approx(radius / 1000)
    else:
        with pytest.raises(SpecError, match="tyre.radius"):
            hardpoints_from_dict(doc)


def test_mirror_true_mirrors_and_a_typo_is_an_error_not_the_unmirrored_corner(tmp_path, capsys):
    assert hardpoints_from_dict(_with(_dw(), "mirror", True)).side == "right"
    f = tmp_path / "hp.toml"
    f.write_text(DW.read_text().replace('side = "left"', 'side = "left"\nmirror = "yes"'))
    rc = main(["analyze", str(f), "--travel", "-10", "10", "--steps", "3", "--out", str(tmp_path / "o")])
    one_line(rc, capsys.readouterr().err, "hp.toml: mirror: expected true or false, got 'yes'")


# ---- item 3: the tune task schema ------------------------------------------------------------------
def _task(tmp: Path, text: str) -> Path:
    f = tmp / "t.toml"
    f.write_text(f"hardpoints = {json.dumps(str(DW))}\n" + text)
    return f


VAR = '[[variable]]\npoint = "trackrod_inboard"\naxes = "xyz"\nbound_mm = 40\n'
TGT = '[[target]]\nmetric = "toe_deg"\ntravel_mm = [-80, 80]\nsteps = 17\nvalue = 0.0\ntolerance = 0.02\n'
TASK_CASES = [
    (VAR.replace("bound_mm", "bound") + TGT, "variable[0].bound"),
    ("seed = 3\n" + VAR + TGT, "seed"), (TGT, "variable"), ("variable = []\n" + TGT, "variable"),
    ("variable = [1]\n" + TGT, "variable[0]"), (VAR, "target"),
    (VAR.replace('"trackrod_inboard"', '"trackrod_inbord"') + TGT, "variable[0].point"),
    (VAR.replace('"trackrod_inboard"', '"wheel_centre"') + TGT, "variable[0].point"),
    (VAR.replace('"trackrod_inboard"', "3") + TGT, "variable[0].point"),
    (VAR.replace('point = "trackrod_inboard"\n', "") + TGT, "variable[0].point"),
    (VAR.replace('"xyz"', '"xq"') + TGT, "variable[0].axes"), (VAR.replace('"xyz"', '""') + TGT, "variable[0].axes"),
    (VAR.replace('"xyz"', '"xx"') + TGT, "variable[0].axes"), (VAR.replace('"xyz"', "1") + TGT, "variable[0].axes"),
    (VAR.replace("40", "0") + TGT, "variable[0].bound_mm"), (VAR.replace("40", "-5") + TGT, "variable[0].bound_mm"),
    (VAR.replace("40", '"40"') + TGT, "variable[0].bound_mm"), (VAR.replace("40", "1e9") + TGT, "variable[0].bound_mm"),
    (VAR.replace("40", "nan") + TGT, "variable[0].bound_mm"),
    (VAR + VAR.replace('"xyz"', '"z"') + TGT, "variable[1].axes"),
    (VAR + TGT.replace('"toe_deg"', '"toe"'), "target[0].metric"),
    (VAR + TGT.replace('"toe_deg"', '"anti_dive_pct"'), "target[0].metric"),
    (VAR + TGT.replace('"toe_deg"', "1"), "target[0].metric"),
    (VAR + TGT.replace('metric = "toe_deg"\n', ""), "target[0].metric"),
    (VAR + TGT.replace("[-80, 80]", "[1]"), "target[0].travel_mm"),
    (VAR + TGT.replace("[-80, 80]", "[1, 2, 3]"), "target[0].travel_mm"),
    (VAR + TGT.replace("[-80, 80]", '["a", 1]'), "target[0].travel_mm[0]"),
    (VAR + TGT.replace("[-80, 80]", "[-1e9, 1]"), "target[0].travel_mm[0]"),
    (VAR + TGT.replace("[-80, 80]", "[-80, inf]"), "target[0].travel_mm[1]"),
    (VAR + TGT.replace("steps = 17", "steps = 0"), "target[0].steps"),
    (VAR + TGT.replace("steps = 17", "steps = 1.5"), "target[0].steps"),
    (VAR + TGT.replace("steps = 17", 'steps = "17"'), "target[0].steps"),
    (VAR + TGT.replace("steps = 17", "steps = 1000000"), "target[0].steps"),
    (VAR + TGT.replace("steps = 17", "steps = 1"), "target[0].steps"),
    (VAR + TGT.replace("[-80, 80]", "[30, 30]"), "target[0].steps"),
    (VAR + TGT.replace("value = 0.0", 'value = "0"'), "target[0].value"),
    (VAR + TGT.replace("tolerance = 0.02", "tolerance = -1"), "target[0].tolerance"),
    (VAR + TGT + "weight = 0\n", "target[0].weight"), (VAR + TGT + "weight = -1\n", "target[0].weight"),
    (VAR + TGT + "tolerence = 0.1\n", "target[0].tolerence"),
    (VAR + TGT + "[minimum_change]\nwieght = 1\n", "minimum_change.wieght"),
    (VAR + TGT + "[minimum_change]\nweight = -1\n", "minimum_change.weight"),
    ("minimum_change = 1\n" + VAR + TGT, "minimum_change"),
]


@pytest.mark.parametrize("text, field", TASK_CASES, ids=[f"{i}-{c[1]}" for i, c in enumerate(TASK_CASES)])
def test_tune_task_schema(tmp_path, text, field):
    f = _task(tmp_path, text)
    with pytest.raises(SpecError) as e:
        load_task(f)
    assert e.value.field == field and e.value.file == str(f), str(e.value)


@pytest.mark.parametrize("hardpoints, field", [("1", "hardpoints"), ('""', "hardpoints"), (None, "hardpoints")])
def test_tune_task_hardpoints_key(tmp_path, hardpoints, field):
    f = tmp_path / "t.toml"
    f.write_text((f"hardpoints = {hardpoints}\n" if hardpoints else "") + VAR + TGT)
    with pytest.raises(SpecError) as e:
        load_task(f)
    assert e.value.field == field


def test_a_misspelt_bound_is_an_error_before_any_synthesis(tmp_path, capsys):
    """`bound = 1` used to be ignored: the 20 mm default applied and the run passed having moved a
    point 20 mm."""
    rc = main(["tune", str(_task(tmp_path, VAR.replace("bound_mm = 40", "bound = 1") + TGT)),
               "--out", str(tmp_path / "o")])
    one_line(rc, capsys.readouterr().err, "variable[0].bound: unknown field")
    assert not (tmp_path / "o").exists()


def test_the_bundled_tasks_still_load():
    for f in ("double_wishbone_bump_steer", "macpherson_bump_steer", "macpherson_camber_gain"):
        t = load_task(EX / f"{f}.toml")
        assert t.variables and t.targets


@pytest.mark.parametrize("vehicle", [None, {"axle": "front", "wheelbase": 2600, "cg_height": 500,
                                            "brake_front_fraction": 0.6},
                                     {"axle": "rear", "wheelbase": 2600, "cg_height": 500,
                                      "drive_rear_fraction": 1.0}])
@pytest.mark.parametrize("hp", [DW, ML])
def test_the_metrics_a_target_may_name_are_the_columns_of_the_corner(hp, vehicle):
    from natsynth.synth.suspension.metrics import solver_curves

    doc = tomllib.loads(hp.read_text())
    if vehicle:
        doc["vehicle"] = vehicle
    h = hardpoints_from_dict(doc)
    assert sorted(available_metrics(h)) == sorted(solver_curves(h, np.array([0.0])))


# ---- docs/hardpoints.md is the schema's documentation -------------------------------------------
def _doc_blocks() -> list[str]:
    import re

    return re.findall(r"```toml\n(.*?)```", (ROOT / "docs" / "hardpoints.md").read_text(encoding="utf-8"), re.S)


def test_every_key_of_both_schemas_is_documented_and_every_documented_key_exists():
    from natsynth.synth.suspension import schema as hs

    text = (ROOT / "docs" / "hardpoints.md").read_text(encoding="utf-8")
    for schema in (hs.TOP, hs.SPIN_AXIS, hs.TYRE, hs.STEERING, hs.DAMPER, hs.VEHICLE, hs.TASK, hs.VARIABLE,
                   hs.TARGET, hs.MINIMUM_CHANGE):
        for key in schema:
            assert any(f in text for f in (f"{key} = ", f"`{key}`", f"[{key}]")), key
    # the reference table is the page's first block, the reference task the first that starts with its key
    reference, task = _doc_blocks()[0], next(b for b in _doc_blocks() if b.startswith("hardpoints = "))
    hs.check_sections(tomllib.loads(reference))  # every key of the reference block is one the schema has
    hs.check_task(tomllib.loads(task))


def test_the_documented_example_loads(tmp_path):
    import re

    for block in _doc_blocks():   # the example files: blocks headed "# NAME.toml"
        m = re.match(r"# ([\w.-]+\.toml)\b", block)
        if m:
            (tmp_path / m.group(1)).write_text(block)
    h = load_hardpoints(tmp_path / "corner.toml")
    t = load_task(tmp_path / "toe.toml")
    assert h.name == "my_front_corner" and len(t.variables) == 4 and t.targets[0]["metric"] == "toe_deg"


# ---- fuzz: any value anywhere in a table or a task is a Hardpoints / task or a SpecError ---------
def _values():
    from hypothesis import strategies as st

    scalars = st.one_of(st.none(), st.booleans(), st.integers(-2**60, 2**60), st.floats(allow_nan=True),
                        st.text(max_size=8), st.sampled_from(["left", "right", "mm", "m", "held", "xyz", "toe_deg"]))
    return st.recursive(scalars, lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=6), c,
                                                                                       max_size=3), max_leaves=8)


def _paths(doc: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in doc.items():
        out.append(prefix + k)
        if isinstance(v, dict):
            out += _paths(v, prefix + k + ".")
    return out


def test_fuzz_hardpoint_tables_give_a_corner_or_a_spec_error():
    from hypothesis import given, settings
    from hypothesis import strategies as st

    base = tomllib.loads(ML.read_text())
    paths = _paths(base) + ["mirror", "vehicle.axle", "vehicle.wheelbase", "spin_axis.centre", "tyre.radius"]

    @settings(max_examples=150, deadline=None, derandomize=True)
    @given(st.sampled_from(paths), _values())
    def one(path, value):
        try:
            hardpoints_from_dict(_with(base, path, value))
        except SpecError as e:
            assert "\n" not in str(e)
    one()


def test_fuzz_tune_tasks_give_a_task_or_a_spec_error(tmp_path):
    from hypothesis import given, settings
    from hypothesis import strategies as st

    base = tomllib.loads(TASK.read_text())
    base["hardpoints"] = str(DW)
    fields = ["point", "axes", "bound_mm", "metric", "travel_mm", "steps", "value", "tolerance", "weight", "bound"]

    @settings(max_examples=100, deadline=None, derandomize=True)
    @given(st.sampled_from(["variable", "target", "minimum_change"]), st.sampled_from(fields), _values())
    def one(table, key, value):
        doc = copy.deepcopy(base)
        entry = doc[table][0] if isinstance(doc[table], list) else doc[table]
        entry[key] = value
        try:
            text = tomli_w.dumps({k: v for k, v in doc.items()})
        except (TypeError, ValueError):  # None, or a key TOML cannot hold: not a file anyone can write
            return
        f = tmp_path / "fuzz.toml"
        f.write_text(text)
        try:
            load_task(f)
        except SpecError as e:
            assert "\n" not in str(e) and e.file
    one()
