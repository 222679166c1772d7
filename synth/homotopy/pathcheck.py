"""Every path of a parameter homotopy accounted for: path jumping found and undone, ill-conditioned
ends settled by the Cauchy endgame (:mod:`synth.homotopy.endgame`), the rest sent to a fallback.

Over a generic target every start solution's path ends at its own nonsingular root. Two paths
that end at one point (or, with ``key``, at one orbit of a symmetry group that commutes with the
tracking) therefore show that at least one of them jumped — the step rule let the corrector
converge onto a neighbouring path — unless the point is a genuine multiple root, which is then
singular. The check: the paths that did not end regular and every path of a coinciding pair are
tracked again on the *same* route (same γ: a second γ would permute the endpoints by monodromy,
so per path it proves nothing) with a tighter step rule (TIGHT), until the endpoints are
distinct; what is still not regular goes through the Cauchy endgame, which tells a regular
ill-conditioned end (cycle 1) from a singular one (cycle c ≥ 2, with the number of paths ending
there) and from one at infinity. What the endgame cannot settle goes to ``fallback`` (Bertini 2
for the nine-point family) or stays ``unresolved``, and a run with an unresolved path is not
certified complete.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import endgame
from .tracker import System, Tracked, track_parameter

#: the re-tracking rules, tighter in turn: (predictor tolerance, largest step). The default rule
#: is (1e-3, 1); on the nine-point instance (1e-5, 0.02) undid 3 of 3 jumps at 2-3x the steps
TIGHT = ((1e-5, 0.02), (1e-6, 0.005))


@dataclass
class Checked:
    """Per path: the endpoint (NaN where none), ``kind`` (regular / singular / infinity /
    unresolved), the cycle number (1 for an endpoint the tracker found regular), how it was
    settled (``how``: direct, tight 1, tight 2, endgame, fallback, or why unresolved)."""

    x: np.ndarray
    kind: np.ndarray
    cycle: np.ndarray
    how: np.ndarray
    cond: np.ndarray
    seconds: float
    log: list = field(default_factory=list)

    def count(self, kind: str) -> int:
        return int((self.kind == kind).sum())

    @property
    def complete(self) -> bool:
        return not (self.kind == "unresolved").any()


def coinciding(keys: np.ndarray, mask: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """Rows (among ``mask``) whose key another row of ``mask`` shares (relative max-norm ``tol``)."""
    out = np.zeros(len(keys), bool)
    idx = np.flatnonzero(mask)
    if idx.size < 2:
        return out
    k = keys[idx]
    sc = 1 + np.abs(k).max(axis=1)
    for s in range(0, idx.size, 256):
        d = np.abs(k[s:s + 256, None, :] - k[None]).max(axis=2) / sc[s:s + 256, None]
        d[np.arange(d.shape[0]), s + np.arange(d.shape[0])] = np.inf
        out[idx[s:s + 256]] = d.min(axis=1) <= tol
    return out


def check(F: System, x0: np.ndarray, p0: np.ndarray, p1: np.ndarray, gamma: complex, first: Tracked, *,
          key: Callable[[np.ndarray], np.ndarray] | None = None, fallback=None,
          log: Callable[[str], None] | None = None) -> Checked:
    """Settle every path of ``first`` (the route x0 at p0 → p1 with ``gamma``; module doc).
    ``key(x)`` (m, q): what must differ between paths (default x itself); ``fallback(idx)`` →
    (x (k, n), ok (k,), note) for the paths still unresolved, or None / a reason with nothing to offer."""
    t0 = time.perf_counter()
    key = key or (lambda y: y)
    m, n = x0.shape
    x, ok = first.x.copy(), first.ok.copy()
    how = np.where(ok, "direct", "").astype(object)
    cond = np.array(first.cond, float)
    notes: list[str] = []

    def keys(y):
        k = np.full((len(y), key(y[:1]).shape[1]), np.nan + 0j)
        fin = np.all(np.isfinite(y), axis=1)
        k[fin] = key(y[fin])
        return k
    for level, tight in enumerate(TIGHT, 1):
        sus = ~ok | coinciding(keys(x), ok)
        if not sus.any():
            break
        r = track_parameter(F, x0[sus], p0, p1, gamma=gamma, tight=tight)
        x[sus], ok[sus], cond[sus] = r.x, r.ok, r.cond
        how[sus] = np.where(r.ok, f"tight {level}", "")
        notes.append(f"tight rule {tight}: {int(sus.sum())} suspect paths re-tracked, {int(r.ok.sum())} regular")
    kind = np.where(ok, "regular", "unresolved").astype(object)
    cycle = np.where(ok, 1, 0)
    sus = ~ok | coinciding(keys(x), ok)
    if sus.any():
        e = endgame.parameter(F, x0[sus], p0, p1, gamma)
        x[sus], cycle[sus], cond[sus] = e.x, e.cycle, e.cond
        kind[sus] = np.where(e.kind == "failed", "unresolved", e.kind)
        how[sus] = np.where(e.kind == "failed", "endgame failed", "endgame")
        kinds = ("regular", "singular", "infinity", "failed")
        notes.append(f"Cauchy endgame on {int(sus.sum())} paths: "
                     + ", ".join(f"{int((e.kind == k).sum())} {k}" for k in kinds))
    # regular endpoints must be distinct; singular ones may share a point (a multiple root)
    reg = kind == "regular"
    bad = coinciding(keys(x), reg) | (kind == "unresolved")
    kind[bad], how[bad & (how != "endgame failed")] = "unresolved", "coincides with another regular endpoint"
    if bad.any() and fallback is not None:
        got = fallback(np.flatnonzero(bad))
        if got is None or isinstance(got, str):   # nothing to offer (a string: why)
            notes.append(f"{int(bad.sum())} paths unresolved; {got or 'no fallback available'}")
        else:
            y, yok, note = got
            idx = np.flatnonzero(bad)
            x[idx[yok]], kind[idx[yok]], how[idx[yok]], cycle[idx[yok]] = y[yok], "regular", "fallback", 1
            notes.append(note)
            again = coinciding(keys(x), kind == "regular") & (how == "fallback")
            kind[again], how[again] = "unresolved", "fallback endpoint coincides with another"
    x[kind == "unresolved"] = np.nan
    if notes:
        notes.append(f"path check: {time.perf_counter() - t0:.1f} s")
    for s in notes:
        log and log("  " + s)
    return Checked(x, kind, cycle, how, cond, time.perf_counter() - t0, notes)
