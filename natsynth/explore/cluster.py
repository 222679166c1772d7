"""The Dask side: a LocalCluster by default (one single-threaded process per core), any running
scheduler by address; batches submitted as tasks, progress on stderr (natsynth.progress), results in task order.

Worker death is the scheduler's business: distributed re-runs the lost tasks on the remaining
workers (up to ``distributed.scheduler.allowed-failures`` times), so every batch comes back or
the run fails loudly. A task that raises is retried ``retries`` times, then the error surfaces.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from natsynth.errors import CLIError

from ..progress import Stage

#: seconds, in all, for a scheduler given by address to connect, answer the Dask protocol
#: (an ``identity`` request) and report at least one worker; beyond it the run stops in one line
SCHEDULER_TIMEOUT_S = 10.0


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


@contextmanager
def client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: connected to ``scheduler`` (``tcp://host:8786``), else to a new
    LocalCluster of ``workers`` processes with one thread each (our solves hold the GIL; BLAS is
    held to one thread, see natsynth.cli)."""
    import logging

    from distributed import Client, LocalCluster

    for name in ("distributed", "distributed.worker", "distributed.nanny", "distributed.scheduler"):
        logging.getLogger(name).setLevel(logging.ERROR)
    if scheduler is not None:
        if "://" not in scheduler or not scheduler.split("://", 1)[1]:
            raise CLIError(f"--scheduler {scheduler!r}: expected an address like tcp://host:8786")
        deadline = time.monotonic() + SCHEDULER_TIMEOUT_S
        probe_scheduler(scheduler, SCHEDULER_TIMEOUT_S)
        try:
            c = Client(scheduler, timeout=max(deadline - time.monotonic(), 1.0))
        except Exception as e:  # OSError, TimeoutError, ValueError for a bad protocol: all one line
            raise CLIError(f"--scheduler {scheduler}: cannot reach the scheduler within "
                           f"{SCHEDULER_TIMEOUT_S:g} s ({_first_line(e)})") from None
        try:
            yield c
        finally:
            c.close()
        return
    n = workers or default_workers()
    env = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with lean_cluster():
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=50, env=env)
    c = Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


#: Dask's own periodic work in the processes of a LocalCluster, eased (every worker, its nanny
#: and the scheduler; they share the cores with the solves): no statistical profile (Dask samples
#: every worker's stack every 10 ms for its dashboard, which explore does not show: 1-2 ms of CPU
#: per start of Example 1 on the worker, 10-20 %, measured at load 12, one worker, batches of 32);
#: the event loop's tick at 1 s, not 20 ms (a diagnostic of a blocked loop: it still warns past
#: its 3 s limit); the system monitor's psutil samples (the dashboard's) every 5 s, not 0.5 s.
#: The last two: an idle 2-worker cluster took 7.4 % of one core, with them 2.8 %.
LEAN = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
        "distributed.admin.system-monitor.interval": "5s"}


@contextmanager
def lean_cluster() -> Iterator[None]:
    """A cluster started inside runs with :data:`LEAN`: the spawned workers receive the
    configuration at their start, the scheduler and the nannies read it as they are made; this
    process's own configuration is as it was afterwards."""
    import dask

    with dask.config.set(LEAN):
        yield


def _first_line(e: BaseException) -> str:
    text = str(e).splitlines()[0][:120] if str(e).strip() else ""
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def probe_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT_S) -> int:
    """The number of workers of the Dask scheduler at ``address``, asked in the Dask protocol
    itself (``identity``) under one total deadline. A TCP connect alone proves nothing: an HTTP
    server or a socket that accepts and never answers connected within the old 5 s limit and
    then held ``Client()`` for ever, and a scheduler with no workers took tasks it never ran."""
    import asyncio

    from distributed.comm import connect

    async def ask() -> Any:
        # the connect gives up first, so a refused port says so rather than "no answer"
        comm = await connect(address, timeout=0.8 * timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    where = f"--scheduler {address}"
    try:
        info = asyncio.run(asyncio.wait_for(ask(), timeout))
    except TimeoutError:
        raise CLIError(f"{where}: no answer in the Dask protocol within {timeout:g} s "
                       f"(not a Dask scheduler, or a stalled one)") from None
    except OSError as e:  # refused, unknown host, closed mid-handshake
        raise CLIError(f"{where}: cannot reach the scheduler within {timeout:g} s ({_first_line(e)})") from None
    except Exception as e:  # a reply that is not the Dask protocol, a bad address: one line
        raise CLIError(f"{where}: not a Dask scheduler ({_first_line(e)})") from None
    if not isinstance(info, dict) or info.get("type") != "Scheduler":
        kind = info.get("type") if isinstance(info, dict) else type(info).__name__
        raise CLIError(f"{where}: answered as {kind!r}, not as a Dask scheduler")
    n = info.get("n_workers", len(info.get("workers") or {}))
    if not isinstance(n, int) or n < 1:
        raise CLIError(f"{where}: the scheduler has no workers (start some: dask worker {address})")
    return n


def run_tasks(c: Any, fn: Callable, args: Sequence[tuple], label: str, weights: Sequence[int] | None = None,
              shared: dict[str, Any] | None = None, retries: int = 2) -> list[Any]:
    """``[fn(*shared_values, *a) for a in args]`` on the cluster, in the order of ``args``.

    ``shared`` values (e.g. the model) are pickled once and passed first to every call.
    ``weights[i]`` is what task ``i`` counts for on the progress bar (its number of starts).
    """
    # shared values travel inside every task rather than scattered once: a scattered value lives on
    # workers only, so a worker killed mid-run could take the only copy with it (and a broadcast
    # scatter to a dying worker fails). They travel pickled once, here, as bytes: Dask ships bytes
    # as they are, where it pickled the model again for every task (benchmarks/explore.py,
    # "shipping": a task with the model as an object cost ~1.6x an empty one, as bytes ~1.1x,
    # as a scattered future the same; load 15-20)
    import cloudpickle  # Dask's own pickler for what plain pickle refuses
    from distributed import as_completed

    blob = cloudpickle.dumps(list(shared.values()), protocol=5) if shared else None
    futs = [c.submit(_call, fn, blob, *a, retries=retries, pure=False) for a in args]
    index = {f.key: i for i, f in enumerate(futs)}
    out: list[Any] = [None] * len(futs)
    # natsynth.progress: lines on stderr once the tasks take longer than ~2 s
    try:
        with Stage(label, sum(weights) if weights else len(futs)) as bar:
            for f in as_completed(futs):
                i = index[f.key]
                try:
                    out[i] = f.result()
                except Exception as e:  # after the retries: one line, not a traceback from the cluster
                    raise CLIError(f"{label}: task {i} failed on the cluster after {retries} retries: "
                                   f"{type(e).__name__}: {str(e).splitlines()[0][:200] if str(e) else ''}",
                                   1) from None
                bar.advance(weights[i] if weights else 1)
    finally:
        for f in futs:
            f.release()
    return out


def _call(fn: Callable, blob: bytes | None, *a: Any) -> Any:
    """On a worker: ``fn(*shared, *a)`` with the shared values unpickled for this task alone (a
    task never sees another's objects, as when they travelled as objects). The worker's first
    task freezes its heap as it is then (:func:`_freeze_heap`)."""
    import pickle

    if not _FROZEN:
        _freeze_heap()
    return fn(*(pickle.loads(blob) if blob is not None else ()), *a)


#: whether this process has frozen its heap (:func:`_freeze_heap`)
_FROZEN: list[bool] = []


def _freeze_heap() -> None:
    """In a Dask worker: move every object alive now (the imports: numpy, numba, scipy, Dask's
    own; ~180,000 objects) out of the cyclic garbage collector's view (``gc.freeze``), once. The
    starts leave cyclic garbage (~150 objects a start of Example 1), so the collector runs, and
    each full collection walked that whole heap: ~190 ms, about once every 500 starts, and the
    middle generation's too, ~0.1-0.5 ms a start in all (benchmarks/explore.py's per-start
    profile, ``gc``). Garbage already dead at that moment stays, once, bounded
    (no collection first: that is the 190 ms walk). Outside a worker (a test calling ``_call`` in
    its own process) nothing is changed."""
    import gc

    try:
        from distributed import get_worker

        get_worker()
    except (ImportError, ValueError):
        return
    gc.freeze()
    _FROZEN.append(True)
