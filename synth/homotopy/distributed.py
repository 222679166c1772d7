"""Path tracking distributed over Dask workers, by paths.

A parameter homotopy tracks every start independently, so the starts are cut into chunks and
each chunk is one Dask task running :func:`synth.homotopy.engine.track` with one Bertini thread
(the worker processes are the parallelism). The task ships the polynomial system itself (plain
picklable data: the compiled problem and the :class:`~synth.homotopy.polynomial.Poly` rows), so any
scheduler works: ``dask.distributed.LocalCluster(processes=True)`` or a remote one. The endpoints
come back in the order of the starts; a chunk that raises counts its paths as failed, never lost.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .engine import Endpoints, track
from .polynomial import PolySystem


def _track_chunk(ps: PolySystem, starts: np.ndarray, p_start: np.ndarray, p_target: np.ndarray) -> dict[str, Any]:
    """One task: the endpoints of ``starts`` as plain arrays (one Bertini thread)."""
    import numpy as _np

    _np.seterr(all="ignore")
    e = track(ps, starts, p_start, p_target, workers=1)
    return {"x": e.x, "singular": e.singular, "n_paths": e.n_paths, "at_infinity": e.at_infinity,
            "failed": e.failed, "seconds": e.seconds}


def chunks_of(n: int, n_chunks: int) -> list[slice]:
    """``n`` starts in ``n_chunks`` contiguous, nearly equal slices (none empty)."""
    n_chunks = max(1, min(n_chunks, n))
    edges = np.linspace(0, n, n_chunks + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _submit(client: Any, ps_f: Any, starts: np.ndarray, p_start: np.ndarray, p_target: np.ndarray,
            n_chunks: int) -> list[tuple[slice, Any]]:
    return [(s, client.submit(_track_chunk, ps_f, starts[s], p_start, p_target, pure=False))
            for s in chunks_of(len(starts), n_chunks)]


def _gather(nx: int, futs: list[tuple[slice, Any]], t0: float) -> Endpoints:
    import time

    xs, sing = [], []
    inf = fail = paths = 0
    for s, f in futs:
        try:
            r = f.result()
        except Exception:   # a chunk whose worker died or whose tracker raised: its paths failed
            fail += s.stop - s.start
            paths += s.stop - s.start
            continue
        if len(r["x"]):
            xs.append(r["x"])
            sing.append(r["singular"])
        inf += r["at_infinity"]
        fail += r["failed"]
        paths += r["n_paths"]
    x = np.concatenate(xs) if xs else np.zeros((0, nx), complex)
    sg = np.concatenate(sing) if sing else np.zeros(0, bool)
    return Endpoints(x, sg, paths, inf, fail, time.perf_counter() - t0)


def _default_chunks(client: Any) -> int:
    return 2 * max(1, sum(client.nthreads().values()))


def track_targets(ps: PolySystem, starts: np.ndarray, p_start: np.ndarray, targets: list[np.ndarray],
                  client: Any | None = None, n_chunks: int | None = None) -> list[Endpoints]:
    """Follow one stored solution set to each of several targets (e.g. pivots moving step by step):
    every (target, start) pair is an independent path, so the chunks of all targets are submitted
    at once and the workers never wait for a target to finish; serial (one Bertini thread)
    without a client. ``seconds`` of each result is the wall time until that target's endpoints
    were all in."""
    import time

    starts = np.asarray(starts, complex)
    if client is None:
        return [track(ps, starts, p_start, np.asarray(t, complex), workers=1) for t in targets]
    t0 = time.perf_counter()
    [ps_f] = client.scatter([ps], broadcast=True)
    n = n_chunks or max(1, _default_chunks(client) // max(1, len(targets)))
    futs = [_submit(client, ps_f, starts, p_start, np.asarray(t, complex), n) for t in targets]
    return [_gather(ps.nx, f, t0) for f in futs]
