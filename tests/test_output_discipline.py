"""One output discipline for every command (issue 23 items 1 and 7): each cause the issue lists has a
named test here. The hostile ``--out`` corpus: tests/test_output_hostile.py; interrupted runs at
random: tests/test_output_interrupts.py (slow)."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import signal
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from natsynth.cli import main
from natsynth.errorpath import Interrupted
from natsynth.outputset import MANIFEST, MARKER, OutputSet, read_manifest, store_of

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"
SUSP = EX / "suspensions"
sys.path.insert(0, str(Path(__file__).resolve().parent))
import serial_cluster  # noqa: E402


def sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def tree(root: Path) -> dict[str, str]:
    """Every entry under ``root``: a file's SHA-256, a link's target, a folder's mark."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            p = Path(dirpath) / n
            rel = str(p.relative_to(root))
            out[rel] = ("link:" + os.readlink(p)) if p.is_symlink() else ("dir" if p.is_dir() else sha(p))
    return out


def assert_complete_set(out: Path) -> dict:
    """``out`` shows one set: exactly the files its manifest lists (subfolders too), each intact."""
    m = read_manifest(out)
    assert m is not None, f"{out}: no manifest"
    real = Path(os.path.realpath(out))
    files = {str(p.relative_to(real)) for p in real.rglob("*") if p.is_file()} - {MANIFEST}
    assert files == set(m["files"]), "files beside the set's own: a mix"
    for name, rec in m["files"].items():
        assert sha(real / name) == rec["sha256"], f"{name} is not the one this set wrote"
    return m


def quick_figures(monkeypatch) -> None:
    """The figures as small files written in place (matplotlib's time; the figures are not under test)."""
    import natsynth.explore.plots as plots

    def figure(*a, **kw):
        path = next(x for x in (*a, *kw.values()) if isinstance(x, (str, Path)) and str(x).endswith(".png"))
        Path(path).write_bytes(b"\x89PNG" + repr(a[:1]).encode()[:100])

    for name in ("atlas_png", "bars_png", "band_png"):
        monkeypatch.setattr(plots, name, figure)


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("natsynth: error: "), err
    return lines[0]


def bump_steer_task(folder: Path, table: Path, extra: str = "") -> Path:
    text = (SUSP / "double_wishbone_bump_steer.toml").read_text()
    text = text.replace('hardpoints = "double_wishbone.toml"', f'hardpoints = "{table}"')
    text = text.replace("steps = 17", "steps = 9")
    task = folder / "task.toml"
    task.write_text(text + extra)
    return task


# -- explore ------------------------------------------------------------------------------------------
def test_explore_refuses_an_out_that_holds_its_spec(tmp_path, capsys):
    """Before: explore replaced the folder, spec included."""
    folder = tmp_path / "work"
    folder.mkdir()
    spec = folder / "fourbar_path.toml"
    shutil.copy(EX / "fourbar_path.toml", spec)
    before = tree(tmp_path)
    assert main(["explore", str(spec), "--method=multistart", "--starts", "2", "--workers", "1",
                 "--out", str(folder)]) == 2
    assert "holds the input" in one_error_line(capsys.readouterr().err)
    assert tree(tmp_path) == before


def test_explore_refuses_a_folder_of_user_files_and_leaves_it(tmp_path, capsys):
    """Before: every file of an existing --out folder was deleted."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work\n")
    before = tree(tmp_path)
    assert main(["explore", str(EX / "fourbar_path.toml"), "--method=multistart", "--starts", "2", "--workers", "1",
                 "--out", str(out)]) == 2
    assert "thesis.tex" in one_error_line(capsys.readouterr().err)
    assert tree(tmp_path) == before


def test_explore_interrupted_at_the_swap_still_shows_the_previous_atlas(tmp_path, monkeypatch, capsys):
    """Before: a SIGINT between explore's two renames left no --out at all (and said every output
    was as it was). Now the swap is one rename of a link: the previous atlas stays shown."""
    serial_cluster.install(monkeypatch)
    quick_figures(monkeypatch)
    out = tmp_path / "atlas"
    argv = ["explore", str(EX / "fourbar_path.toml"), "--method=multistart", "--starts", "2", "--prove", "0",
            "--out", str(out)]
    assert main(argv) == 0
    first = assert_complete_set(out)
    real_replace = os.replace

    def interrupted_at_the_swap(src, dst, *a, **kw):
        if os.path.abspath(dst) == str(out):
            raise Interrupted(signal.SIGINT)
        return real_replace(src, dst, *a, **kw)

    monkeypatch.setattr(os, "replace", interrupted_at_the_swap)
    capsys.readouterr()
    assert main(argv + ["--seed", "5"]) == 130
    assert "interrupted by SIGINT" in one_error_line(capsys.readouterr().err)
    assert assert_complete_set(out)["id"] == first["id"]


# -- tune ---------------------------------------------------------------------------------------------
def test_tune_refuses_an_out_that_holds_its_hardpoint_table(tmp_path, capsys):
    """Before: only the task was protected; --out the table's folder overwrote hardpoints.toml."""
    out = tmp_path / "o"
    out.mkdir()
    table = out / "hardpoints.toml"
    shutil.copy(SUSP / "double_wishbone.toml", table)
    task = bump_steer_task(tmp_path, table)
    before = tree(tmp_path)
    assert main(["tune", str(task), "--steps", "9", "--out", str(out)]) == 2
    assert "holds the input" in one_error_line(capsys.readouterr().err)
    assert tree(tmp_path) == before


def test_tune_steps_0_is_refused_before_anything_is_written(tmp_path, capsys):
    """Before: the synthesis ran and hardpoints.toml was written, then --steps 0 was refused."""
    task = bump_steer_task(tmp_path, SUSP / "double_wishbone.toml")
    assert main(["tune", str(task), "--steps", "0", "--out", str(tmp_path / "o")]) == 2
    assert "--steps" in one_error_line(capsys.readouterr().err)
    assert sorted(os.listdir(tmp_path)) == ["task.toml"]


UNREACHABLE = ('\n[[target]]\nmetric = "camber_deg"\ntravel_mm = [-20.0, 20.0]\nsteps = 3\n'
               'value = -10.0\ntolerance = 0.01\nweight = 1e-3\n')


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """One real tune whose second target (camber -10 deg from the track-rod points) cannot be met:
    a FAIL, exit 1, with its printed report."""
    d = tmp_path_factory.mktemp("tune")
    task = bump_steer_task(d, SUSP / "double_wishbone.toml", UNREACHABLE)
    out = d / "o"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["tune", str(task), "--steps", "9", "--out", str(out)]) == 1
    return task, out, tree(d), buf.getvalue()


def test_a_failed_tune_marks_its_table_failed(tuned):
    """Issue 22: a failed tune wrote hardpoints.toml with no FAIL mark. Now its set holds
    hardpoints.failed.toml, first line ``# FAILED: <why>``, and no hardpoints.toml."""
    _, out, _, printed = tuned
    assert "RESULT: FAIL" in printed and "hardpoints.failed.toml (marked FAILED)" in printed
    m = assert_complete_set(out)
    assert m["verdict"] == "FAIL" and "hardpoints.toml" not in m["files"]
    first = (out / "hardpoints.failed.toml").read_text().splitlines()[0]
    assert first.startswith("# FAILED: not met: target[1] camber_deg"), first
    rep = json.loads((out / "tune.json").read_text())
    assert rep["verdict"] == "FAIL" and rep["table"] == "hardpoints.failed.toml"
    assert json.loads((out / "analysis" / "agreement.json").read_text())["file"] == "../hardpoints.failed.toml"


def test_tune_out_of_disk_after_the_table_keeps_the_previous_tune(tuned, monkeypatch, capsys):
    """Before: a fault (ENOSPC, a signal) after the new hardpoints.toml left it beside the old
    tune.json. Now the table, the analysis and tune.json are one set."""
    import natsynth.analyze

    task, out, before, _ = tuned

    def full_disk(*a, **kw):
        raise OSError(errno.ENOSPC, "No space left on device", str(out / "analysis" / "curves_solver.csv"))

    monkeypatch.setattr(natsynth.analyze, "analyze", full_disk)
    assert main(["tune", str(task), "--steps", "11", "--out", str(out)]) == 2
    assert "No space left" in one_error_line(capsys.readouterr().err)
    assert tree(out.parent) == before
    m = assert_complete_set(out)
    assert {"hardpoints.failed.toml", "tune.json", "analysis/curves_mujoco.csv"} <= set(m["files"])


# -- sensitivity, montecarlo, homotopy: interrupted while writing -----------------------------------------
def _interrupt_on_call(monkeypatch, module, name: str, at: int) -> None:
    """``module.name`` raises SIGINT's Interrupted on its ``at``-th call (files before it are written)."""
    real, calls = getattr(module, name), []

    def f(*a, **kw):
        calls.append(1)
        if len(calls) == at:
            raise Interrupted(signal.SIGINT)
        return real(*a, **kw)

    monkeypatch.setattr(module, name, f)


def test_sensitivity_interrupted_while_writing_keeps_the_previous_folder(tmp_path, monkeypatch, capsys):
    """Before: sensitivity.csv was new and the figures old after a SIGINT between them."""
    import natsynth.explore.plots as plots

    quick_figures(monkeypatch)
    out = tmp_path / "s"
    spec = str(EX / "five_link.toml")
    assert main(["sensitivity", spec, "--points", "5", "--out", str(out)]) == 0
    before = tree(tmp_path)
    _interrupt_on_call(monkeypatch, plots, "bars_png", 2)
    capsys.readouterr()
    assert main(["sensitivity", spec, "--points", "7", "--travel", "50", "--out", str(out)]) == 130
    one_error_line(capsys.readouterr().err)
    assert tree(tmp_path) == before
    assert_complete_set(out)


def test_montecarlo_interrupted_while_writing_keeps_the_previous_folder(tmp_path, monkeypatch, capsys):
    """Before: montecarlo.csv new beside the previous run's figure."""
    import natsynth.explore.plots as plots

    serial_cluster.install(monkeypatch)
    quick_figures(monkeypatch)
    out = tmp_path / "mc"
    argv = ["montecarlo", str(EX / "five_link.toml"), "--tolerance", "1=0.5", "--samples", "3", "--points", "5"]
    assert main(argv + ["--out", str(out)]) == 0
    before = tree(tmp_path)
    _interrupt_on_call(monkeypatch, plots, "band_png", 1)
    capsys.readouterr()
    assert main(argv + ["--seed", "3", "--out", str(out)]) == 130
    one_error_line(capsys.readouterr().err)
    assert tree(tmp_path) == before
    assert {"montecarlo.csv", "failed_samples.csv", "montecarlo.png"} <= set(assert_complete_set(out)["files"])


def _report(names: list[str]) -> SimpleNamespace:
    """What homotopy_solutions returns, as far as the writer reads it (no solutions)."""
    return SimpleNamespace(names=names, design_names=names, solutions=[], real=[], method="total_degree", seed=0,
                           total_degree=1, mhom_count=None, n_paths=1, finite=0, singular=0, at_infinity=1,
                           failed=0, extraneous=0, seconds=0.0, paths_per_second=0.0, note="", start=None,
                           summary=lambda: [])


def test_homotopy_interrupted_while_writing_keeps_the_previous_folder(tmp_path, monkeypatch, capsys):
    """Before: solutions.csv new beside the previous homotopy.json. (The solver is replaced by its
    report: what is tested is the writer; tests/test_homotopy.py runs the real one.)"""
    import natsynth.synth.homotopy as sh

    import natsynth.homotopy_cmd as hc

    if not sh.available():
        pytest.skip("the homotopy extra is not installed")
    out, spec = tmp_path / "h", str(EX / "fourbar_path.toml")
    monkeypatch.setattr(sh, "homotopy_solutions", lambda *a, **kw: _report(["a", "b"]))
    assert main(["homotopy", spec, "--out", str(out)]) == 0
    before = tree(tmp_path)
    monkeypatch.setattr(sh, "homotopy_solutions", lambda *a, **kw: _report(["c"]))
    _interrupt_on_call(monkeypatch, hc, "atomic_write_text", 1)
    capsys.readouterr()
    assert main(["homotopy", spec, "--out", str(out)]) == 130
    one_error_line(capsys.readouterr().err)
    assert tree(tmp_path) == before
    assert (out / "solutions.csv").read_text().splitlines()[0].startswith("solution,a,b,")


# -- set stores and the working directory ---------------------------------------------------------------
def _a_set(out: Path, text: str = "x") -> Path:
    with OutputSet(out) as s:
        (s.path / "result.json").write_text(json.dumps({"spec": text}))
    return Path(os.path.realpath(out))


def test_an_out_inside_another_runs_set_store_is_refused(tmp_path, capsys):
    """Before: accepted, and the next run over that store swept it away."""
    _a_set(tmp_path / "prev")
    before = tree(tmp_path)
    out = store_of(tmp_path / "prev") / "mine"
    assert main(["sensitivity", str(EX / "five_link.toml"), "--out", str(out)]) == 2
    assert "output-set store" in one_error_line(capsys.readouterr().err)
    assert tree(tmp_path) == before


def test_the_sweep_removes_only_what_natsynth_made(tmp_path):
    """Before: anything in DIR.sets that was not the current set was deleted."""
    _a_set(tmp_path / "out", "one")
    store = store_of(tmp_path / "out")
    (store / "notes.txt").write_text("mine\n")
    (store / "keep").mkdir()
    _a_set(tmp_path / "out", "two")
    assert (store / "notes.txt").read_text() == "mine\n" and (store / "keep").is_dir()
    sets = [n for n in os.listdir(store) if not n.startswith(".") and n not in ("notes.txt", "keep")]
    assert sets == [os.path.basename(os.readlink(tmp_path / "out"))] and (store / MARKER).is_file()


def test_run_with_out_dot_from_inside_its_own_set_is_refused(tmp_path, monkeypatch, capsys):
    """Before: `cd out; natsynth run spec --out .` published a set that the next run swept."""
    _a_set(tmp_path / "out")
    before = tree(tmp_path)
    monkeypatch.chdir(tmp_path / "out")
    assert main(["run", str(EX / "fourbar_path.toml"), "--out", "."]) == 2
    one_error_line(capsys.readouterr().err)
    monkeypatch.chdir(tmp_path)
    assert tree(tmp_path) == before


def test_run_over_a_set_that_holds_the_working_directory_is_refused(tmp_path, monkeypatch, capsys):
    real = _a_set(tmp_path / "out")
    (real / "sub").mkdir()
    before = tree(tmp_path)
    monkeypatch.chdir(real / "sub")
    assert main(["run", str(EX / "fourbar_path.toml"), "--out", str(tmp_path / "out")]) == 2
    assert "working directory" in one_error_line(capsys.readouterr().err)
    monkeypatch.chdir(tmp_path)
    assert tree(tmp_path) == before


# -- progress (item 7) ------------------------------------------------------------------------------------
def test_a_long_stage_prints_progress_on_stderr_and_never_on_stdout(tmp_path, monkeypatch, capsys):
    """Before: a 10,000-point run printed nothing for minutes. Stages are timed with the thresholds
    made tiny so a small run shows the lines a long one prints (NATSYNTH_PROGRESS=1: stderr is
    not a terminal here)."""
    import natsynth.pipeline as pl
    import natsynth.progress as progress

    monkeypatch.setenv("NATSYNTH_PROGRESS", "1")
    monkeypatch.setattr(progress, "AFTER_S", 0.0)
    monkeypatch.setattr(progress, "EVERY_S", 0.02)
    monkeypatch.setattr(pl, "_plots", lambda ctx: None)
    main(["run", str(EX / "fourbar_path.toml"), "--out", str(tmp_path / "o"), "--steps", "31"])
    out, err = capsys.readouterr()
    assert "natsynth: synthesis (" in err and "precision points)" in err
    assert "natsynth: MuJoCo and solver sweeps (" in err and "natsynth: checks: " in err
    assert "done in" in err and "natsynth: synthesis" not in out


def test_a_short_stage_is_silent_and_progress_can_be_turned_off(monkeypatch):
    import io
    import time

    import natsynth.progress as progress

    monkeypatch.setenv("NATSYNTH_PROGRESS", "1")
    buf = io.StringIO()
    with progress.Stage("quick", stream=buf):
        time.sleep(0.01)
    assert buf.getvalue() == ""
    monkeypatch.setattr(progress, "AFTER_S", 0.0)
    monkeypatch.setattr(progress, "EVERY_S", 0.01)
    with progress.Stage("counted", total=4, unit="starts", stream=buf) as st:
        st.advance(2)
        time.sleep(0.05)
    assert "natsynth: counted:" in buf.getvalue() and "/4 starts" in buf.getvalue()
    monkeypatch.setenv("NATSYNTH_PROGRESS", "0")
    off = io.StringIO()
    with progress.Stage("off", stream=off):
        time.sleep(0.05)
    assert off.getvalue() == ""

