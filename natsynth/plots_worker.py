"""A run's figures drawn in a second process, concurrently with the rest of the run.

``natsynth run`` spends about half its time in matplotlib (its import and two figures) and Pillow
(the GIF). A worker forked when the run starts imports them while the synthesis runs, then draws
each figure as soon as its inputs exist while the parent goes on with the checks, the CSV files
and the verdict. The parent waits for every figure before it writes ``report.html`` (which embeds
them) and before the output set is committed, so the command returns only when every file is
written; the worker writes into the run's own staging folder through natsynth's one atomic writer,
so nothing is mixed between runs.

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
    Agg canvas, Pillow's GIF writer and the default font)."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401
    from PIL import GifImagePlugin, Image, ImageDraw, ImageFont, PngImagePlugin  # noqa: F401

    ImageFont.load_default(size=13)


def _serve(conn, warm: bool) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # the parent decides; it kills us with SIGTERM
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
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
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    threading.Thread(target=read, name="natsynth figures: jobs", daemon=True).start()
    try:
        if warm:
            with contextlib.suppress(Exception):    # a failed warm-up shows in the first job instead
                _warm()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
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


class FigureWorker:
    """One forked process drawing figures in submission order (:meth:`submit`), waited for by
    :meth:`finish`; :meth:`stop` ends it whatever state it is in (idempotent)."""

    def __init__(self, warm: bool = True) -> None:
        """``warm``: import matplotlib and Pillow at once, before the first figure is asked for."""
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, warm), name="natsynth figures", daemon=True)
        self._proc.start()
        child.close()
        self._pending: list[str] = []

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
