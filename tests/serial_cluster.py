"""An in-process stand-in for natsynth.explore.cluster (tests of the output path only).

``install(monkeypatch_or_None)`` replaces ``cluster.client`` and ``cluster.run_tasks`` by serial
calls in this process: the tasks are the real ones (solves, classification, MuJoCo proofs, Monte
Carlo samples), only the Dask scheduling is gone — a LocalCluster costs seconds to start, and a
forked test child must not inherit an event-loop thread.
"""

from __future__ import annotations

import contextlib


class _Done:
    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


class SerialClient:
    def scheduler_info(self):
        return {"workers": {"serial": {}}}

    def submit(self, fn, *args, pure=False, retries=0):  # noqa: ARG002 — Dask's signature
        return _Done(fn(*args))


@contextlib.contextmanager
def client(workers=None, scheduler=None):  # noqa: ARG001
    yield SerialClient()


def run_tasks(c, fn, args, label, weights=None, shared=None, retries=2):  # noqa: ARG001
    sh = list((shared or {}).values())
    return [fn(*sh, *a) for a in args]


def install(monkeypatch=None) -> None:
    import natsynth.explore.cluster as cluster

    patch = monkeypatch.setattr if monkeypatch is not None else (lambda o, n, v: setattr(o, n, v))
    patch(cluster, "client", client)
    patch(cluster, "run_tasks", run_tasks)

