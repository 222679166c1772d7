"""The Dask side: a LocalCluster by default (one single-threaded process per core), any running
scheduler by address; batches submitted as tasks, progress on stderr (natsynth.progress), results in task order.

Worker death is the scheduler's business: distributed re-runs the lost tasks on the remaining
workers (up to ``distributed.scheduler.allowed-failures`` times), so every batch comes back or
the run fails loudly. A task that raises is retried ``retries`` times, then the error surfaces.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from natsynth.synth.cli import CLIError

from ..progress import Stage

#: seconds to wait for a scheduler given by address before saying it cannot be reached
CONNECT_TIMEOUT_S = 5.0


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
        try:
            c = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except Exception as e:  # OSError, TimeoutError, ValueError for a bad protocol: all one line
            raise CLIError(f"--scheduler {scheduler}: cannot reach the scheduler within "
                           f"{CONNECT_TIMEOUT_S:g} s ({type(e).__name__}: {str(e).splitlines()[0][:120]})") from None
        try:
            yield c
        finally:
            c.close()
        return
    n = workers or default_workers()
    env = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=50, env=env)
    c = Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def run_tasks(c: Any, fn: Callable, args: Sequence[tuple], label: str, weights: Sequence[int] | None = None,
              shared: dict[str, Any] | None = None, retries: int = 2) -> list[Any]:
    """``[fn(*shared_values, *a) for a in args]`` on the cluster, in the order of ``args``.

    ``shared`` values (e.g. the model) are scattered once and passed first to every call.
    ``weights[i]`` is what task ``i`` counts for on the progress bar (its number of starts).
    """
    from distributed import as_completed

    # shared values travel inside every task rather than scattered once: a scattered value lives on
    # workers only, so a worker killed mid-run could take the only copy with it (and a broadcast
    # scatter to a dying worker fails); the model is a few kB against batches of many starts
    sh = list((shared or {}).values())
    futs = [c.submit(fn, *sh, *a, retries=retries, pure=False) for a in args]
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
