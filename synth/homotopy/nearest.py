"""The nearest defect-free exact designs of a five-point path four-bar with its pivots free.

The pivots p = (xA, yA, xB, yB) are the parameters of the five-point family
(synth.homotopy.families.fourbar_path5, seen through :mod:`synth.homotopy.nearest_path5`); for
every p the exact designs are the real points of a finite solution set, found *completely* by a
parameter homotopy from the family's stored generic solution set (synth.homotopy.startstore) with
the shared tracker (:mod:`synth.homotopy.tracker`). Around the
spec's pivots p* the search

1. **shells**: samples p = p* + r d on rays d (the ± axes of the varied coordinates, then their
   ± pair diagonals) at radii R/K, 2R/K, … R; each sample is solved completely and every real
   solution classified by the project's circuit / branch / order analysis (never guessed);
2. **bisection**: for the best defect-free designs found, the design is followed (one path, the
   straight real segment) toward p* and the segment bisected to the defect boundary: the inner
   end (defect-free) is kept;
3. **descent**: a compass search over the direction of p − p* (tangent steps of shrinking
   angle, each at a radius ``1 − shrink`` of the current one, then bisection again) lowers
   Σ shift² over the defect-free region.

Every step is deterministic (fixed γ seeds), so a start perturbed below the bisection tolerance
gives the same design. The result says how many instances were solved completely, how many
paths were tracked and how many designs classified.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..core.model import Model
from . import nearest_path5 as fam

__all__ = ["Candidate", "SearchStart", "NearestResult", "bisect_to_boundary", "nearest_defect_free", "start_set"]

REAL_TOL = 1e-8          # |Im y| ≤ REAL_TOL · max(1, |y|): a real solution
SAME_TOL = 1e-6          # two endpoints closer than this (relative) are one solution


@dataclass
class SearchStart:
    """A complete solution set of the family: ``x0`` (N, n) solves ``F(x, q0) = 0`` at generic complex
    parameters q0 = (pivots, rest); ``rest`` are the instance's own other parameters (the precision
    points; empty when F takes the pivots only). The search moves the pivots, ``rest`` stays."""

    F: Callable
    x0: np.ndarray
    q0: np.ndarray
    rest: np.ndarray

    def q(self, p: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(p, complex), np.asarray(self.rest, complex)])


@dataclass
class Candidate:
    """One exact design at pivots ``p`` (Σ shift² over the varied coordinates from p*)."""

    p: np.ndarray
    shift2: float
    y: np.ndarray
    design: dict[str, float]
    coordinates: dict[str, dict[str, list[float]]]
    defects: list[str]
    stage: str


@dataclass
class NearestResult:
    p_star: np.ndarray
    vary: list[str]
    candidates: list[Candidate]            # defect-free, ranked by Σ shift² (best first)
    instances: int = 0                     # instances solved completely
    paths: int = 0                         # paths tracked (complete solves and followed designs)
    classified: int = 0                    # designs classified by the traced-circuit analysis
    seconds: float = 0.0
    log: list[str] = field(default_factory=list)

    @property
    def best(self) -> Candidate | None:
        """The nearest defect-free design found (a refined one is within ``tol`` of a defect)."""
        return self.candidates[0] if self.candidates else None

    @property
    def chosen(self) -> Candidate | None:
        """The nearest defect-free design *off* a defect boundary (a sample, or a refined design
        moved ``margin`` further out): the one to build and prove."""
        return next((c for c in self.candidates if c.stage in ("start", "shell", "margin")), None)


class _Search:
    """The state of one search: the family, its start set, the counters."""

    def __init__(self, model: Model, start: SearchStart, vary: list[int],
                 seed: int, log: Callable[[str], None] | None) -> None:
        self.model = model
        self.start = start
        self.F = start.F
        self.x0, self.q0 = np.asarray(start.x0, complex), np.asarray(start.q0, complex)
        self.p_star = fam.pivots_of(model)
        self.vary = vary
        self.seed = seed
        self.res = NearestResult(self.p_star, [fam.PIVOT_NAMES[i] for i in vary], [])
        self._log = log

    def say(self, line: str) -> None:
        self.res.log.append(line)
        if self._log is not None:
            self._log(line)

    def shift2(self, p: np.ndarray) -> float:
        d = (p - self.p_star)[self.vary]
        return float(d @ d)

    # -- solving -----------------------------------------------------------------------------
    def solve_instance(self, p: np.ndarray) -> np.ndarray:
        """Every real solution at pivots ``p`` (complete: the start set tracked to p), polished."""
        from .tracker import newton_polish, track_parameter

        q = self.start.q(p)
        t = track_parameter(self.F, self.x0, self.q0, q, seed=self.seed)
        self.res.instances += 1
        self.res.paths += len(self.x0)
        y = t.x[t.ok]
        scale = np.maximum(1.0, np.abs(y).max(axis=1)) if len(y) else np.zeros(0)
        y = y[np.abs(y.imag).max(axis=1) <= REAL_TOL * scale].real if len(y) else np.zeros((0, self.x0.shape[1]))
        if not len(y):
            return y
        y, r = newton_polish(self.F, y.astype(complex), np.broadcast_to(q, (len(y), len(q))))
        return _distinct(y.real[r <= 1e-10])

    def follow(self, y: np.ndarray, p_from: np.ndarray, p_to: np.ndarray) -> np.ndarray | None:
        """One real design followed on the straight real segment p_from → p_to (None: it left
        the reals or the path failed there)."""
        from .tracker import track_parameter

        t = track_parameter(self.F, y[None].astype(complex), self.start.q(p_from), self.start.q(p_to),
                            gamma=1.0, seed=self.seed)
        self.res.paths += 1
        if not t.ok[0]:
            return None
        x = t.x[0]
        if np.abs(x.imag).max() > REAL_TOL * max(1.0, np.abs(x).max()):
            return None
        return x.real

    def classify(self, p: np.ndarray, ys: np.ndarray, stage: str, workers: int = 1) -> list[Candidate]:
        mp = fam.model_at(self.model, p)
        jobs = [(mp, y) for y in ys]
        if workers > 1 and len(jobs) > 1:
            from concurrent.futures import ProcessPoolExecutor
            from multiprocessing import get_context

            with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=get_context("fork")) as ex:
                out = list(ex.map(_classify_one, jobs))
        else:
            out = [_classify_one(j) for j in jobs]
        self.res.classified += len(jobs)
        s2 = self.shift2(p)
        return [Candidate(p.copy(), s2, y, des, co, df, stage) for y, (des, co, df) in zip(ys, out)]

    def check(self, p: np.ndarray, y: np.ndarray, stage: str) -> Candidate | None:
        """The design ``y`` at ``p`` if it is defect-free, else None."""
        c = self.classify(p, y[None], stage)[0]
        return c if not c.defects else None


def _classify_one(job: tuple[Model, np.ndarray]) -> tuple[dict, dict, list[str]]:
    mp, y = job
    design, coordinates = fam.design_of(mp, y)
    return design, coordinates, fam.defects(mp, design, coordinates)


def _distinct(y: np.ndarray) -> np.ndarray:
    keep: list[int] = []
    for k, v in enumerate(y):
        if all(np.abs(v - y[j]).max() > SAME_TOL * max(1.0, np.abs(y[j]).max()) for j in keep):
            keep.append(k)
    return y[keep]


def directions(k: int, rays: int) -> np.ndarray:
    """``rays`` unit directions in k coordinates: the ± axes, then the ± pair diagonals
    (e_i ± e_j)/√2, then seeded random ones (deterministic)."""
    out = [s * e for e in np.eye(k) for s in (1.0, -1.0)]
    for i in range(k):
        for j in range(i + 1, k):
            for si in (1.0, -1.0):
                for sj in (1.0, -1.0):
                    v = np.zeros(k)
                    v[i], v[j] = si, sj
                    out.append(v / math.sqrt(2.0))
    rng = np.random.default_rng(12345)
    while len(out) < rays:
        v = rng.standard_normal(k)
        out.append(v / np.linalg.norm(v))
    return np.array(out[:rays])


def _shells(S: _Search, radius: float, shells: int, rays: int, workers: int) -> list[Candidate]:
    """Every real solution at every shell sample classified; the defect-free ones."""
    k = len(S.vary)
    found: list[Candidate] = []
    for i in range(1, shells + 1):
        r = radius * i / shells
        for d in directions(k, rays):
            p = S.p_star.copy()
            p[S.vary] += r * d
            ys = S.solve_instance(p)
            ok = [c for c in S.classify(p, ys, "shell", workers) if not c.defects]
            found += ok
        S.say(f"  shell r = {r:.4g}: {len(found)} defect-free designs so far "
              f"({S.res.instances} instances, {S.res.classified} designs classified)")
    return found


def bisect_to_boundary(S: _Search, c: Candidate, tol: float) -> Candidate:
    """The design of ``c`` followed toward p* on the segment p* → c.p, bisected to the defect
    boundary: the defect-free end within ``tol`` (in pivot units) of it."""
    seg = c.p - S.p_star
    length = float(np.linalg.norm(seg))
    if length == 0.0:
        return c
    y0 = S.follow(c.y, c.p, S.p_star)
    if y0 is not None and (at0 := S.check(S.p_star, y0, "bisection")) is not None:
        return at0
    lo, hi, best = 0.0, 1.0, c
    while (hi - lo) * length > tol:
        mid = 0.5 * (lo + hi)
        p = S.p_star + mid * seg
        y = S.follow(best.y, best.p, p)
        got = None if y is None else S.check(p, y, "bisection")
        if got is None:
            lo = mid
        else:
            hi, best = mid, got
    return best


def _tangents(d: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the directions ⊥ d (deterministic: QR of [d, I])."""
    q, _ = np.linalg.qr(np.column_stack([d, np.eye(len(d))]))
    return q[:, 1:len(d)].T * np.sign(q[:, :1].T @ d)


def _descend(S: _Search, c: Candidate, tol: float, angle: float, min_angle: float,
             max_checks: int) -> Candidate:
    """Compass search on the direction of p − p*: a tangent step of ``angle`` at a radius
    ``1 − angle/4`` of the current one is accepted when the followed design is defect-free
    there (then bisected toward p* again, to a bracket of 0.05·r·angle² while the angle is
    large); no step accepted: the angle halves. The last design is bisected to ``tol``."""
    best = c
    start = S.res.classified
    while angle >= min_angle and S.res.classified - start < max_checks:
        v = (best.p - S.p_star)[S.vary]
        r = float(np.linalg.norm(v))
        if r == 0.0:
            return best
        d = v / r
        moved = False
        for t in (s * e for e in _tangents(d) for s in (1.0, -1.0)):
            q = S.p_star.copy()
            q[S.vary] += r * (1.0 - angle / 4) * (math.cos(angle) * d + math.sin(angle) * t)
            y = S.follow(best.y, best.p, q)
            got = None if y is None else S.check(q, y, "descent")
            if got is not None:   # a coarse bracket while the angle is large, the fine one at the end
                best, moved = bisect_to_boundary(S, got, max(tol, 0.05 * r * angle * angle)), True
                break
        if not moved:
            angle *= 0.5
    return replace_stage(bisect_to_boundary(S, best, tol), "descent")


def with_margin(S: _Search, c: Candidate, margin: float) -> Candidate | None:
    """The design of ``c`` (at the defect boundary's defect-free side) followed ``margin`` pivot
    units further out along p − p*, if it is defect-free there: a design that a sweep in another
    program (MuJoCo) can also tell from the defective one next to it."""
    v = (c.p - S.p_star)[S.vary]
    r = float(np.linalg.norm(v))
    if r == 0.0:
        return c
    q = S.p_star.copy()
    q[S.vary] += (r + margin) / r * v
    y = S.follow(c.y, c.p, q)
    return None if y is None else S.check(q, y, "margin")


def replace_stage(c: Candidate, stage: str) -> Candidate:
    from dataclasses import replace

    return replace(c, stage=stage)


def nearest_defect_free(model: Model, start: SearchStart, *,
                        vary: list[str] | None = None, radius: float = 0.6, shells: int = 1,
                        rays: int | None = None, refine: int = 2, tol: float = 1e-7,
                        angle: float = 0.4, min_angle: float = 2e-3, max_checks: int = 200,
                        margin: float = 0.05,
                        seed: int = 0, workers: int = 1,
                        log: Callable[[str], None] | None = None) -> NearestResult:
    """The defect-free exact designs nearest the pivots of ``model`` (see the module doc).

    start
        The family's complete solution set at generic complex parameters (:func:`start_set`).
    vary
        The pivot coordinates that move (names of :data:`nearest_path5.PIVOT_NAMES`; default all).
    radius, shells, rays
        The shell samples: radii radius·i/shells, ``rays`` directions (default the 2k ± axes;
        more rays add the ± pair diagonals, then seeded random directions).
    refine
        How many of the nearest defect-free shell designs are bisected and descended.
    tol
        The bisection's bracket at the defect boundary, in pivot units.
    margin
        Each refined design is also given ``margin`` pivot units further out (stage ``margin``):
        the boundary design is within ``tol`` of a defect (a limit position or the Grashof
        change point), too close for a sweep in another program to tell the two apart.
    """
    t0 = time.perf_counter()
    names = list(fam.PIVOT_NAMES) if vary is None else list(vary)
    bad = [n for n in names if n not in fam.PIVOT_NAMES]
    if bad or not names or len(set(names)) != len(names):
        raise ValueError(f"vary: expected distinct names from {', '.join(fam.PIVOT_NAMES)}, got {names}")
    idx = [fam.PIVOT_NAMES.index(n) for n in names]
    k = len(idx)
    S = _Search(model, start, idx, seed, log)
    rays = 2 * k if rays is None else rays
    at_star = [c for c in S.classify(S.p_star, S.solve_instance(S.p_star), "start", workers) if not c.defects]
    S.say(f"  at the spec's pivots: {len(at_star)} defect-free designs")
    found = at_star or _shells(S, radius, shells, rays, workers)
    found.sort(key=lambda c: c.shift2)
    refined: list[Candidate] = []
    for c in found[:refine] if not at_star else []:
        b = bisect_to_boundary(S, c, tol)
        d = _descend(S, b, tol, angle, min_angle, max_checks)
        m = with_margin(S, d, margin) if margin > 0 else None
        S.say(f"  refined: Σ shift² {c.shift2:.6g} (shell) → {b.shift2:.6g} (bisection) → {d.shift2:.6g} "
              f"(descent, at the defect boundary) → "
              + (f"{m.shift2:.6g} ({margin:g} further out)" if m else f"none defect-free {margin:g} further out"))
        refined += [d] + ([m] if m else [])
    S.res.candidates = sorted(refined + found, key=lambda c: c.shift2)
    S.res.seconds = time.perf_counter() - t0
    return S.res


def start_set(model: Model, log: Callable[[str], None] | None = None) -> SearchStart:
    """The family's generic solution set (synth.homotopy.startstore: the package's stored set, the
    user cache, or monodromy now) with this instance's precision points as the fixed parameters."""
    from . import startstore

    F = fam.family(model)
    if F is None:
        raise ValueError("not a five-point path four-bar with fixed pivots (synth.homotopy.families)")
    s, _ = startstore.get(F, log=log)
    rest = np.real(F.parameters(model))[fam.NP:]
    return SearchStart(F.F, s.x, s.p, rest)
