"""Issue 23's hostile corpus (items 2-4): every input kind through the one reader, the schemas of
hardpoint tables and tune tasks, the TOML writer and the CSV column names on hostile names, and the
sweep options of analyze. Each case is one line and exit 2 (or a clean SpecError naming the field),
never a hang, a traceback or exit 3.
"""

from __future__ import annotations

import ast
import copy
import csv
import io
import json
import os
import resource
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from natsynth.synth.errors import SpecError
from natsynth.synth.hardpoint_schema import available_metrics
from natsynth.synth.hardpoint_synthesis import load_task
from natsynth.synth.hardpoints import hardpoints_from_dict, load_hardpoints, to_toml
from natsynth.validate.tables import column_name, read_sidecar, table_text

from natsynth import files
from natsynth.cli import main

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples" / "suspensions"
DW = EX / "double_wishbone.toml"
ML = EX / "multilink.toml"
TASK = EX / "double_wishbone_bump_steer.toml"
GOLDEN_MODEL = ROOT / "tests" / "golden" / "five_link_original.xml"


@pytest.fixture(autouse=True)
def _no_hang():
    """A reader that blocks on a FIFO fails the case after 20 s instead of hanging the suite."""
    def boom(*_):
        raise TimeoutError("the input blocked (a FIFO read without O_NONBLOCK?)")
    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(20)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def _one_line(rc: int, err: str, *says: str) -> None:
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("natsynth: error: "), err
    assert "Traceback" not in err and "internal error" not in err
    for s in says:
        assert s in lines[0], (s, lines[0])


# ---- item 2: one reader for every input kind -------------------------------------------------------
def _special(tmp: Path, kind: str) -> str:
    if kind == "fifo":
        os.mkfifo(tmp / "fifo")
        return str(tmp / "fifo")
    if kind == "directory":
        (tmp / "dir").mkdir()
        return str(tmp / "dir")
    if kind == "loop":
        os.symlink(tmp / "loop2", tmp / "loop")
        os.symlink(tmp / "loop", tmp / "loop2")
        return str(tmp / "loop")
    if kind == "missing":
        return str(tmp / "missing.toml")
    if kind == "huge":
        with open(tmp / "huge.toml", "wb") as fh:
            fh.truncate(300 * 2**20)  # sparse: above every cap, no disk, never read
        return str(tmp / "huge.toml")
    if kind == "dev_null":
        return "/dev/null"
    raise AssertionError(kind)


SPECIALS = {"fifo": "not a regular file", "directory": "is a directory", "loop": "symlink loop",
            "missing": "file not found", "huge": "more than the", "dev_null": "not a regular file"}


def _task_naming(tmp: Path, hardpoints: str) -> str:
    t = tmp / "task.toml"
    t.write_text(TASK.read_text().replace('"double_wishbone.toml"', json.dumps(hardpoints)))
    return str(t)


def _argv(kind: str, path: str, tmp: Path) -> list[str]:
    out = str(tmp / "out")
    return {"spec": ["synthesize", path],
            "hardpoints": ["analyze", path, "--travel", "-10", "10", "--steps", "3", "--out", out],
            "task": ["tune", path, "--out", out],
            "task_hardpoints": ["tune", _task_naming(tmp, path), "--out", out],
            "result": ["export", path, "-o", str(tmp / "m.xml")],
            "model": ["validate", path],
            "golden": ["regress", str(GOLDEN_MODEL), path]}[kind]


@pytest.mark.parametrize("special", sorted(SPECIALS))
@pytest.mark.parametrize("kind", ["spec", "hardpoints", "task", "task_hardpoints", "result", "model", "golden"])
def test_every_input_kind_is_read_by_the_one_reader(tmp_path, capsys, kind, special):
    path = _special(tmp_path, special)
    rc = main(_argv(kind, path, tmp_path))
    _one_line(rc, capsys.readouterr().err, SPECIALS[special])


@pytest.mark.parametrize("kind", ["hardpoints", "task", "task_hardpoints"])
def test_dev_zero_is_refused_without_reading_it(tmp_path, kind):
    """In a fresh interpreter with 3 GB of address space: a reader that reads /dev/zero runs out
    of memory (exit 3) instead of refusing it."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))
    p = subprocess.run([sys.executable, "-m", "natsynth.cli", *_argv(kind, "/dev/zero", tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60, preexec_fn=limit, stdin=subprocess.DEVNULL)
    _one_line(p.returncode, p.stderr, "/dev/zero", "not a regular file")


BAD_TOML = {"syntax": (b"architecture = \n", "syntax error"), "latin1": (b"name = \"caf\xe9\"\n", "not UTF-8"),
            "empty": (b"\n\n", "is empty"), "deep": (b"a = " + b"[" * 5000 + b"]" * 5000 + b"\n", "nest"),
            "bigint": (b"x = " + b"9" * 400 + b"\n", "out of range"), "nan": (b"x = nan\n", "must be finite")}


@pytest.mark.parametrize("case", sorted(BAD_TOML))
@pytest.mark.parametrize("kind", ["hardpoints", "task", "task_hardpoints"])
def test_a_table_or_task_that_is_not_usable_toml_is_one_line(tmp_path, capsys, kind, case):
    raw, says = BAD_TOML[case]
    f = tmp_path / "bad.toml"
    f.write_bytes(raw)
    rc = main(_argv(kind, str(f), tmp_path))
    _one_line(rc, capsys.readouterr().err, "bad.toml", says)


def test_a_big_hardpoint_table_is_refused_by_its_size_not_read_whole(tmp_path, capsys):
    f = tmp_path / "big.toml"
    f.write_text(DW.read_text() + "# " + "x" * (5 * 2**20) + "\n")
    rc = main(_argv("hardpoints", str(f), tmp_path))
    _one_line(rc, capsys.readouterr().err, "big.toml", "more than the 4 MiB accepted")


def test_the_reader_refuses_a_nul_in_the_path_and_bad_utf8(tmp_path):
    with pytest.raises(files.FileRefused, match="not a usable file path"):
        files.read_regular_file("a\x00b")
    (tmp_path / "latin1.csv").write_bytes(b"caf\xe9\n")
    with pytest.raises(files.FileRefused, match="not UTF-8"):
        files.read_text(tmp_path / "latin1.csv")


def test_a_sidecar_that_is_a_fifo_is_no_sidecar(tmp_path):
    os.mkfifo(tmp_path / "c.csv.json")
    assert read_sidecar(tmp_path / "c.csv") is None


# a start set of natsynth homotopy --start (read without bertini2: the reader and its checks)
def _start(tmp: Path, **arrays) -> Path:
    good = {"p": np.zeros(2, complex), "x": np.zeros((3, 4), complex), "params": np.array([4, 5]),
            "R": np.eye(2), "names": np.array(["a", "b"]), "loops": 1, "history": np.array([3]), "n_paths": 3}
    f = tmp / "start.npz"
    np.savez(f, **{k: v for k, v in {**good, **arrays}.items() if v is not None})
    return f


@pytest.mark.parametrize("case, says", [
    ("garbage", "not a natsynth start set"), ("fifo", "not a regular file"), ("no_x", "no array x"),
    ("x_1d", "x must be finite"), ("x_nan", "x must be finite"), ("pickled", "not a natsynth start set")])
def test_start_sets_are_read_by_the_one_reader_and_checked(tmp_path, case, says):
    from natsynth.synth.homotopy.parameter import StartSet

    if case == "garbage":
        f = tmp_path / "start.npz"
        f.write_bytes(b"PK\x03\x04 not really a zip")
    elif case == "fifo":
        f = Path(_special(tmp_path, "fifo"))
    elif case == "pickled":
        f = _start(tmp_path, names=np.array([{"a": 1}], dtype=object))
    else:
        f = _start(tmp_path, **{"no_x": {"x": None}, "x_1d": {"x": np.zeros(3, complex)},
                                "x_nan": {"x": np.full((2, 4), np.nan, complex)}}[case])
    with pytest.raises(ValueError, match=says):
        StartSet.load(f)


def test_a_start_set_of_another_system_is_refused():
    from natsynth.synth.homotopy.parameter import StartSet

    s = StartSet(np.zeros(2, complex), np.zeros((3, 4), complex), [4, 5], np.eye(2), ["a", "b"])
    s.check_fits(4, 2)
    with pytest.raises(ValueError, match="another system"):
        s.check_fits(5, 2)


# Every read of an input goes through natsynth/files.py. Allowed elsewhere: writers, natsynth's own
# outputs of the same run, and MuJoCo opening a model by path after check_regular_file.
READ_CALLS = ("open(", "tomllib.load(", ".read_bytes(", ".read_text(", "np.load(", "json.load(",
              "from_xml_path(", "MjSpec.from_file(")
ALLOWED = {
    ("synth/errorpath.py", "os.open(os.devnull"),                 # stderr to /dev/null at exit
    ("synth/io.py", "os.fdopen(fd"),                              # the atomic writer
    ("validate/tables.py", "os.fdopen(fd"),                       # the CSV writer's atomic copy
    ("natsynth/explore/work.py", 'open(path, "w"'),               # a writer
    ("natsynth/outputset.py", "os.open(folder"),                  # fsync of a folder
    ("natsynth/outputset.py", 'open(path, "rb")'),                # SHA-256 of the set's own files
    ("natsynth/outputset.py", '".lock", "a+"'),                   # the lock file
    ("natsynth/outputset.py", 'open("DIR/model.xml")'),           # docstring
    ("natsynth/analyze.py", 'open(mj_file if'),                   # tune reads the curves it just wrote
    ("natsynth/examples_cmd.py", "f.read_text("),                 # the bundled examples
    ("natsynth/api.py", "json.loads(res_file.read_text())"),      # the run's own result.json
    ("natsynth/api.py", "json.loads(val_file.read_text())"),      # the run's own validation.json
    ("natsynth/report_html.py", "path.read_bytes()"),             # the set's own figures, embedded
    ("synth/homotopy/parameter.py", "np.load(io.BytesIO(raw)"),   # bytes from the one reader
    ("validate/model.py", "from_xml_path(label)"),                # after check_input_file
    ("validate/model.py", "MjSpec.from_file(label)"),             # after check_input_file
    ("validate/quasistatic.py", "MjSpec.from_file(str(path))"),   # a model load() checked
    ("validate/metrics.py", "from_xml_path(steer_xml)"),          # analyze's own exported model
    ("validate/metrics.py", "from_xml_path(xml)"),                # analyze's own exported model
}


def test_no_module_reads_a_file_outside_the_one_reader():
    found = set()
    for folder in ("synth", "validate", "mjcf_export", "natsynth"):
        for f in sorted((ROOT / folder).rglob("*.py")):
            rel = f.relative_to(ROOT).as_posix()
            if rel == "natsynth/files.py":
                continue
            for line in f.read_text(encoding="utf-8").splitlines():
                code = line.replace("files.read_text(", "").replace("files.read_regular_file(", "")
                if any(c in code for c in READ_CALLS):
                    hit = next((a for r, a in ALLOWED if r == rel and a in line), None)
                    assert hit is not None, f"{rel}: reads a file outside natsynth.files: {line.strip()}"
                    found.add((rel, hit))
    assert found == ALLOWED  # an allowance nothing uses any more is removed, not kept


def test_the_one_reader_imports_only_the_standard_library():
    tree = ast.parse((ROOT / "natsynth" / "files.py").read_text(encoding="utf-8"))
    mods = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    mods |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert mods <= set(sys.stdlib_module_names) | {"__future__"}, mods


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
    rc = main(_argv("hardpoints", str(f), tmp_path))
    _one_line(rc, capsys.readouterr().err, "hp.toml: mirror: expected true or false, got 'yes'")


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
    _one_line(rc, capsys.readouterr().err, "variable[0].bound: unknown field")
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
    from natsynth.synth.metrics import solver_curves

    doc = tomllib.loads(hp.read_text())
    if vehicle:
        doc["vehicle"] = vehicle
    h = hardpoints_from_dict(doc)
    assert sorted(available_metrics(h)) == sorted(solver_curves(h, np.array([0.0])))


# ---- item 4: the TOML writer escapes; every name written back reads back equal ---------------------
HOSTILE_NAMES = ['dw"\nmirror = true\n#', 'a"b', "a\\b", "line\nbreak", "\u202eevil", "zero\u200bwidth", "a = b",
                 "# not a comment", "[tyre]", "", "n" * 10_000, "'''", '"""', "tab\there", "cr\rlf", "nul\x00",
                 "é ß 名前", "\\u0041", "key.dotted", "${HOME}"]


@pytest.mark.parametrize("name", HOSTILE_NAMES, ids=[repr(n)[:30] for n in HOSTILE_NAMES])
def test_a_hostile_name_round_trips_through_the_toml_writer(name):
    h = load_hardpoints(ML)
    h.name = name
    text = to_toml(h, f"moved: {name}")
    doc = tomllib.loads(text)  # parses: nothing the name holds breaks the file
    assert doc["name"] == name
    assert sorted(doc) == ["architecture", "damper", "hardpoints", "name", "side", "spin_axis", "steering",
                           "tyre", "units"]  # no key injected, no mirror
    if name and len(name) <= 200:
        back = hardpoints_from_dict(doc)
        assert back.name == name and back.side == h.side
        assert all(np.allclose(back.points[k], v) for k, v in h.points.items())
    else:  # refused as a name on reading, in one line
        with pytest.raises(SpecError, match="name"):
            hardpoints_from_dict(doc)


def test_the_injected_name_in_a_table_stays_a_name_through_tune_s_writer(tmp_path):
    """The issue's case: the name read from a hardpoint table, written back by to_toml (as tune does),
    read again: the same name, the same side, no mirrored corner."""
    f = tmp_path / "hp.toml"
    f.write_text(DW.read_text().replace('name = "double_wishbone"', 'name = "dw\\"\\nmirror = true\\n#"'))
    h = load_hardpoints(f)
    assert h.name == 'dw"\nmirror = true\n#' and h.side == "left"
    (tmp_path / "back.toml").write_text(to_toml(h, "synthesised from\nmirror = true"))
    back = load_hardpoints(tmp_path / "back.toml")
    assert back.name == h.name and back.side == "left"
    assert np.allclose(back.points["trackrod_inboard"], h.points["trackrod_inboard"])


# ---- CSV column names: hostile names never crash the one CSV writer --------------------------------
@pytest.mark.parametrize("name", HOSTILE_NAMES, ids=[repr(n)[:30] for n in HOSTILE_NAMES])
def test_a_hostile_name_is_a_column_any_csv_reader_reads(name):
    cols = {"drive_deg": [0.0, 1.0], f"{name}.x_mm": [1.0, 2.0], "plain_mm": [3.0, 4.0]}
    text = table_text(cols)
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == ["drive_deg", column_name(f"{name}.x_mm"), "plain_mm"]
    assert len(rows) == 3 and all(len(r) == 3 for r in rows)
    head = rows[0][1]
    assert head.isprintable() and not any(c in head for c in ',;"\n\r ') and not head.startswith("#")


def test_column_names_of_distinct_names_stay_distinct():
    names = [n + "_mm" for n in HOSTILE_NAMES] + ["a b_mm", "a,b_mm", "a%2Cb%_mm"]
    assert len({column_name(n) for n in names}) == len(set(names))
    assert column_name("ordinary_name.x_mm") == "ordinary_name.x_mm"
    # a literal %-escape is kept (MJCF site names arrive encoded): the two names that meet are refused
    with pytest.raises(ValueError, match="one after encoding"):
        table_text({"a b_mm": [1.0], "a%20b_mm": [2.0]})


def _tiny_spec(tmp: Path, point: str) -> Path:
    """examples/fourbar_path.toml with its coupler point "3" renamed."""
    d = tomllib.loads((ROOT / "examples" / "fourbar_path.toml").read_text())

    def ren(x):
        if isinstance(x, dict):
            return {k: ren(v) for k, v in x.items()}
        if isinstance(x, list):
            return [point if v == "3" else ren(v) for v in x]
        return x
    d["points"] = {(point if k == "3" else k): v for k, v in d["points"].items()}
    d["constraint"], d["body"] = ren(d["constraint"]), ren(d["body"])
    d["output"][0]["point"] = point
    f = tmp / "spec.toml"
    f.write_text(tomli_w.dumps(d))
    return f


def test_natsynth_run_writes_curves_for_a_point_named_with_a_quote(tmp_path, capsys):
    """The spec accepts the name; the run used to synthesise and then stop with exit 3 in the CSV writer."""
    rc = main(["run", str(_tiny_spec(tmp_path, 'a"b\u202e')), "--out", str(tmp_path / "o"), "--steps", "37"])
    err = capsys.readouterr().err
    assert rc in (0, 1) and "internal error" not in err, err  # fourbar_path's own verdict is a FAIL (exit 1)
    head = (tmp_path / "o" / "curves_mujoco.csv").read_text(encoding="utf-8").splitlines()[0]
    assert "a%22b%E2%80%AE.x_u" in head.split(",")


@pytest.mark.parametrize("what", ["point", "angle"])
def test_a_name_that_would_overwrite_the_drive_curve_is_refused_at_the_spec(tmp_path, capsys, what):
    if what == "point":
        f = _tiny_spec(tmp_path, "drive")
        says = "points.drive: 'drive' names the drive's curve"
    else:
        d = tomllib.loads((ROOT / "examples" / "fourbar_path.toml").read_text())
        d["output"].append({"name": "drive", "kind": "angle", "segment": ["A", "1"]})
        f = tmp_path / "spec.toml"
        f.write_text(tomli_w.dumps(d))
        says = "output[1].name: 'drive' names the drive's curve"
    rc = main(["synthesize", str(f)])
    _one_line(rc, capsys.readouterr().err, says)


# ---- analyze / tune options -------------------------------------------------------------------------
OPTION_CASES = [
    (["--travel", "-50", "50", "--roll", "nan", "1"], "--roll"), (["--travel", "-50", "1e308"], "--travel"),
    (["--travel", "-50", "50", "--rack", "-1", "1e308"], "--rack"),
    (["--travel", "-50", "50", "--tol", "nan"], "--tol"), (["--travel", "-50", "50", "--tol", "-1"], "--tol"),
    (["--travel", "-50", "50", "--roll", "1", "-1"], "--roll"),
    (["--travel", "-2000", "50"], "--travel"), (["--travel", "-50", "inf"], "--travel"),
    (["--travel", "-50", "50", "--rack", "nan", "1"], "--rack"),
    (["--travel", "-50", "50", "--roll", "2", "2"], "--roll"),
]


@pytest.mark.parametrize("args, option", OPTION_CASES, ids=[" ".join(a) for a, _ in OPTION_CASES])
def test_analyze_options_are_one_line_exit_2(tmp_path, capsys, args, option):
    rc = main(["analyze", str(DW), *args, "--steps", "5", "--out", str(tmp_path / "o")])
    _one_line(rc, capsys.readouterr().err, f"{option}: expected")


def test_tune_steps_are_checked_before_the_synthesis(tmp_path, capsys):
    rc = main(["tune", str(TASK), "--steps", "0", "--out", str(tmp_path / "o")])
    _one_line(rc, capsys.readouterr().err, "--steps: expected 2 ..")


# ---- docs/hardpoints.md is the schema's documentation -------------------------------------------
def _doc_blocks() -> list[str]:
    import re

    return re.findall(r"```toml\n(.*?)```", (ROOT / "docs" / "hardpoints.md").read_text(encoding="utf-8"), re.S)


def test_every_key_of_both_schemas_is_documented_and_every_documented_key_exists():
    from natsynth.synth import hardpoint_schema as hs

    text = (ROOT / "docs" / "hardpoints.md").read_text(encoding="utf-8")
    for schema in (hs.TOP, hs.SPIN_AXIS, hs.TYRE, hs.STEERING, hs.DAMPER, hs.VEHICLE, hs.TASK, hs.VARIABLE,
                   hs.TARGET, hs.MINIMUM_CHANGE):
        for key in schema:
            assert any(f in text for f in (f"{key} = ", f"`{key}`", f"[{key}]")), key
    reference, task = _doc_blocks()[0], _doc_blocks()[1]
    hs.check_sections(tomllib.loads(reference))  # every key of the reference block is one the schema has
    hs.check_task(tomllib.loads(task))


def test_the_documented_example_loads(tmp_path):
    for block in _doc_blocks()[2:]:
        name = block.split("\n", 1)[0].lstrip("# ").strip()
        (tmp_path / name).write_text(block)
    h = load_hardpoints(tmp_path / "corner.toml")
    t = load_task(tmp_path / "toe.toml")
    assert h.name == "my_front_corner" and len(t.variables) == 4 and t.targets[0]["metric"] == "toe_deg"


@pytest.mark.slow
def test_tune_writes_the_injected_name_back_as_a_name_and_verifies_the_corner_it_read(tmp_path, capsys):
    """The issue's case end to end (~15 s): tune used to write `mirror = true` as a key of
    hardpoints.toml and then verify the mirrored corner."""
    hp = tmp_path / "hp.toml"
    hp.write_text(DW.read_text().replace('name = "double_wishbone"', 'name = "dw\\"\\nmirror = true\\n#"'))
    task = tmp_path / "task.toml"
    task.write_text(TASK.read_text().replace('"double_wishbone.toml"', json.dumps(str(hp))))
    rc = main(["tune", str(task), "--steps", "9", "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert rc == 0 and "RESULT: PASS" in out, out
    written = tomllib.loads((tmp_path / "o" / "hardpoints.toml").read_text(encoding="utf-8"))
    assert written["name"] == 'dw"\nmirror = true\n#' and "mirror" not in written and written["side"] == "left"


def test_a_hardpoint_name_is_plain_text_in_the_figure_title(tmp_path):
    """analyze put the table's name in the figure title as mathtext: `a$\\frac{$b` was exit 3 (~3 s:
    one panel is enough, the title is the figure's)."""
    from natsynth.plots_suspension import plot_curves

    cols = {"travel_mm": np.array([0.0, 1.0]), "camber_deg": np.array([0.0, 0.1])}
    plot_curves(cols, None, tmp_path / "c.png", "a$\\frac{$b\n\u202e (double_wishbone, left)")
    assert (tmp_path / "c.png").stat().st_size > 0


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
