"""Issue 23's hostile corpus, items 2 and 4: every input kind through the one reader, the TOML
writer and the CSV column names on hostile names, and the sweep options of analyze (the schemas of
hardpoint tables and tune tasks: tests/test_hostile_schemas.py). Each case is one line and exit 2,
never a hang, a traceback or exit 3.
"""

from __future__ import annotations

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
from types import SimpleNamespace

import numpy as np
import pytest
import tomli_w
from hostile import DW, ML, ROOT, TASK
from hostile import one_line as _one_line
from natsynth.synth.core.errors import SpecError
from natsynth.synth.suspension.hardpoints import hardpoints_from_dict, load_hardpoints, to_toml
from natsynth.validate.tables import column_name, read_sidecar, table_text

from natsynth.base import files
from natsynth.cli import main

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


#: the system a start set is checked against (StartSet.check_fits reads nx, params and names)
SYSTEM = SimpleNamespace(nx=4, params=[4, 5], names=["a", "b"])


@pytest.mark.parametrize("case, says", [
    ("garbage", "not a start_set.npz written by natsynth homotopy"), ("fifo", "regular file"),
    ("no_x", "missing x"), ("x_1d", "holds solutions of shape"), ("x_nan", "not finite"),
    ("pickled", "not a start_set.npz written by natsynth homotopy")])
def test_start_sets_are_read_by_the_one_reader_and_checked(tmp_path, case, says):
    from natsynth.synth.core.errors import SpecError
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
    with pytest.raises(SpecError, match=says):
        StartSet.load(f).check_fits(SYSTEM)


def test_a_start_set_of_another_system_is_refused():
    from natsynth.synth.core.errors import SpecError
    from natsynth.synth.homotopy.parameter import StartSet

    s = StartSet(np.zeros(2, complex), np.zeros((3, 4), complex), [4, 5], np.eye(2), ["a", "b"])
    s.check_fits(SYSTEM)
    with pytest.raises(SpecError, match="this system has 5 unknowns"):
        s.check_fits(SimpleNamespace(nx=5, params=[4, 5], names=["a", "b"]))


# Every read of an input goes through natsynth/base/files.py (so does every atomic write). Allowed
# elsewhere: writers, natsynth's own outputs of the same run, and MuJoCo opening a model by path
# after check_regular_file.
READ_CALLS = ("open(", "tomllib.load(", ".read_bytes(", ".read_text(", "np.load(", "json.load(",
              "from_xml_path(", "MjSpec.from_file(")
ALLOWED = {
    ("natsynth/errorpath.py", "os.open(os.devnull"),                 # stderr to /dev/null at exit
    ("natsynth/explore/work.py", 'open(path, "w"'),               # a writer
    ("natsynth/outputset.py", "os.open(folder"),                  # fsync of a folder
    ("natsynth/outputset.py", 'open(path, "rb")'),                # SHA-256 of the set's own files
    ("natsynth/outputset.py", '".lock", "a+"'),                   # the lock file
    ("natsynth/outputset.py", 'open("DIR/model.xml")'),           # docstring
    ("natsynth/tune.py", 'open(mj_file if on_mujoco'),           # tune reads the curves it just wrote
    ("natsynth/tune.py", "(folder / table).read_text("),         # the table it just wrote, marked FAILED
    ("natsynth/tune.py", "json.loads(agreement.read_text("),     # its analysis' own agreement.json
    ("natsynth/examples_cmd.py", "f.read_text("),                 # the bundled examples
    ("natsynth/api.py", "json.loads(res_file.read_text())"),      # the run's own result.json
    ("natsynth/api.py", "json.loads(val_file.read_text())"),      # the run's own validation.json
    ("natsynth/report_html.py", "path.read_bytes()"),             # the set's own figures, embedded
    ("synth/homotopy/parameter.py", "np.load(io.BytesIO(data)"),  # bytes from the one reader
    ("synth/homotopy/ninepoint_solve.py", "np.load(io.BytesIO(raw)"),  # bytes from the one reader
    ("synth/homotopy/startstore.py", "np.load(io.BytesIO(read_regular_file("),  # the one reader's bytes
    ("synth/homotopy/bounds.py", 'open("/proc/meminfo"'),         # the machine's memory, not an input
    ("synth/solvers/compiled.py", "subprocess.Popen([sys.executable"),  # starts the kernel build, reads nothing
    ("validate/model.py", "from_xml_path(label)"),                # after check_input_file
    ("validate/model.py", "MjSpec.from_file(label)"),             # after check_input_file (the one loader)
}


def test_no_module_reads_a_file_outside_the_one_reader():
    found = set()
    for folder in ("synth", "validate", "mjcf_export", "natsynth"):
        for f in sorted((ROOT / folder).rglob("*.py")):
            rel = f.relative_to(ROOT).as_posix()
            if rel == "natsynth/base/files.py":
                continue
            for line in f.read_text(encoding="utf-8").splitlines():
                code = line.replace("files.read_text(", "").replace("files.read_regular_file(", "")
                if any(c in code for c in READ_CALLS):
                    hit = next((a for r, a in ALLOWED if r == rel and a in line), None)
                    assert hit is not None, f"{rel}: reads a file outside natsynth.base.files: {line.strip()}"
                    found.add((rel, hit))
    assert found == ALLOWED  # an allowance nothing uses any more is removed, not kept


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


@pytest.mark.slow  # a fast test of the same path stays in the default set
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
