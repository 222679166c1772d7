"""A Bertini solve that SIGINT / SIGTERM can stop: the blocking C call runs in a forked child.

Bertini 2's ``solve()`` is one long C++ call. With more than one tracking thread it does not
return to Python when SIGTERM arrives (measured: a 16,384-path total-degree solve with two
threads still ran 8 s after SIGTERM, until killed), so the Python handler that turns the signal
into :class:`~natsynth.errorpath.Interrupted` never ran. Here the call runs in a child forked from
this process (it inherits the built solver: nothing is pickled on the way in), and the parent
waits on a pipe in short polls, where a signal handler can raise. Whatever ends the wait — a
signal, an exception, the result — the ``finally`` kills and reaps the child, so no tracker is
left running. The child also dies with the parent (``PR_SET_PDEATHSIG``) if the parent is killed.

Only the main thread forks (signal handlers live there); elsewhere — a Dask worker's task
thread, whose process the scheduler stops — the call runs in place.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")

#: seconds between checks of the pipe: the longest a signal waits before its handler runs
POLL_S = 0.05


def _die_with_parent() -> None:
    """Linux: the kernel sends SIGKILL to this child when the parent exits (even by SIGKILL)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - not Linux: the parent's finally still kills
        pass


def _child(conn: Any, fn: Callable[[], Any]) -> None:
    _die_with_parent()
    for s in (signal.SIGINT, signal.SIGTERM):  # the parent decides; it kills this process
        signal.signal(s, signal.SIG_IGN)
    try:
        out = (True, fn())
    except BaseException as e:  # noqa: BLE001 — every failure goes back to the parent
        out = (False, e)
    try:
        conn.send(out)
    except Exception as e:  # noqa: BLE001 — an exception that does not pickle
        conn.send((False, RuntimeError(f"{type(out[1]).__name__}: {out[1]}"[:500] if not out[0] else
                                       f"result not transferable: {e}")))
    conn.close()


def can_fork() -> bool:
    return hasattr(os, "fork") and threading.current_thread() is threading.main_thread()


def run_killable(fn: Callable[[], T]) -> T:
    """``fn()`` in a forked child; any exception in the parent (SIGINT, SIGTERM) kills the child
    first. The child's exception is raised here; a child that dies without a result (a crash in
    the C library) raises RuntimeError with its exit status."""
    if not can_fork():
        return fn()
    import multiprocessing as mp

    from natsynth.base.signals import flush_stdout, signals_deferred

    # the child would flush a copy of whatever the parent's buffers hold: empty them first
    with contextlib.suppress(OSError, ValueError):
        flush_stdout()
        sys.stderr.flush()
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, fn), daemon=True)
    proc.start()
    send.close()
    try:
        while not recv.poll(POLL_S):
            if not proc.is_alive() and not recv.poll(0):
                raise RuntimeError(f"the path tracker stopped without a result "
                                   f"({_status(proc.exitcode)})")
        ok, value = recv.recv()
    except EOFError:
        proc.join()
        raise RuntimeError(f"the path tracker stopped without a result ({_status(proc.exitcode)})") from None
    finally:
        with signals_deferred():  # a second Ctrl-C must not leave the child running
            if proc.is_alive():
                proc.kill()
            proc.join()
            recv.close()
    if not ok:
        raise value
    return value


def _status(code: int | None) -> str:
    if code is not None and code < 0:
        return f"killed by {signal.Signals(-code).name}"
    return f"exit status {code}"
