"""A run's figures drawn in a second process, concurrently with the rest of the run.

``natsynth run`` spends about half its time in matplotlib (its import and two figures) and Pillow
(the GIF). A worker forked when the run starts imports matplotlib while the synthesis runs, then
draws each matplotlib figure as soon as its inputs exist while the parent goes on with the checks,
the CSV files, ``motion.gif`` (Pillow alone: cheap to import, and the worker is busy with the
figures all that time) and the verdict. The parent waits for
every figure before it writes ``report.html`` (which embeds them) and before the output set is
committed, so the command returns only when every file is written; the worker writes into the
run's own staging folder through natsynth's one atomic writer, so nothing is mixed between runs.

Failure: a figure that raises in the worker, or a worker that dies, is raised in the parent as
:class:`FigureWorkerError` (one line through the CLI's error path, exit 3, as a figure failing in
process is). Interrupt: the worker ignores SIGINT (the terminal sends it to the whole process
group; the parent's handler raises ``Interrupted`` and :meth:`FigureWorker.stop` kills the worker
before the staging folder is discarded) and dies on SIGTERM.

Fork (Linux only), not spawn: the child inherits the loaded numpy (spawn would import it again), and
the run forks once, before any thread of its own (the progress timer) exists. ``natsynth run`` forks
it as early as it can (:func:`start_early`, called by natsynth.cli right after numpy loads), so its
warm-up overlaps the rest of the parent's start-up too (on a first run after install, the parent
compiling natsynth's own bytecode). The fork is ``os.fork`` with two pipes, not multiprocessing:
its import (socket, pickle's reducers, ~25 ms) came before the fork, on both processes' paths; and
the child closes the parent's ends, so a parent that dies without stopping it (kill -9) ends it
too (its job pipe reads end of file) instead of leaving it waiting for ever.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue
import select
import signal
import struct
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

#: ``NATSYNTH_FIGURES=inline`` draws in the command's own process (the sequential path)
ENV = "NATSYNTH_FIGURES"


class FigureWorkerError(RuntimeError):
    """A figure the worker did not draw, or a worker that died: the run's outputs are incomplete."""


def _warm() -> None:
    """What every figure needs, imported while the parent synthesises (matplotlib's Figure and
    Agg canvas, Pillow's image plugins that saving a PNG loads; ``motion.gif`` is the parent's)."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401
    from PIL import Image

    Image.preinit()


def _serve(conn, warm: bool) -> None:
    # both arrive blocked (FigureWorker.__init__): one sent before these lines waited, not taken by
    # the parent's own handlers (a SIGTERM the parent's error path swallowed left a worker that
    # stop() then waited for forever); a pending SIGINT is discarded by SIG_IGN
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # the parent decides; it kills us with SIGTERM
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    # a thread drains the pipe at once: a figure's data (100 kB) is more than the pipe holds, and
    # the parent's send must not wait while this process imports matplotlib or draws
    jobs: queue.SimpleQueue = queue.SimpleQueue()

    def read() -> None:
        while True:
            try:
                job = conn.recv()
            except (EOFError, OSError):             # the parent is gone
                job = None
            jobs.put(job)
            if job is None:
                return

    # SIGTERM held through the warm-up (the reader thread keeps it held for good, so it is always
    # this thread that takes it): matplotlib's first import writes its font cache under a lock
    # file, and a worker killed there would leave the lock that makes every later import wait
    threading.Thread(target=read, name="natsynth figures: jobs", daemon=True).start()
    try:
        if warm:
            with contextlib.suppress(Exception):    # a failed warm-up shows in the first job instead
                _warm()
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
    while True:
        job = jobs.get()
        if job is None:
            break
        name, fn, args, kwargs = job
        try:
            fn(*args, **kwargs)
            conn.send((name, None))
        except BaseException as e:  # noqa: BLE001 - every failure goes back to the parent as a line
            conn.send((name, f"{type(e).__name__}: {e}"))
    conn.close()


class _Conn:
    """One end of the worker's channel: pickled messages (length-prefixed) written to one pipe and
    read from another; the interface of multiprocessing's Connection that the worker uses."""

    _HEAD = struct.Struct("!Q")

    def __init__(self, rfd: int, wfd: int) -> None:
        self.rfd, self.wfd = rfd, wfd

    def send(self, obj: Any) -> None:
        data = pickle.dumps(obj, pickle.HIGHEST_PROTOCOL)
        view = memoryview(self._HEAD.pack(len(data)) + data)
        while view:
            view = view[os.write(self.wfd, view):]

    def _read(self, n: int) -> bytes:
        parts = []
        while n:
            b = os.read(self.rfd, min(n, 1 << 20))
            if not b:
                raise EOFError("the other end closed")
            parts.append(b)
            n -= len(b)
        return b"".join(parts)

    def recv(self) -> Any:
        (n,) = self._HEAD.unpack(self._read(self._HEAD.size))
        return pickle.loads(self._read(n))

    def poll(self, timeout: float = 0.0) -> bool:
        return bool(select.select([self.rfd], [], [], timeout)[0])

    def close(self) -> None:
        for fd in (self.rfd, self.wfd):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.rfd = self.wfd = -1


class _Child:
    """The forked worker's pid and, once reaped, its exit code (negative: the signal that ended it),
    as multiprocessing.Process reports them."""

    def __init__(self, pid: int) -> None:
        self.pid, self.exitcode = pid, None

    def _reap(self, flags: int) -> None:
        if self.exitcode is None:
            with contextlib.suppress(ChildProcessError):
                pid, status = os.waitpid(self.pid, flags)
                if pid:
                    self.exitcode = os.waitstatus_to_exitcode(status)

    def join(self, timeout: float | None = None) -> None:
        if timeout is None:
            self._reap(0)
            return
        deadline = time.monotonic() + timeout
        self._reap(os.WNOHANG)
        while self.exitcode is None and time.monotonic() < deadline:
            time.sleep(0.005)
            self._reap(os.WNOHANG)

    def terminate(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.pid, signal.SIGTERM)


def _fork(warm: bool) -> tuple[_Child, _Conn]:
    jobs_r, jobs_w = os.pipe()
    answers_r, answers_w = os.pipe()
    for f in (sys.stdout, sys.stderr):  # nothing buffered here is written twice
        with contextlib.suppress(Exception):
            f.flush()
    pid = os.fork()
    if pid == 0:  # the worker: never returns into the parent's code
        code = 1
        try:
            os.close(jobs_w)
            os.close(answers_r)
            _serve(_Conn(jobs_r, answers_w), warm)
            code = 0
        finally:
            os._exit(code)
    os.close(jobs_r)
    os.close(answers_w)
    return _Child(pid), _Conn(answers_r, jobs_w)


class FigureWorker:
    """One forked process drawing figures in submission order (:meth:`submit`), waited for by
    :meth:`finish`; :meth:`stop` ends it whatever state it is in (idempotent)."""

    def __init__(self, warm: bool = True) -> None:
        """``warm``: import matplotlib and Pillow at once, before the first figure is asked for."""
        # forked with SIGINT and SIGTERM blocked (the child unblocks them once its own handlers are
        # set, _serve); here they wait the fork's few microseconds and then reach our handlers
        held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            self._proc, self._conn = _fork(warm)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
        self._pending: list[str] = []

    def submit(self, name: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
        """Draw ``fn(*args, **kwargs)`` in the worker (``fn`` a module-level function, its
        arguments picklable); ``name`` (the file it writes) names it in a failure."""
        try:
            self._conn.send((name, fn, args, kwargs))
        except OSError:                             # BrokenPipeError: it is gone
            raise self._died(name) from None
        self._pending.append(name)

    def _died(self, name: str) -> FigureWorkerError:
        self._proc.join(timeout=5)
        return FigureWorkerError(f"figure worker exited with code {self._proc.exitcode} before drawing {name}")

    def finish(self) -> None:
        """Wait for every submitted figure; the first failure is raised (its file named)."""
        failed = None
        while self._pending:
            name = self._pending[0]
            try:
                done, err = self._conn.recv()
            except (EOFError, OSError):
                raise self._died(name) from None
            self._pending.pop(0)
            if err is not None and failed is None:
                failed = FigureWorkerError(f"figure worker: {done} not drawn: {err}")
        self.stop()
        if failed is not None:
            raise failed

    def stop(self) -> None:
        """End the worker now (SIGTERM: it is idle after :meth:`finish`, or the parent failed or was
        interrupted) and reap it, so it writes nothing after this returns; a worker still warming
        up takes the signal when its imports are done."""
        if self._proc.exitcode is None:
            self._proc.terminate()
            self._proc.join()
        self._conn.close()


def wanted(default: str = "worker") -> bool:
    """Whether this run draws in a worker: ``NATSYNTH_FIGURES`` (``worker`` or ``inline``) or
    ``default``; only on Linux, and never when this process runs other threads
    (a caller's: a fork copies only this one, and a lock another holds would stay held in the
    worker; the command itself forks before its first thread)."""
    mode = os.environ.get(ENV, default).strip().lower()
    if mode not in ("worker", "inline"):
        from .errors import CLIError

        raise CLIError(f"environment variable {ENV}: {mode!r} is not a figure mode; expected worker or inline")
    # Linux only: macOS's system libraries (Accelerate, the Objective-C runtime) are not fork-safe,
    # which is why Python spawns there by default
    return mode == "worker" and sys.platform.startswith("linux") and threading.active_count() == 1


def draw(worker: FigureWorker | None, name: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
    """``fn(*args, **kwargs)`` in ``worker`` if there is one, else here and now."""
    if worker is None:
        fn(*args, **kwargs)
    else:
        worker.submit(name, fn, *args, **kwargs)


#: the worker natsynth.cli forked at start-up for a ``run`` / ``check`` (:func:`start_early`), until
#: the run takes it (:func:`take_early`) or the command ends without it (:func:`stop_early`)
_early: list[FigureWorker] = []


def start_early() -> None:
    """Fork the run's figure worker now, if this run draws in one (:func:`wanted`; a bad
    ``NATSYNTH_FIGURES`` is left for the command itself to report): right after numpy loads,
    before the rest of natsynth and the spec, so its matplotlib import starts ~0.1 s earlier (on
    a first run after install, while this process compiles natsynth's bytecode: ~0.5 s)."""
    try:
        if _early or not wanted():
            return
    except Exception:  # noqa: BLE001 - the CLIError comes again, in its place, from the run
        return
    _early.append(FigureWorker())


def take_early() -> FigureWorker | None:
    """The worker :func:`start_early` forked (the caller now stops it), or None."""
    return _early.pop() if _early else None


def stop_early() -> None:
    """End a worker forked early that no run took (help, a usage error, a refused command)."""
    while _early:
        _early.pop().stop()
