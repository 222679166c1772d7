"""A model of a known family (synth.homotopy.families) solved from its stored start set: one
parameter homotopy per stored solution, on the vectorised tracker, twice (two random γ: the
certificate that the set is stable), the paths lost on both routes re-solved by the family's
Bertini fallback when it has one; every endpoint mapped one-to-one to the natural-coordinate
unknowns and sorted, polished and classified like every other homotopy run
(:func:`synth.homotopy._solutions`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import startstore
from .tracker import dedupe, track_parameter


@dataclass
class FamilyEndpoints:
    """The finite endpoints in the model's polynomial unknowns, like engine.Endpoints."""

    x: np.ndarray
    singular: np.ndarray
    n_paths: int
    at_infinity: int
    failed: int
    seconds: float
    src: None = None


@dataclass
class FamilyRun:
    y: np.ndarray            # (N, n) distinct finite endpoints in the family's unknowns
    singular: np.ndarray
    n_paths: int
    at_infinity: int
    failed: int              # lost on both routes and not recovered
    from_bertini: int        # endpoints only the fallback found
    source: str              # where the start set came from
    note: str
    seconds: float


def _same(a: np.ndarray, b: np.ndarray, tol: float = 1e-8) -> tuple[int, int]:
    """(points of a not in b, points of b not in a), relative max-norm distance."""
    def missing(u, v):
        if not len(v):
            return len(u)
        return int(sum(np.abs(v - y).max(axis=1).min() > tol * max(1.0, np.abs(y).max()) for y in u))
    return missing(a, b), missing(b, a)


def solve_family(fam, p_target: np.ndarray, *, gamma_seed: int = 0, log: Callable[[str], None] | None = None,
                 progress: Callable[[int, int], None] | None = None, fallback: bool = True) -> FamilyRun:
    """Every finite solution of ``fam`` at ``p_target`` (see the module doc)."""
    t0 = time.perf_counter()
    start, source = startstore.get(fam, log)
    m = len(start.x)
    log and log(f"  family {fam.key}: {m} stored solutions ({source}); tracking {m} paths, twice (two γ)")
    routes = []
    for k in range(2):
        tick = None if progress is None else (lambda d, t, k=k: progress(k * m + d, 2 * m))
        routes.append(track_parameter(fam.F, start.x, start.p, p_target, seed=2 * gamma_seed + k, progress=tick))
    a, b = routes
    ya, yb = a.x[a.ok | a.singular], b.x[b.ok | b.singular]
    only_a, only_b = _same(dedupe(ya), dedupe(yb))
    note = (f"two γ: the same {len(dedupe(ya))} finite endpoints" if only_a == only_b == 0 else
            f"two γ DISAGREE: {only_a} endpoints only on the first, {only_b} only on the second")
    y = dedupe(np.concatenate([ya, yb]))
    # lost: endpoints neither route reached. A start need not end at the same endpoint on two γ
    # (the routes differ by monodromy), so the union counts, not the paths' indices
    at_inf = int(min(a.diverged.sum(), b.diverged.sum()))
    lost = 0 if len(y) + at_inf >= m else int(min(a.failed.sum(), b.failed.sum(), m - len(y) - at_inf))
    from_bertini = 0
    if lost and fallback and hasattr(fam, "bertini_solutions"):
        log and log(f"  {lost} paths lost on both routes: Bertini 2 fallback")
        extra = fam.bertini_solutions(p_target, gamma_seed)
        if extra is None:
            note += f"; {lost} paths lost on both routes (Bertini 2 fallback not available here)"
        else:
            new = dedupe(np.concatenate([y, extra]))
            from_bertini = len(new) - len(y)
            y, lost = new, 0 if len(new) >= m else max(lost - from_bertini, 0)
            note += f"; Bertini 2 fallback for the lost paths added {from_bertini} endpoints"
    elif lost:
        note += f"; {lost} paths lost on both routes (no Bertini 2 fallback: not installed or not real)"
    else:
        note += "; no path lost (Bertini 2 fallback not needed)"
    # a point reached on either route; singular if either route said so
    sing = np.array([any(np.abs(r.x[r.singular] - q).max(axis=1).min() <= 1e-6 * max(1.0, np.abs(q).max())
                         for r in routes if r.singular.any()) for q in y], bool) if len(y) else np.zeros(0, bool)
    return FamilyRun(y, sing, 2 * m, at_inf, lost, from_bertini, source, note, time.perf_counter() - t0)


def family_endpoints(fam, problem, ps, run: FamilyRun) -> FamilyEndpoints:
    """The family's endpoints as the model's polynomial unknowns (ps.to_poly_x of to_model_x)."""
    xs = [ps.to_poly_x(fam.to_model_x(problem, y)) for y in run.y]
    x = np.array(xs) if xs else np.zeros((0, ps.nx), complex)
    return FamilyEndpoints(x, run.singular, run.n_paths, run.at_infinity, run.failed, run.seconds)
