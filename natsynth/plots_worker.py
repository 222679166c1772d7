"""A run's figures drawn in a second process, concurrently with the rest of the run.

``natsynth run`` spends about half its time in matplotlib (its import and two figures) and Pillow
(the GIF). A worker forked when the run starts imports matplotlib while the synthesis runs, then
draws each matplotlib figure as soon as its inputs exist while the parent goes on with the checks,
the CSV files, ``motion.gif`` (Pillow alone: cheap to import, and the worker is busy with the
figures all that time) and the verdict. Its first job, before its warm-up, can be a value the
parent needs soon (``prefetch``: the provenance's installed versions). The parent waits for
every figure before it writes ``report.html`` (which embeds them) and before the output set is
committed, so the command returns only when every file is written; the worker writes into the
run's own staging folder through natsynth's one atomic writer, so nothing is mixed between runs.

Failure: a figure that raises in the worker, or a worker that dies, is raised in the parent as
:class:`FigureWorkerError` (one line through the CLI's error path, exit 3, as a figure failing in
process is). Interrupt: the worker ignores SIGINT (the terminal sends it to the whole process
group; the parent's handler raises ``Interrupted`` and :meth:`FigureWorker.stop` kills the worker
before the staging folder is discarded) and dies on SIGTERM.

Fork (Linux only), not spawn: the child inherits the loaded numpy and natsynth (spawn would import them again,
~0.5 s), and the run forks once, before any thread of its own (the progress timer) exists.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import signal
import sys
import threading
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


def _serve(conn, warm: bool, prefetch: Callable[[], Any] | None = None) -> None:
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
        if prefetch is not None:                    # the parent's look-up, first: it is waited for
            try:
                value = prefetch()
            except Exception:  # noqa: BLE001 - the parent then looks it up itself
                value = None
            conn.send((_PREFETCH, value))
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


#: the name of the worker's first message when it computes a value for the parent (:meth:`FigureWorker.prefetched`)
_PREFETCH = "(prefetch)"


class FigureWorker:
    """One forked process drawing figures in submission order (:meth:`submit`), waited for by
    :meth:`finish`; :meth:`stop` ends it whatever state it is in (idempotent)."""

    def __init__(self, warm: bool = True, prefetch: Callable[[], Any] | None = None) -> None:
        """``warm``: import matplotlib and Pillow at once, before the first figure is asked for.
        ``prefetch`` (a module-level function): called in the worker first, before its warm-up,
        while this process goes on; its value is :meth:`prefetched` (work the parent needs soon
        and the worker has time for: it waits for its first figure anyway)."""
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, warm, prefetch), name="natsynth figures",
                                 daemon=True)
        # forked with SIGINT and SIGTERM blocked (the child unblocks them once its own handlers are
        # set, _serve); here they wait the fork's few microseconds and then reach our handlers
        held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            self._proc.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
        child.close()
        self._pending: list[str] = []
        self._prefetch = prefetch is not None       # its message not yet received

    def prefetched(self) -> Any:
        """``prefetch()`` as the worker computed it, or None if it is not ready yet (never waited
        for: the caller then computes it itself), failed, or there was none."""
        if not self._prefetch or not self._conn.poll(0):
            return None
        return self._take_prefetch()

    def _take_prefetch(self) -> Any:
        self._prefetch = False
        try:
            name, value = self._conn.recv()
        except (EOFError, ConnectionError):         # died: finish() says so, naming a figure
            return None
        return value if name == _PREFETCH else None

    def submit(self, name: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
        """Draw ``fn(*args, **kwargs)`` in the worker (``fn`` a module-level function, its
        arguments picklable); ``name`` (the file it writes) names it in a failure."""
        try:
            self._conn.send((name, fn, args, kwargs))
        except (BrokenPipeError, ConnectionError):
            raise self._died(name) from None
        self._pending.append(name)

    def _died(self, name: str) -> FigureWorkerError:
        self._proc.join(timeout=5)
        return FigureWorkerError(f"figure worker exited with code {self._proc.exitcode} before drawing {name}")

    def finish(self) -> None:
        """Wait for every submitted figure; the first failure is raised (its file named)."""
        failed = None
        if self._prefetch:
            self._take_prefetch()                   # the first message, if prefetched() did not take it
        while self._pending:
            name = self._pending[0]
            try:
                done, err = self._conn.recv()
            except (EOFError, ConnectionError):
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
        if self._proc.pid is not None and self._proc.exitcode is None:
            self._proc.terminate()
            self._proc.join()
        with contextlib.suppress(OSError):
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
