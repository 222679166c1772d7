"""Hostile inputs to the bounded-work paths (issue 23 item 5): every case is one line on stderr,
the stated exit status, no traceback, within its time limit.

* homotopy: a root count or path state above the limits is refused before any path is tracked,
  naming the count (Example 1 with ``--max-paths 10^12`` grew to 18 GB and ignored signals);
  thread counts the machine cannot start (``--workers 10^6`` segfaulted Bertini); seeds; start
  sets that are not this system's (IndexError / KeyError, exit 3);
* ``--workers`` / ``--scheduler`` of explore and montecarlo: an HTTP server, a socket that
  accepts and never answers, a refused port, a scheduler with no workers — each ended in a hang
  (``Client()`` or tasks waiting for ever) — now one line within the (here shortened) deadline;
* more than 150 moving points with every design variable held (exit 3 in the block rank).

Runs in-process through ``natsynth.cli.main``; the scheduler deadline is patched to 0.5 s.
"""

from __future__ import annotations

import asyncio
import http.server
import os
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.core.problem import Problem
from natsynth.synth.homotopy import bounds

from natsynth.cli import main
from natsynth.explore import cluster

ROOT = Path(__file__).resolve().parent.parent
EX1 = str(ROOT / "examples" / "fourbar_path.toml")
WIPER = str(ROOT / "examples" / "wiper_linkage1.toml")   # 11 unknowns, total degree 2,048
FIVE = str(ROOT / "examples" / "five_link.toml")
TIMEOUT_S = 0.5
TOO_MANY = str(bounds.max_threads() + 1)


def _homotopy(*opts: str, spec: str = EX1) -> list[str]:
    return ["homotopy", spec, "--out", "{tmp}/h", *opts]


HOMOTOPY = [
    ("ex1_max_paths_1e12", _homotopy("--max-paths", str(10**12)), "67,108,864"),
    ("ex1_max_paths_above_cap", _homotopy("--max-paths", str(bounds.MAX_PATHS_CAP + 1)), "root counts"),
    # total_degree named: auto would solve Example 1 as a known family from its stored start set
    ("ex1_memory_over_limit", _homotopy("--start-system", "total_degree", "--max-paths", str(bounds.MAX_PATHS_CAP),
                                        "--max-memory", "1"),
     "67,108,864 paths"),
    ("wiper_memory_tiny_limit", _homotopy("--start-system", "total_degree", "--max-memory", "1e-6", spec=WIPER),
     "2,048 paths"),
    ("max_paths_0", _homotopy("--max-paths", "0"), "--max-paths"),
    ("max_paths_negative", _homotopy("--max-paths", "-5"), "--max-paths"),
    ("total_degree_over_max_paths", _homotopy("--start-system", "total_degree"), "67,108,864 paths exceed"),
    ("mhom_over_max_paths", _homotopy("--start-system", "multihomogeneous"), "exceed max_paths"),
    ("linear_product_over_max_paths", _homotopy("--start-system", "linear_product"), "exceed max_paths"),
    ("workers_0", _homotopy("--workers", "0"), "--workers"),
    ("workers_negative", _homotopy("--workers", "-1"), "--workers"),
    ("workers_1e6", _homotopy("--workers", "1000000"), "--workers"),
    ("workers_2e31", _homotopy("--workers", str(2**31)), "--workers"),
    ("workers_one_above_cap", _homotopy("--workers", TOO_MANY), "--workers"),
    ("max_memory_0", _homotopy("--max-memory", "0"), "--max-memory"),
    ("max_memory_negative", _homotopy("--max-memory", "-1"), "--max-memory"),
    ("max_memory_nan", _homotopy("--max-memory", "nan"), "--max-memory"),
    ("max_memory_inf", _homotopy("--max-memory", "inf"), "--max-memory"),
    ("max_memory_1e300", _homotopy("--max-memory", "1e300"), "--max-memory"),
    ("seed_negative", _homotopy("--seed", "-1"), "--seed"),
    ("seed_2e32", _homotopy("--seed", str(2**32)), "--seed"),
    ("seed_2e70", _homotopy("--seed", str(2**70)), "--seed"),
]

#: --start files (made by the ``starts`` fixture), each tracked on the wiper spec
STARTS = ["missing.npz", "folder", "/dev/zero", "fifo.npz", "empty.npz", "only_p.npz", "plain.npy",
          "text.npz", "object.npz", "wrong_nx.npz", "wrong_params.npz", "not_finite.npz",
          "other_names.npz", "truncated.npz", "no_solutions.npz"]
START_SAYS = {"missing.npz": "file not found", "folder": "directory", "/dev/zero": "not a regular file",
              "fifo.npz": "not a regular file", "wrong_nx.npz": "11 unknowns", "wrong_params.npz": "parameters",
              "not_finite.npz": "not finite", "other_names.npz": "named differently",
              "no_solutions.npz": "shape (0, 11)"}

EXPLORE = ["explore", EX1, "--method", "multistart", "--starts", "5", "--out", "{tmp}/e"]
MONTECARLO = ["montecarlo", FIVE, "--tolerance", "1=1", "--samples", "4", "--out", "{tmp}/m"]
CLUSTER = [
    ("explore_workers_0", [*EXPLORE, "--workers", "0"], "--workers"),
    ("explore_workers_1e6", [*EXPLORE, "--workers", "1000000"], "--workers"),
    ("explore_workers_above_cap", [*EXPLORE, "--workers", TOO_MANY], "--workers"),
    ("explore_homotopy_workers_1e6", [*EXPLORE, "--method", "homotopy", "--workers", "1000000"], "--workers"),
    ("montecarlo_workers_1e6", [*MONTECARLO, "--workers", "1000000"], "--workers"),
    ("montecarlo_workers_above_cap", [*MONTECARLO, "--workers", TOO_MANY], "--workers"),
    ("explore_scheduler_http", [*EXPLORE, "--scheduler", "{http}"], "no answer in the Dask protocol"),
    ("explore_scheduler_silent", [*EXPLORE, "--scheduler", "{silent}"], "no answer in the Dask protocol"),
    ("explore_scheduler_refused", [*EXPLORE, "--scheduler", "{refused}"], "cannot reach the scheduler"),
    ("explore_scheduler_no_workers", [*EXPLORE, "--scheduler", "{idle}"], "has no workers"),
    ("explore_scheduler_no_host", [*EXPLORE, "--scheduler", "tcp://"], "expected an address"),
    ("explore_scheduler_bad_host", [*EXPLORE, "--scheduler", "tcp://no-such-host.invalid:8786"], "--scheduler"),
    ("montecarlo_scheduler_http", [*MONTECARLO, "--scheduler", "{http}"], "no answer in the Dask protocol"),
    ("montecarlo_scheduler_silent", [*MONTECARLO, "--scheduler", "{silent}"], "no answer in the Dask protocol"),
    ("montecarlo_scheduler_no_workers", [*MONTECARLO, "--scheduler", "{idle}"], "has no workers"),
]


@pytest.fixture(scope="module")
def servers():
    """An HTTP server, a socket that accepts and never answers, a refused port and a Dask
    scheduler without workers, all on 127.0.0.1."""
    from distributed import Scheduler

    class Quiet(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args) -> None:  # the request log would be a second stderr line
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    silent = socket.create_server(("127.0.0.1", 0))
    held: list = []
    threading.Thread(target=lambda: [held.append(silent.accept()) for _ in range(64)], daemon=True).start()
    with socket.create_server(("127.0.0.1", 0)) as s:
        refused = s.getsockname()[1]
    box: dict = {}
    stop = threading.Event()

    async def idle_scheduler() -> None:
        async with Scheduler(host="127.0.0.1", port=0, dashboard_address=None) as sch:
            box["port"] = sch.port
            while not stop.is_set():
                await asyncio.sleep(0.05)

    t = threading.Thread(target=lambda: asyncio.run(idle_scheduler()), daemon=True)
    t.start()
    deadline = time.monotonic() + 30
    while "port" not in box and time.monotonic() < deadline:
        time.sleep(0.02)
    yield {"http": f"tcp://127.0.0.1:{httpd.server_address[1]}",
           "silent": f"tcp://127.0.0.1:{silent.getsockname()[1]}",
           "refused": f"tcp://127.0.0.1:{refused}", "idle": f"tcp://127.0.0.1:{box['port']}"}
    stop.set()
    httpd.shutdown()
    silent.close()
    t.join(10)


@pytest.fixture(scope="module")
def starts(tmp_path_factory):
    """Start-set files that are not this system's, or not start sets at all."""
    from natsynth.synth.homotopy import parameter
    from natsynth.synth.synthesis import load_spec

    d = tmp_path_factory.mktemp("starts")
    ps = parameter.parametric_system(Problem.from_model(load_spec(WIPER)), None, seed=0)
    p = parameter.param_values(ps) + 0.1j
    good = dict(p=p, x=np.ones((2, ps.nx), complex), params=np.array(ps.params), R=ps.R,
                names=np.array(ps.names), loops=3, history=np.array([1, 2]))
    np.savez(d / "empty.npz")
    np.savez(d / "only_p.npz", p=p)
    np.save(d / "plain.npy", np.zeros(3))
    (d / "text.npz").write_text("not an archive")
    np.savez(d / "object.npz", p=np.array([{}], dtype=object))
    np.savez(d / "wrong_nx.npz", **{**good, "x": np.ones((2, ps.nx - 1), complex)})
    np.savez(d / "wrong_params.npz", **{**good, "p": p[:-1], "params": np.array(ps.params[:-1])})
    np.savez(d / "not_finite.npz", **{**good, "x": np.full((2, ps.nx), np.nan)})
    np.savez(d / "other_names.npz", **{**good, "names": np.array([f"q{i}" for i in range(ps.nx)])})
    np.savez(d / "no_solutions.npz", **{**good, "x": np.zeros((0, ps.nx), complex)})
    np.savez(d / "whole.npz", **good)
    (d / "truncated.npz").write_bytes((d / "whole.npz").read_bytes()[:200])
    (d / "folder").mkdir()
    os.mkfifo(d / "fifo.npz")
    return d


def _run(argv: list[str], capsys, limit_s: float) -> tuple[int, list[str]]:
    t0 = time.monotonic()
    rc = main(argv)
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert "Traceback" not in err, err
    assert len(lines) == 1 and lines[0].startswith("natsynth: error: "), err
    assert elapsed < limit_s, (elapsed, argv)
    return rc, lines


@pytest.mark.parametrize("argv, says", [c[1:] for c in HOMOTOPY], ids=[c[0] for c in HOMOTOPY])
def test_homotopy_limits_refused_in_one_line_before_tracking(argv, says, capsys, tmp_path):
    pytest.importorskip("bertini")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    rc, lines = _run(argv, capsys, limit_s=10.0)
    assert rc == 2 and says in lines[0], lines
    assert not (tmp_path / "h").exists()


def test_the_huge_homotopy_is_refused_in_under_a_second_with_its_root_count(capsys, tmp_path):
    pytest.importorskip("bertini")
    main(["homotopy", EX1, "--out", str(tmp_path / "w"), "--max-paths", "0"])
    capsys.readouterr()   # the imports are paid once, outside the timed call (as by a warm CLI)
    rc, lines = _run(["homotopy", EX1, "--out", str(tmp_path / "h"), "--max-paths", str(10**12)], capsys, 1.0)
    assert rc == 2 and "total degree 67,108,864" in lines[0], lines


@pytest.mark.parametrize("name", STARTS)
def test_start_sets_that_do_not_fit_are_one_line_exit_2(name, starts, capsys, tmp_path):
    pytest.importorskip("bertini")
    path = name if name.startswith("/") else str(starts / name)
    rc, lines = _run(["homotopy", WIPER, "--out", str(tmp_path / "h"), "--start", path], capsys, 20.0)
    assert rc == 2 and "start" in lines[0], lines
    assert START_SAYS.get(name, "not a start_set.npz") in lines[0], lines


@pytest.mark.parametrize("argv, says", [c[1:] for c in CLUSTER], ids=[c[0] for c in CLUSTER])
def test_cluster_options_end_in_one_line_within_the_deadline(argv, says, servers, capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(cluster, "SCHEDULER_TIMEOUT_S", TIMEOUT_S)
    argv = [a.format(tmp=tmp_path, **servers) for a in argv]
    rc, lines = _run(argv, capsys, limit_s=TIMEOUT_S + 8.0)
    assert rc == 2 and says in lines[0], lines


def _star(n: int) -> str:
    """``n`` moving points each at a held distance from one fixed point (2n unknowns, no free
    design variable): above 300 unknowns the rank is computed block by block."""
    out = ['[mechanism]\nname = "star"\ndim = 2\nprecision_points = ["1"]\n',
           '[points.A]\nfixed = [0.0, 0.0]\n', '[design]\nL = { value = 1.0, fixed = true }\n']
    for i in range(n):
        a = 2 * np.pi * i / n
        out.append(f'[points.p{i}]\ninitial = [{1.05 * np.cos(a):.6f}, {1.05 * np.sin(a):.6f}]\n')
    out += [f'[[constraint]]\nkind = "distance"\npoints = ["A", "p{i}"]\nlength = "L"\n' for i in range(n)]
    return "\n".join(out)


@pytest.mark.parametrize("n", [400])
def test_many_moving_points_with_every_design_variable_held_is_not_an_internal_error(n, tmp_path, capsys):
    spec = tmp_path / "star.toml"
    spec.write_text(_star(n))
    rc = main(["synthesize", str(spec), "-o", str(tmp_path / "r.json")])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "internal error" not in out.err and "SOLVED" in out.out


# -- signals: a blocking tracker is stopped, the child reaped ------------------------------------
class _Alarm(Exception):
    pass


def _raise_alarm(signum, frame):
    raise _Alarm


def test_a_blocking_call_in_the_killable_child_ends_at_the_first_signal():
    """The parent's handler raises during the wait; the child (sleeping with signals ignored, as
    Bertini's threads do) is killed and reaped in the ``finally``."""
    import signal

    from natsynth.synth.homotopy.killable import run_killable

    pids: list[int] = []

    def block() -> None:
        os.write(w, str(os.getpid()).encode())
        time.sleep(60)

    r, w = os.pipe()
    old = signal.signal(signal.SIGALRM, _raise_alarm)
    t0 = time.monotonic()
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.5)
        with pytest.raises(_Alarm):
            run_killable(block)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert time.monotonic() - t0 < 1.5
    pids.append(int(os.read(r, 32)))
    os.close(r)
    os.close(w)
    with pytest.raises(ChildProcessError):   # already reaped: not our child any more
        os.waitpid(pids[0], os.WNOHANG)
    with pytest.raises(ProcessLookupError):
        os.kill(pids[0], 0)


def test_the_killable_child_returns_its_result_and_raises_its_errors():
    import faulthandler
    import signal

    from natsynth.synth.homotopy.killable import run_killable

    assert run_killable(lambda: np.arange(3)).tolist() == [0, 1, 2]
    with pytest.raises(ZeroDivisionError):
        run_killable(lambda: 1 / 0)
    with pytest.raises(RuntimeError, match="SIGSEGV"):   # a crash in the C library is one line
        run_killable(lambda: (faulthandler.disable(), os.kill(os.getpid(), signal.SIGSEGV)))


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with open(task / "children") as f:
            out |= {int(c) for c in f.read().split()}
    return out


@pytest.mark.slow
@pytest.mark.parametrize("signame, code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_two_thread_homotopy_stops_within_a_second_of_the_signal(signame, code, tmp_path):
    """slider_crank_inclined ab initio: 16,384 paths, two Bertini threads (before the killable
    child, SIGTERM was ignored until kill -9)."""
    import signal
    import subprocess
    import sys

    pytest.importorskip("bertini")
    spec = str(ROOT / "examples" / "slider_crank_inclined.toml")
    p = subprocess.Popen([sys.executable, "-m", "natsynth", "homotopy", spec, "--out", str(tmp_path / "h"),
                          "--start-system", "total_degree", "--workers", "2"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in p.stdout:
            if "root counts" in line:
                break
        time.sleep(1.0)
        kids = _children(p.pid)
        assert kids, "the tracker should run in a child"
        t0 = time.monotonic()
        p.send_signal(getattr(signal, signame))
        rc = p.wait(timeout=10)
        elapsed = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    err = p.stderr.read().strip().splitlines()
    assert rc == code and elapsed < 1.0, (rc, elapsed, err)
    assert len(err) == 1 and f"interrupted by {signame}" in err[0], err
    for k in kids:
        with pytest.raises(ProcessLookupError):
            os.kill(k, 0)
    assert not (tmp_path / "h").exists()
