"""Stored start sets of the problem families (synth.homotopy.families): a family's generic
solution set, found once by monodromy at a random complex parameter point, kept in a small npz
keyed by the family's structure key, so that every later instance tracks only those paths.

Where: the package's own ``synth/homotopy/data/<start_file>`` for the bundled families, else the
user cache ``$XDG_CACHE_HOME/natsynth/start_sets/`` (``~/.cache/natsynth/start_sets/`` without
it; ``NATSYNTH_CACHE`` overrides the folder), written atomically (natsynth.base.files.atomic_write_bytes, the one
atomic writer). A file is checked before use: its key, its shapes, finite values
and every point a solution at its parameters (relative residual ≤ 1e-10); one that fails is
ignored (the cache) or an error (the package's).
"""

from __future__ import annotations

import io
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from natsynth.base.files import atomic_write_bytes

from .tracker import monodromy, relative_residual, start_pair

DATA = Path(__file__).resolve().parent / "data"
MAX_BYTES = 64 * 2**20


@dataclass
class FamilyStart:
    key: str
    p: np.ndarray                 # (k,) complex: the generic parameter point
    x: np.ndarray                 # (N, n) complex: every solution there
    stats: dict = field(default_factory=dict)   # loops, paths, seconds, seed, history

    def save(self, path: str | Path) -> None:
        """Atomic: a reader sees the old file or the new one, never half of one."""
        buf = io.BytesIO()
        np.savez_compressed(buf, key=np.array(self.key), p=self.p, x=self.x,
                            loops=self.stats.get("loops", 0), paths=self.stats.get("paths", 0),
                            seconds=self.stats.get("seconds", 0.0), seed=self.stats.get("seed", 0),
                            history=np.array(self.stats.get("history", []), int))
        atomic_write_bytes(path, buf.getvalue())   # the one atomic writer

    @classmethod
    def load(cls, path: str | Path) -> FamilyStart:
        from ..spec.files import read_regular_file

        d = np.load(io.BytesIO(read_regular_file(path, limit=MAX_BYTES, field="start")), allow_pickle=False)
        stats = {k: (d[k].tolist() if k in d.files else None) for k in ("loops", "paths", "seconds", "seed", "history")}
        return cls(str(d["key"]), d["p"].astype(complex), d["x"].astype(complex), stats)


def cache_dir() -> Path:
    if os.environ.get("NATSYNTH_CACHE"):
        return Path(os.environ["NATSYNTH_CACHE"]) / "start_sets"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "natsynth" / "start_sets"


def check(fam, s: FamilyStart) -> str | None:
    """Why ``s`` is not a start set of ``fam`` (None: it is)."""
    if s.key != fam.key:
        return f"made for family {s.key!r}, not {fam.key!r}"
    if s.p.shape != (fam.k,) or s.x.ndim != 2 or s.x.shape[1] != fam.n or not len(s.x):
        return f"shapes p {s.p.shape}, x {s.x.shape}; the family has {fam.k} parameters, {fam.n} unknowns"
    if not (np.all(np.isfinite(s.x)) and np.all(np.isfinite(s.p))):
        return "holds values that are not finite"
    res = relative_residual(fam.F, s.x, s.p)
    if res.max() > 1e-10:
        return f"a point is no solution at its parameters (relative residual {res.max():.1e})"
    return None


def compute(fam, seed: int = 0, log=None) -> FamilyStart:
    """The family's generic solution set by monodromy from one generic start pair."""
    t0 = time.perf_counter()
    x0, p0 = start_pair(fam.F, fam.n, fam.k, seed=seed)

    def tick(loops, found):
        log and log(f"  monodromy ({fam.key}): loop {loops}, {found} solutions, {time.perf_counter() - t0:.0f} s")
    S, stats = monodromy(fam.F, x0[None], p0, seed=seed, expected=fam.expected, progress=tick)
    return FamilyStart(fam.key, p0, S, {**stats, "seed": seed})


def get(fam, log=None, compute_missing: bool = True) -> tuple[FamilyStart | None, str]:
    """(the family's start set, where it came from: "package", "cache" or "computed")."""
    bundled = DATA / fam.start_file
    if bundled.is_file():
        s = FamilyStart.load(bundled)
        why = check(fam, s)
        if why:
            raise RuntimeError(f"{bundled}: {why}")
        return s, "package"
    cached = cache_dir() / fam.start_file
    if cached.is_file():
        try:
            s = FamilyStart.load(cached)
            why = check(fam, s)
        except Exception as e:   # a damaged cache entry is recomputed, not fatal
            s, why = None, f"unreadable ({type(e).__name__})"
        if not why:
            return s, "cache"
        log and log(f"  start set {cached}: {why}; recomputing")
    if not compute_missing:
        return None, "missing"
    s = compute(fam, log=log)
    s.save(cached)
    log and log(f"  start set of {fam.key}: {len(s.x)} solutions, stored in {cached}")
    return s, "computed"
