"""The ``natsynth`` command: synthesize | export | validate | run | regress.

This module is the console entry point and imports nothing heavy at module level: numpy, scipy,
MuJoCo and matplotlib take ~1 s to load, and a Ctrl-C or SIGTERM in that time must end with one
line and exit 130 / 143 like at any other moment, not with a 40-line traceback from inside numpy.
The error path itself (every command, every exit status) is :mod:`natsynth.errorpath`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys

# Our linear algebra is many small products; on a shared 2-core machine OpenBLAS's threads fight
# over them (N = 1000 precision points: 0.7 s on one thread, 1.3-1.7 s on two with a busy core).
# Must be set before numpy loads; a user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# natsynth renders nothing with MuJoCo's OpenGL: without this, ``import mujoco`` loads its GLFW
# context, and the glfw package looks for libglfw by starting a Python subprocess per candidate
# (~0.1-0.2 s of every command that sweeps in MuJoCo). A user's own setting wins.
os.environ.setdefault("MUJOCO_GL", "disable")


def _early(signum, frame) -> None:
    """SIGINT/SIGTERM before natsynth.errorpath takes over: nothing is written yet, so end at once with
    the line and the status (raising could itself surface as a traceback from module-level code)."""
    name = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}.get(signum, str(signum))
    try:
        os.write(2, f"natsynth: error: interrupted by {name} while starting: nothing was written\n".encode())
    finally:
        os._exit(128 + signum)


if __name__ == "__main__":  # ``python -m natsynth.cli``: from the first line on, not only once main() runs
    for _s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_s, _early)


# Which module's ``register(sub)`` adds each command. Only the chosen command's module is imported
# (natsynth.pipeline alone pulls in the checks, the figures and the sweeps: 50-70 ms, the target
# for all of ``synthesize`` is 0.25 s); ``--help``, a usage error or a word not in this table register them all, so the
# parser a user sees is always the full one. A stale entry cannot break a command: see _extra.
COMMANDS = {"export": "commands", "validate": "commands", "regress": "commands", "run": "pipeline", "check": "pipeline",
            "explore": "explore.cli", "sensitivity": "explore.cli", "montecarlo": "explore.cli",
            "analyze": "analyze", "axle": "axle_cmd", "tune": "tune", "homotopy": "homotopy_cmd",
            "examples": "examples_cmd"}


def _extra(sub, command: str | None = None) -> None:
    """Add the commands beyond ``synthesize`` to ``sub``: those of ``command``'s module only when it
    is in COMMANDS (``synthesize``: none), else every one."""
    import importlib

    if command == "synthesize":  # natsynth.cli_synthesize's own
        return
    modules = list(dict.fromkeys(COMMANDS.values()))
    first = [COMMANDS[command]] if command in COMMANDS else modules
    for name in first:
        importlib.import_module(f".{name}", __package__).register(sub)
    if command not in sub.choices:  # a stale table: the full parser, so the command still runs
        for name in modules:
            if name not in first:
                importlib.import_module(f".{name}", __package__).register(sub)


def _command_word(argv: list[str]) -> str | None:
    """The sub-command ``argv`` names, or None when an option (``-h``) comes first: the top-level
    parser's only options are ``--debug`` (any position) and ``--help``."""
    words = [a for a in argv if a != "--debug"]
    return words[0] if words and not words[0].startswith("-") else None


def _fork_figure_worker() -> None:
    """``run`` / ``check``: the figure worker (natsynth.plots_worker) forked right after numpy, the one
    library it shares with this process, so its matplotlib import overlaps the rest of this start-up
    (the worker's warm-up is on the run's critical path: benchmarks/main_job.py --trace); the run
    takes it, and main() ends it if the command stops before."""
    from .plots_worker import start_early

    start_early()


def _provenance(spec):
    """natsynth.provenance.provenance, imported when a command writes a file."""
    from .provenance import provenance

    return provenance(spec)


def main(argv: list[str] | None = None) -> int:
    old = {}
    try:
        for s in (signal.SIGINT, signal.SIGTERM):
            old[s] = signal.signal(s, _early)
    except ValueError:  # not the main thread: Python allows no handlers there
        pass
    args = sys.argv[1:] if argv is None else argv
    if args and args[0] == "--version":  # before numpy: a version query answers at once
        from ._version import __version__

        print(f"natsynth {__version__}")
        return 0
    try:
        import functools

        # numpy, the slow part every command needs, loads while _early is the handler: a signal
        # inside a C extension's import surfaces as an ImportError (numpy's "PyCapsule_Import
        # could not import module datetime"), which only _early, ending at once, turns into the line
        import numpy  # noqa: F401

        command = _command_word(args)
        if command in ("run", "check") and not {"-h", "--help"} & set(args):
            _fork_figure_worker()
        from . import cli_synthesize as synth_cli

        if "--json" in args:
            return _as_json(args, functools.partial(_extra, command=command))
        # installs the full error path itself
        return synth_cli.main(argv, extra=functools.partial(_extra, command=command), provenance=_provenance)
    except KeyboardInterrupt:  # a handler other than ours was active (main() called from Python)
        print("natsynth: error: interrupted by SIGINT while starting: nothing was written", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 — a broken install (ImportError...): still one line
        if "--debug" in (sys.argv if argv is None else argv):
            raise
        print(f"natsynth: internal error: {type(e).__name__}: {e} (run with --debug for the traceback)",
              file=sys.stderr)
        return 3
    finally:
        early = sys.modules.get("natsynth.plots_worker")
        if early is not None:  # a worker forked for a run that never took it
            early.stop_early()
        with contextlib.suppress(ValueError):
            for s, h in old.items():
                # called from Python (tests): the caller's handlers back. As a program the command is
                # over (its outputs committed, its status known): a signal now is ignored, since while
                # the interpreter shuts down Python puts SIG_DFL back for any handler of its own, and
                # a Ctrl-C in those last ~50 ms killed the process by the signal with no line at all
                signal.signal(s, h if argv is not None else signal.SIG_IGN)


def _as_json(args: list[str], extra) -> int:
    """``--json``: the command with its report captured, then one JSON object on stdout
    (natsynth.json_summary); an error line still goes to stderr as well."""
    import io

    from . import cli_synthesize as synth_cli
    from .json_summary import dumps, summary

    rest = [a for a in args if a != "--json"]
    report, errors = io.StringIO(), io.StringIO()
    stdout, stderr = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = report, errors
    try:
        code = synth_cli.main(rest, extra=extra, provenance=_provenance)
    finally:
        sys.stdout, sys.stderr = stdout, stderr
    if errors.getvalue():
        print(errors.getvalue(), end="", file=sys.stderr)
    print(dumps(summary(rest, code, report.getvalue(), errors.getvalue())))
    return code


def exit_now(code: int) -> None:
    """End the process with ``code`` at once, once stdout and stderr are flushed: the console
    script's last step (:func:`console`). Every output is committed, closed and synced by then
    (natsynth.outputset); what the interpreter's own shutdown would add is tearing down numpy,
    MuJoCo, Pillow and natsynth's modules, 0.07-0.15 s after main() returned on the shared 2-core
    machine (load 4), and a window in which a Ctrl-C kills the finished command without its line.
    Skipped too: the atexit handlers of logging (natsynth configures none) and Pillow (a cache).
    A flush that fails (stdout a closed pipe) leaves the exit to the interpreter, as before."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except BaseException:  # noqa: BLE001 - Python reports it and exits as it always has
        sys.exit(code)
    os._exit(code)


#: the commands whose process ends at once after main() (:func:`exit_now`): every output of theirs
#: goes through natsynth.outputset and they start no Dask cluster, process pool or solver
#: subprocess whose clean-up might sit in an exit hook; every other command ends as Python does
FAST_EXIT = frozenset({"run", "check", "synthesize"})


def console() -> None:
    """``natsynth`` (the console script), ``python -m natsynth`` and ``python -m natsynth.cli``."""
    code = main()
    if _command_word(sys.argv[1:]) in FAST_EXIT or sys.argv[1:] == ["--version"]:
        exit_now(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()
