"""``natsynth run`` output sets: a kill at any rename leaves the old set or the new one, never a mix;
stale files of a previous set vanish; signals leave no staging folder; killed runs are swept."""

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from natsynth.cli import main
from natsynth.outputset import MANIFEST, OutputSet, current_set, read_manifest, store_of

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"
# figures drawn in process: the renames counted are the run's own (natsynth.plots_worker's are
# tested in tests/test_plots_worker.py)
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "NATSYNTH_FIGURES": "inline"}

# Runs natsynth's `run` with os.replace / os.rename counted; at the k-th counted call it dies like
# kill -9 (os._exit: no cleanup of any kind), before ("before") or right after ("after") the call.
# "publish" counts only calls whose destination is outside a staging folder (the moves that put a
# set in place); "staging" counts the atomic writes inside the staging folder.
DRIVER = r"""
import os, sys
when, k, count = sys.argv[1], int(sys.argv[2]), sys.argv[3]
spec, out = sys.argv[4], sys.argv[5]
n = 0
def wrap(real):
    def f(src, dst, *a, **kw):
        global n
        inside = ".stage-" in str(dst)
        if (count == "publish") != inside:
            n += 1
            if n == k and when == "before":
                os._exit(137)
            r = real(src, dst, *a, **kw)
            if n == k and when == "after":
                os._exit(137)
            return r
        return real(src, dst, *a, **kw)
    return f
os.replace, os.rename = wrap(os.replace), wrap(os.rename)
import natsynth.pipeline as pl
pl._plots = lambda *a, **k: None  # matplotlib is most of a small run's time, and no rename of ours
from natsynth.cli import main
rc = main(["run", spec, "--out", out, "--steps", "31"])
print("COUNTED", n)
sys.exit(rc)
"""


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _assert_one_complete_set(out: Path) -> dict:
    """``out`` shows exactly the files its manifest lists, each with its recorded content."""
    m = read_manifest(out)
    assert m is not None, f"{out} has no manifest"
    on_disk = {f.name for f in out.iterdir()} - {MANIFEST}
    assert on_disk == set(m["files"]), "files beside the set's own: a mix"
    for name, rec in m["files"].items():
        assert _sha(out / name) == rec["sha256"], f"{name} is not the one this set wrote"
    own = "result.failed.json" if "carried_over_from" in m else "result.json"  # a failed synthesis' set
    assert json.loads((out / own).read_text())["spec"] == m["spec"]
    return m


def _staging(out: Path) -> list[str]:
    return [n for n in os.listdir(store_of(out)) if n.startswith(".stage-")]


@pytest.fixture(scope="module")
def old_set(tmp_path_factory):
    """A previous set of another spec (fourbar: coupler_path.png), then a failed synthesis over it
    (result.failed.json beside the kept result.json)."""
    base = tmp_path_factory.mktemp("old")
    out = base / "out"
    assert main(["run", str(EX / "fourbar_path.toml"), "--out", str(out), "--steps", "31"]) == 1
    first = read_manifest(out)
    bad = base / "bad.toml"
    bad.write_text((EX / "fourbar_path.toml").read_text().replace(
        "line_search_points = 10", "line_search_points = 10\nmax_iter = 2"))
    assert main(["run", str(bad), "--out", str(out)]) == 1
    m = _assert_one_complete_set(out)
    assert m["carried_over_from"] == first["id"] and m["verdict"] == "synthesis did not converge"
    assert (out / "result.failed.json").exists() and (out / "coupler_path.png").exists()
    assert json.loads((out / "result.json").read_text())["accepted"] is True  # the good result kept
    assert _staging(out) == [] and len([n for n in os.listdir(store_of(out)) if not n.startswith(".")]) == 1
    return base


CASES = [("before", 1, "publish"),   # before the staging folder becomes a set
         ("before", 2, "publish"),   # set in place, link not swapped yet
         ("after", 2, "publish"),    # link swapped, the old set not removed yet
         ("before", 3, "staging"),   # half-way through writing the staging folder
         ("never", 0, "publish")]    # no kill: the new set


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_a_kill_at_any_rename_leaves_the_old_or_the_new_set(old_set, tmp_path):
    old = read_manifest(old_set / "out")
    drv = tmp_path / "driver.py"
    drv.write_text(DRIVER)
    procs = []
    for i, (when, k, count) in enumerate(CASES):
        d = tmp_path / f"c{i}"
        d.mkdir()
        shutil.copytree(old_set / "out.sets", d / "out.sets", symlinks=True)
        os.symlink(os.readlink(old_set / "out"), d / "out")
        cmd = [sys.executable, str(drv), when, str(k), count, str(EX / "wiper_linkage1.toml"), str(d / "out")]
        procs.append(subprocess.Popen(cmd, cwd=tmp_path, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True))
    results = [p.communicate(timeout=180) for p in procs]
    for i, ((when, k, count), p, (so, se)) in enumerate(zip(CASES, procs, results)):
        out = tmp_path / f"c{i}" / "out"
        if when == "never":
            assert p.returncode == 0, se
            assert "COUNTED 2" in so  # the two publishing moves the cases above cut between
        else:
            assert p.returncode == 137, se
        m = _assert_one_complete_set(out)
        expect_new = when == "never" or (when == "after" and k == 2)
        assert (m["id"] != old["id"]) == expect_new, (when, k, count)
        if expect_new:
            assert m["spec"].endswith("wiper_linkage1.toml")
            # stale files of the previous set (another spec; a failed synthesis) are gone
            assert not (out / "coupler_path.png").exists() and not (out / "result.failed.json").exists()
        else:
            assert m == old
        # the next run sweeps what the killed one left: its staging folder, an unswapped set, the old set
        with pytest.raises(RuntimeError), OutputSet(out):
            raise RuntimeError("the next run fails at once")
        left = sorted(os.listdir(store_of(out)))
        assert left == sorted([".lock", ".natsynth-output-sets", current_set(out).name]), left
        assert read_manifest(out) == m


def _wait_for_staging(p: subprocess.Popen, out: Path, timeout: float = 60) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if p.poll() is not None:
            pytest.fail(f"run ended before staging: {p.communicate()}")
        if store_of(out).exists() and _staging(out):
            return
        time.sleep(0.02)
    pytest.fail("no staging folder appeared")


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_mid_run_is_one_line_and_leaves_no_staging(old_set, tmp_path, sig, code):
    out = tmp_path / "out"
    shutil.copytree(old_set / "out.sets", tmp_path / "out.sets", symlinks=True)
    os.symlink(os.readlink(old_set / "out"), out)
    before = read_manifest(out)
    p = subprocess.Popen([sys.executable, "-m", "natsynth.cli", "run", str(EX / "wiper_linkage1.toml"),
                          "--out", str(out)], cwd=tmp_path, env=ENV, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    _wait_for_staging(p, out)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"natsynth: error: interrupted by {signal.Signals(sig).name}")
    assert _staging(out) == []
    assert read_manifest(out) == before


def test_staging_of_a_live_run_is_not_swept_and_a_dead_ones_is(tmp_path):
    out = tmp_path / "out"
    with OutputSet(out) as s:
        (s.path / "a.txt").write_text("a")
    live = store_of(out) / f".stage-{os.getpid()}-feed"
    live.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    orphan = store_of(out) / f".stage-{int(dead.stdout)}-beef"
    orphan.mkdir()
    with OutputSet(out) as s:
        (s.path / "b.txt").write_text("b")
    assert live.exists() and not orphan.exists()
    assert sorted(f.name for f in out.iterdir()) == ["b.txt", MANIFEST]  # a.txt: stale, gone


def test_a_real_folder_of_other_files_is_refused_and_left_alone(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert main(["run", str(EX / "wiper_linkage1.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "notes.txt" in err[0] and "--out" in err[0]
    assert (out / "notes.txt").read_text() == "keep me" and not store_of(out).exists()


def test_a_kill_while_adopting_an_old_real_folder_recovers_the_new_set(tmp_path):
    """An older natsynth's real folder is moved aside before the link goes in; a kill in between
    leaves no ``out`` — the next run shows the committed new set again."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text("{}")
    with OutputSet(out) as s:
        (s.path / "result.json").write_text('{"new": 1}')
    new = current_set(out).name
    # replay the state between the two moves: out gone, the adopted folder and the new set present
    os.unlink(out)
    (store_of(out) / f"{new}-adopted").mkdir()
    with pytest.raises(RuntimeError), OutputSet(out):
        raise RuntimeError
    assert current_set(out).name == new and json.loads((out / "result.json").read_text()) == {"new": 1}


def _interrupt_at_exit_entry(frame, event, arg):
    """A trace function that does what the signal handler does when Python runs it on entering
    OutputSet.__exit__ (entering a function is one of the places pending signals are handled)."""
    if event == "call" and frame.f_code is OutputSet.__exit__.__code__:
        sys.settrace(None)
        from natsynth.base.signals import Interrupted

        raise Interrupted(signal.SIGTERM)


def test_a_signal_at_the_first_instruction_of_exit_leaves_no_staging(tmp_path, capsys):
    # before __exit__'s try runs, neither the commit nor the discard does: the command's last step
    # removes what this process still has open (CI once found the folder left, 1 trial in ~100)
    out = tmp_path / "out"
    sys.settrace(_interrupt_at_exit_entry)
    try:
        code = main(["analyze", str(EX / "suspensions" / "double_wishbone.toml"), "--travel", "-20", "20",
                     "--steps", "3", "--out", str(out)])
    finally:
        sys.settrace(None)
    assert code == 143
    assert capsys.readouterr().err.startswith("natsynth: error: interrupted by SIGTERM")
    assert sorted(os.listdir(store_of(out))) == [".lock", ".natsynth-output-sets"]
    assert not os.path.lexists(out)


def test_api_run_interrupted_at_exit_entry_leaves_no_staging(tmp_path):
    import natsynth

    out = tmp_path / "out"
    sys.settrace(_interrupt_at_exit_entry)
    try:
        with pytest.raises(KeyboardInterrupt):
            natsynth.run(EX / "wiper_linkage1.toml", out)
    finally:
        sys.settrace(None)
    assert sorted(os.listdir(store_of(out))) == [".lock", ".natsynth-output-sets"]
