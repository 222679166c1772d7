"""The hostile ``--out`` corpus of issue 23: every command with ``--out`` x every ``--out`` that must
be refused (is, holds or lies inside an input; in or of a set store; the working directory's own
set; a link natsynth did not make; a folder of user files; a file; an unwritable place): one line,
exit 2, and nothing on disk changed (every entry's SHA-256 or link target compared)."""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import pytest

from natsynth.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_output_discipline import EX, SUSP, _a_set, one_error_line, tree  # noqa: E402

COMMANDS = {
    "run": lambda i: ["run", i["fourbar"]],
    "analyze": lambda i: ["analyze", i["hp"], "--travel", "-10", "10", "--steps", "3"],
    "axle": lambda i: ["axle", i["axle"], "--steps", "3"],
    "tune": lambda i: ["tune", i["task"], "--steps", "9"],
    "explore": lambda i: ["explore", i["fourbar"], "--method", "multistart", "--starts", "2", "--workers", "1"],
    "homotopy": lambda i: ["homotopy", i["fourbar"]],
    "sensitivity": lambda i: ["sensitivity", i["five_link"]],
    "montecarlo": lambda i: ["montecarlo", i["five_link"], "--tolerance", "1=0.5", "--samples", "2"],
}
MAIN_INPUT = {"run": "fourbar", "analyze": "hp", "axle": "axle", "tune": "task", "explore": "fourbar",
              "homotopy": "fourbar", "sensitivity": "five_link", "montecarlo": "five_link"}
# name -> (the --out, the working directory) in the layout of _hostile_layout
HOSTILE = {
    "is_the_input": lambda t, main_in: (main_in, None),
    "inside_the_input_file": lambda t, main_in: (f"{main_in}/out", None),
    "holds_the_input": lambda t, main_in: (str(t / "in"), None),
    "an_ancestor_of_the_input": lambda t, main_in: (str(t), None),
    "inside_a_set_store": lambda t, main_in: (str(t / "prev.sets" / "new"), None),
    "a_set_store": lambda t, main_in: (str(t / "prev.sets"), None),
    "a_set_folder_itself": lambda t, main_in: (os.path.realpath(t / "prev"), None),
    "dot_in_the_cwd_own_set": lambda t, main_in: (".", t / "prev"),
    "holds_the_cwd": lambda t, main_in: (str(t / "work"), t / "work" / "sub"),
    "a_link_natsynth_did_not_make": lambda t, main_in: (str(t / "link"), None),
    "a_folder_of_user_files": lambda t, main_in: (str(t / "docs"), None),
    "a_regular_file": lambda t, main_in: (str(t / "file.txt"), None),
    "under_proc": lambda t, main_in: ("/proc/natsynth-out/x", None),
}


def _hostile_layout(t: Path) -> dict[str, str]:
    (t / "in").mkdir()
    shutil.copy(EX / "fourbar_path.toml", t / "in" / "fourbar.toml")
    shutil.copy(EX / "five_link.toml", t / "in" / "five_link.toml")
    shutil.copy(SUSP / "double_wishbone.toml", t / "in" / "hp.toml")
    shutil.copy(SUSP / "double_wishbone_axle.toml", t / "in" / "axle.toml")
    task = (SUSP / "double_wishbone_bump_steer.toml").read_text()
    (t / "in" / "task.toml").write_text(task.replace('hardpoints = "double_wishbone.toml"', 'hardpoints = "hp.toml"'))
    _a_set(t / "prev")
    (t / "work" / "sub").mkdir(parents=True)
    (t / "docs").mkdir()
    (t / "docs" / "notes.txt").write_text("mine\n")
    (t / "file.txt").write_text("mine\n")
    (t / "elsewhere").mkdir()
    os.symlink(t / "elsewhere", t / "link")
    return {k: str(t / "in" / f"{k}.toml") for k in ("fourbar", "five_link", "hp", "task", "axle")}


@pytest.mark.parametrize("where", list(HOSTILE))
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_hostile_out_is_refused_in_one_line_and_nothing_changes(command, where, tmp_path, monkeypatch, capsys):
    if command == "homotopy":
        import natsynth.synth.homotopy as sh

        if not sh.available():
            pytest.skip("the homotopy extra is not installed")
    inputs = _hostile_layout(tmp_path)
    out, cwd = HOSTILE[where](tmp_path, inputs[MAIN_INPUT[command]])
    if cwd is not None:
        monkeypatch.chdir(cwd)
    before = tree(tmp_path)
    assert main(COMMANDS[command](inputs) + ["--out", out]) == 2
    assert "--out" in one_error_line(capsys.readouterr().err)
    monkeypatch.chdir(tmp_path)
    assert tree(tmp_path) == before
