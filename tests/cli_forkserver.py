"""Run many ``natsynth`` command lines, each in its own forked process, without paying the ~1 s
of imports per command (used by tests/test_bad_inputs.py).

``python tests/cli_forkserver.py < cases.json > results.json``: the server imports the CLI once,
then for each ``{"argv": [...]}`` forks a child that points fd 1 and 2 at files, runs
``natsynth.cli.main(argv)`` and exits with its status, exactly like the console script after its
imports. An exception that escapes ``main`` is printed as Python prints it (a ``Traceback``) and
exits 1, so a test sees the same stderr a user would. The parent reaps each child with
``os.wait4``: exit status, CPU seconds and peak memory of that child alone.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time
import traceback

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _child(argv: list[str], out_fd: int, err_fd: int) -> None:
    os.dup2(out_fd, 1)
    os.dup2(err_fd, 2)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        from natsynth.cli import main

        rc = main(argv)
    except SystemExit as e:                      # argparse errors
        rc = e.code if isinstance(e.code, int) else 2
    except BaseException:
        traceback.print_exc()
        rc = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc if isinstance(rc, int) else 1)


def run(argv: list[str], wall_limit_s: float) -> dict:
    with tempfile.TemporaryFile("w+b") as out, tempfile.TemporaryFile("w+b") as err:
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            _child(argv, out.fileno(), err.fileno())
        deadline = time.monotonic() + wall_limit_s
        while True:
            got, status, ru = os.wait4(pid, os.WNOHANG)
            if got:
                break
            if time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
                got, status, ru = os.wait4(pid, 0)
                status = None
                break
            time.sleep(0.005)
        out.seek(0)
        err.seek(0)
        return {"rc": None if status is None else os.waitstatus_to_exitcode(status),
                "out": out.read().decode("utf-8", "replace"), "err": err.read().decode("utf-8", "replace"),
                "cpu_s": ru.ru_utime + ru.ru_stime, "max_rss": ru.ru_maxrss * 1024}


def main() -> None:
    os.chdir(ROOT)
    sys.path.insert(0, ROOT)
    # the imports the console script would do, once, before any fork
    import natsynth.cli  # noqa: F401
    import natsynth.commands  # noqa: F401
    import natsynth.pipeline  # noqa: F401
    from natsynth import validate  # noqa: F401

    job = json.load(sys.stdin)
    res = [run(c["argv"], job.get("wall_limit_s", 120.0)) for c in job["cases"]]
    json.dump(res, sys.stdout)


if __name__ == "__main__":
    main()
