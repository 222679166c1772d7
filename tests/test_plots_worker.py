"""natsynth.plots_worker: a run's figures drawn in a forked process. A failure there is one error
naming the file, the worker is gone before a failed set's staging folder is, an interrupt still
ends the run with nothing replaced, and the files are the very bytes the sequential path writes."""

from __future__ import annotations

import json
import multiprocessing
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from natsynth.cli import main
from natsynth.plots_worker import FigureWorker, FigureWorkerError

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"


def _fails(path, *args, **kwargs):
    raise ValueError(f"no figure for {Path(path).name}")


def _exits(path):
    os._exit(7)


def _writes(path, text):
    Path(path).write_text(text)


def _sleeps(path, pidfile):
    Path(pidfile).write_text(str(os.getpid()))
    time.sleep(60)


def test_a_figure_that_raises_in_the_worker_is_raised_in_the_parent_naming_its_file(tmp_path):
    w = FigureWorker(warm=False)  # no matplotlib import: these jobs draw nothing
    w.submit("a.txt", _writes, tmp_path / "a.txt", "first")
    w.submit("bad.png", _fails, tmp_path / "bad.png")
    w.submit("c.txt", _writes, tmp_path / "c.txt", "after the failure")
    with pytest.raises(FigureWorkerError, match=r"bad\.png not drawn: ValueError: no figure for bad\.png"):
        w.finish()
    # the jobs around the failure still ran, in order, and the worker is reaped
    assert (tmp_path / "a.txt").read_text() == "first" and (tmp_path / "c.txt").exists()
    assert w._proc.exitcode is not None


def test_a_worker_that_dies_says_its_exit_code_and_the_figure_it_did_not_draw(tmp_path):
    w = FigureWorker(warm=False)
    w.submit("dies.png", _exits, tmp_path / "dies.png")
    with pytest.raises(FigureWorkerError, match=r"exited with code 7 before drawing dies\.png"):
        w.finish()


def test_stop_kills_a_worker_still_drawing_so_it_writes_nothing_afterwards(tmp_path):
    w = FigureWorker(warm=False)
    w.submit("slow.png", _sleeps, tmp_path / "slow.png", tmp_path / "pid")
    for _ in range(500):
        if (tmp_path / "pid").exists():
            break
        time.sleep(0.01)
    t0 = time.monotonic()
    w.stop()
    assert time.monotonic() - t0 < 10 and w._proc.exitcode == -signal.SIGTERM
    w.stop()  # idempotent


def _curves():
    t = np.linspace(-100, 100, 41)
    series = {"synthesised: solver": {"travel_mm": t, "camber_deg": 1e-5 * t**2, "lateral_mm": -1e-3 * t**2,
                                      "toe_deg": -1e-4 * t**2},
              "synthesised: MuJoCo": {"travel_mm": t, "camber_deg": 1e-5 * t**2, "lateral_mm": -1e-3 * t**2,
                                      "toe_deg": -1e-4 * t**2}}
    return t, series, {"lateral_mm": [(-100.0, -10.0), (100.0, -10.0)]}


def test_the_worker_draws_the_same_png_and_gif_bytes_as_the_process_itself(tmp_path):
    """Same code, same fonts, same Agg: the figures do not depend on where they are drawn."""
    from natsynth import plots
    from natsynth.animation import write_gif

    t, series, marks = _curves()
    paths = {"a": np.c_[t, t * 0.5, t * 0], "b": np.c_[t * 0 + 10, t, t * 0]}
    for where in ("inline", "worker"):
        (tmp_path / where).mkdir()
    plots.suspension_curves(tmp_path / "inline" / "s.png", "t", t, series, marks)
    write_gif(tmp_path / "inline" / "m.gif", paths, [["a", "b"]], [], [f"{v:.3g}" for v in t])
    w = FigureWorker()
    w.submit("s.png", plots.suspension_curves, tmp_path / "worker" / "s.png", "t", t, series, marks)
    w.submit("m.gif", write_gif, tmp_path / "worker" / "m.gif", paths, [["a", "b"]], [], [f"{v:.3g}" for v in t])
    w.finish()
    for f in ("s.png", "m.gif"):
        assert (tmp_path / "worker" / f).read_bytes() == (tmp_path / "inline" / f).read_bytes(), f


def test_an_unknown_figure_mode_is_one_line_naming_the_variable(monkeypatch):
    from natsynth.errors import CLIError
    from natsynth.plots_worker import wanted

    monkeypatch.setenv("NATSYNTH_FIGURES", "threads")
    with pytest.raises(CLIError, match="NATSYNTH_FIGURES"):
        wanted()
    monkeypatch.setenv("NATSYNTH_FIGURES", "inline")
    assert not wanted()


def test_no_worker_is_forked_beside_another_thread(monkeypatch):
    from natsynth.plots_worker import wanted

    monkeypatch.delenv("NATSYNTH_FIGURES", raising=False)
    assert wanted() == (threading.active_count() == 1)
    stop = threading.Event()
    t = threading.Thread(target=stop.wait, daemon=True)
    t.start()
    try:
        assert not wanted()
    finally:
        stop.set()
        t.join()


@pytest.fixture
def needs_worker(request) -> bool:
    """The whole-run tests below need the worker path, which any other thread in the process turns
    off. Threads that earlier test files leave stay for the process's life (Dask's offload pool,
    their test servers), so which tests ran before in this pytest worker decided whether these ran
    at all: they skipped in some CI runs and not in others. With another thread here, the test runs
    again alone in a fresh process; True when it passed there (the test then returns)."""
    if threading.active_count() == 1:
        return False
    others = [t.name for t in threading.enumerate() if t is not threading.main_thread()]
    if os.environ.get("NATSYNTH_TEST_ALONE"):
        pytest.fail(f"other threads even in a fresh process: {others}")
    r = subprocess.run([sys.executable, "-m", "pytest", "-o", "addopts=", "-q", "-p", "no:cacheprovider",
                        request.node.nodeid], cwd=ROOT,
                       env={**os.environ, "NATSYNTH_TEST_ALONE": "1"}, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0 and "1 passed" in r.stdout, \
        f"alone in a fresh process (here: {others}):\n{r.stdout[-3000:]}"
    return True


def _files(out: Path) -> dict:
    return json.loads((out / "manifest.json").read_text())["files"]  # each file's bytes and sha256


def test_a_figure_failing_in_the_worker_fails_the_run_and_keeps_the_previous_set(needs_worker, tmp_path, monkeypatch,
                                                                                   capsys):
    if needs_worker:  # it ran alone in a fresh process, and passed
        return
    from natsynth import plots

    out = tmp_path / "w"
    monkeypatch.setenv("NATSYNTH_FIGURES", "worker")
    assert main(["run", str(EX / "wiper_linkage1.toml"), "--out", str(out), "--steps", "37"]) == 0
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    capsys.readouterr()
    monkeypatch.setattr(plots, "function_curves", _fails)  # pickled by name, run in the worker: it fails there
    assert main(["run", str(EX / "wiper_linkage1.toml"), "--out", str(out), "--steps", "37"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and \
        "figure worker: output_angles.png not drawn: ValueError: no figure for output_angles.png" in err[0]
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before
    assert [p.name for p in (tmp_path / "w.sets").iterdir() if p.name.startswith(".stage-")] == []


def test_an_interrupt_while_the_worker_draws_ends_the_run_and_the_worker(needs_worker, tmp_path, monkeypatch, capsys):
    if needs_worker:  # it ran alone in a fresh process, and passed
        return
    from natsynth import plots

    pid = tmp_path / "pid"
    monkeypatch.setenv("NATSYNTH_FIGURES", "worker")
    monkeypatch.setattr(plots, "function_curves", _SleepFigure(pid))  # a lambda would not pickle; an instance does

    # a process, not a thread: with another thread running no worker would be forked
    killer = multiprocessing.get_context("fork").Process(target=_interrupt_when_drawing, args=(pid, os.getpid()))
    killer.start()
    out = tmp_path / "w"
    try:
        assert main(["run", str(EX / "wiper_linkage1.toml"), "--out", str(out), "--steps", "37"]) == 130
    finally:
        killer.join(timeout=60)
    child = int(pid.read_text())
    assert child != os.getpid()                 # it was the worker that drew
    with pytest.raises(ProcessLookupError):  # killed and reaped, not left drawing
        os.kill(child, 0)
    assert not out.exists() or not any(out.iterdir())


def _interrupt_when_drawing(pidfile: Path, parent: int) -> None:
    for _ in range(6000):
        if pidfile.exists():
            break
        time.sleep(0.01)
    os.kill(parent, signal.SIGINT)


class _SleepFigure:
    """A figure's stand-in that sleeps in the worker (an instance of a module-level class pickles)."""

    def __init__(self, pidfile):
        self.pidfile = pidfile

    def __call__(self, path, *args, **kwargs):
        _sleeps(path, self.pidfile)


def _same_but_timings(obj):
    """A JSON value without what differs between any two runs: the solver's timings (``time``,
    ``time_*_s`` keys) and the staging folder a file was written in (in a sidecar's ``about``)."""
    if isinstance(obj, dict):
        return {k: _same_but_timings(v) for k, v in obj.items() if not k.startswith("time")}
    if isinstance(obj, list):
        return [_same_but_timings(v) for v in obj]
    return re.sub(r"\S*\.stage-[^/]+/", "STAGE/", obj) if isinstance(obj, str) else obj


@pytest.mark.slow  # two whole runs of the main job
def test_the_main_job_writes_the_same_files_with_and_without_the_worker(needs_worker, tmp_path, monkeypatch):
    if needs_worker:  # it ran alone in a fresh process, and passed
        return
    runs = {}
    for mode in ("inline", "worker"):
        monkeypatch.setenv("NATSYNTH_FIGURES", mode)
        out = tmp_path / mode
        assert main(["run", str(EX / "five_link_motion.toml"), "--out", str(out)]) == 0
        runs[mode] = out
    names = set(_files(runs["inline"]))
    assert names == set(_files(runs["worker"])) and {"suspension_curves.png", "motion.gif"} <= names
    for name in sorted(names):
        a, b = (runs[m] / name for m in ("inline", "worker"))
        if name.endswith(".json"):  # the synthesis' timings differ between any two runs
            assert _same_but_timings(json.loads(a.read_text())) == _same_but_timings(json.loads(b.read_text())), name
        elif name != "report.html":  # it shows those timings; its figures are the PNG and GIF compared here
            assert a.read_bytes() == b.read_bytes(), name    # CSV, MJCF, PNG, GIF: byte-identical


@pytest.mark.slow  # two whole runs; by default the figures' bytes are compared above, in a worker and here
def test_the_worker_path_writes_the_same_files_as_the_sequential_one(needs_worker, tmp_path, monkeypatch):
    if needs_worker:  # it ran alone in a fresh process, and passed
        return
    runs = {}
    for mode in ("inline", "worker"):
        monkeypatch.setenv("NATSYNTH_FIGURES", mode)
        out = tmp_path / mode
        assert main(["run", str(EX / "wiper_linkage1.toml"), "--out", str(out), "--steps", "37"]) == 0
        runs[mode] = _files(out)
    assert "motion.gif" in runs["worker"] and "output_angles.png" in runs["worker"]
    assert runs["inline"] == runs["worker"]


RACE = """
import signal
signal.signal(signal.SIGTERM, lambda *a: None)   # a parent handler that does not end the process
from natsynth.plots_worker import FigureWorker
for _ in range(20):
    w = FigureWorker(warm=False)
    w.stop()                                    # at once: before the worker set its own handlers
    assert w._proc.exitcode == -signal.SIGTERM, w._proc.exitcode
print("ok")
"""


def test_a_worker_stopped_the_moment_it_is_forked_is_gone():
    """The worker is forked with SIGINT/SIGTERM blocked: a SIGTERM sent before it set its own
    handlers waits for them, instead of reaching the parent's inherited handler (a ``run`` whose
    --out was refused right after the fork hung in stop() for ever)."""
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-c", RACE], capture_output=True, text=True, timeout=120,
                       cwd=Path(__file__).resolve().parents[1])
    assert p.stdout.strip() == "ok", p.stderr[-1000:]


ORPHAN = """
import os, sys
from natsynth.plots_worker import FigureWorker
w = FigureWorker(warm=False)
print(w._proc.pid, flush=True)
os._exit(0)                                     # no stop(): as a kill -9 would leave it
"""


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:  # a zombie nobody reaps (a container's init) has exited all the same
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except (OSError, IndexError):
        return True


def test_a_worker_whose_parent_dies_without_stopping_it_ends_by_itself():
    """The worker holds none of the parent's pipe ends: the parent gone, its job pipe reads end of
    file and it exits (multiprocessing's Pipe left it a copy, and so a worker waiting for ever)."""
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-c", ORPHAN], capture_output=True, text=True, timeout=120,
                       cwd=Path(__file__).resolve().parents[1])
    pid = int(p.stdout.split()[0])
    for _ in range(1000):
        if _gone(pid):
            break
        time.sleep(0.01)
    assert _gone(pid)


@pytest.fixture
def started(monkeypatch) -> list:
    """Every FigureWorker created from here on, each with the names of the frames that created it
    (``forked_by``); the figures in a worker (NATSYNTH_FIGURES unset)."""
    import traceback

    from natsynth import plots_worker

    made = []

    class Recorded(plots_worker.FigureWorker):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            made.append(self)
            self.forked_by = [f.name for f in traceback.extract_stack()]

    monkeypatch.setattr(plots_worker, "FigureWorker", Recorded)
    monkeypatch.delenv("NATSYNTH_FIGURES", raising=False)
    return made


@pytest.mark.parametrize("argv", [["run", str(EX / "wiper_linkage1.toml")],               # usage: no --out
                                  ["run", str(EX / "no_such_spec.toml"), "--out", "OUT"],  # refused input
                                  ["check", str(EX / "wiper_linkage1.toml"), "--out", "OUT", "--steps", "1"]])
def test_the_worker_the_cli_forks_at_start_up_is_ended_when_the_command_stops_early(needs_worker, argv, tmp_path,
                                                                                     started, capsys):
    if needs_worker:  # it ran alone in a fresh process, and passed
        return
    from natsynth import plots_worker

    assert main([a.replace("OUT", str(tmp_path / "o")) for a in argv]) == 2
    assert len(started) == 1 and started[0]._proc.exitcode is not None  # forked at start-up, and reaped
    assert plots_worker._early == []
    capsys.readouterr()


def test_a_run_takes_the_worker_the_cli_forked(needs_worker, tmp_path, started):
    if needs_worker:  # it ran alone in a fresh process, and passed
        return
    out = tmp_path / "w"
    assert main(["run", str(EX / "wiper_linkage1.toml"), "--out", str(out), "--steps", "37"]) == 0
    assert len(started) == 1 and started[0]._proc.exitcode is not None   # one worker, reaped
    assert "_fork_figure_worker" in started[0].forked_by and "_run" not in started[0].forked_by  # the early one
    assert (out / "output_angles.png").stat().st_size > 0


def test_a_suspension_figure_begun_early_is_the_same_png_as_one_drawn_at_once(tmp_path):
    """suspension_begin draws the panels and the first series (in the worker, while the run sweeps
    the original design); suspension_curves finishes it: the same bytes as one call in process.
    A begun figure whose series are not the first ones given is not used (drawn anew)."""
    from natsynth import plots

    t, series, marks = _curves()
    series["original: solver"] = {k: 1.1 * v for k, v in series["synthesised: solver"].items()}
    series["original: MuJoCo"] = {k: 0.9 * v for k, v in series["synthesised: MuJoCo"].items()}
    first = {k: series[k] for k in ("synthesised: solver", "synthesised: MuJoCo")}
    plots.suspension_curves(tmp_path / "once.png", "t", t, series, marks)
    w = FigureWorker()
    w.submit("s.png", plots.suspension_begin, tmp_path / "s.png", t, first)
    w.submit("s.png", plots.suspension_curves, tmp_path / "s.png", "t", t, series, marks)
    w.finish()
    plots.suspension_begin(tmp_path / "other.png", t, {"original: solver": series["original: solver"]})
    plots.suspension_curves(tmp_path / "other.png", "t", t, series, marks)
    once = (tmp_path / "once.png").read_bytes()
    assert (tmp_path / "s.png").read_bytes() == once and (tmp_path / "other.png").read_bytes() == once
    assert plots._begun == {}
