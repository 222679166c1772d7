"""The nine-point family solved: its generic solution set by monodromy on orbit representatives,
stored in the package, and tracked to a real instance by parameter homotopy (optionally on Dask).

Orbit trick. The symmetry group G (dyad swap × Roberts cognates, order 6,
:func:`synth.homotopy.ninepoint.orbit`) acts on every fibre by maps that do not depend on the
parameters, so it commutes with path tracking: the image of g(x) along a path is g of the image
of x. Monodromy therefore permutes orbits, and tracking one representative per orbit finds the
fibre; each new endpoint brings its whole orbit (six solutions).

Loops. ``loops`` fixed triangles p₀ → p₁ → p₂ → p₀ (random complex p₁, p₂, one γ per segment);
every representative is sent once round every loop, new ones in turn, until the set is closed
under all the loops (or ``expected`` orbits are known). Closure under a few generic loops is
evidence, not proof, that the set is the whole fibre: the count is compared with the published
one, never forced to it.
"""

from __future__ import annotations

import io
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from natsynth.base.files import FileRefused, atomic_write_bytes, read_regular_file

from . import ninepoint as nine
from . import tracker as tr

DATA = Path(__file__).resolve().parent / "data" / "ninepoint_generic.npz"
ORBITS = nine.GENERIC_COUNT // nine.ORBIT_SIZE    # 1442 published


def invariant(x: np.ndarray) -> np.ndarray:
    """(m, 16) functions of a solution that are constant on its orbit (the orbit's mean and mean
    square): two solutions are in one orbit iff (generically) their invariants agree."""
    orb = nine.orbit(x)
    return np.concatenate([orb.mean(axis=1), (orb**2).mean(axis=1)], axis=1)


def _close(a: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """(len(a),) whether each row of a is within relative ``tol`` of some row of b."""
    out = np.zeros(len(a), bool)
    if not len(b) or not len(a):
        return out
    sb = 1 + np.abs(b).max(axis=1)
    for s in range(0, len(a), 128):
        d = np.abs(a[s:s + 128, None, :] - b[None]).max(axis=2) / sb[None]
        out[s:s + 128] = d.min(axis=1) <= tol
    return out


def merge_orbits(known: np.ndarray, new: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """``known`` representatives plus those of ``new`` (finite) in no known orbit and distinct
    among themselves."""
    new = new[np.all(np.isfinite(new), axis=1)]
    inv_k, inv_n = invariant(known), invariant(new)
    fresh = ~_close(inv_n, inv_k, tol)
    keep: list[int] = []
    for i in np.flatnonzero(fresh):
        if not keep or not _close(inv_n[i:i + 1], inv_n[keep], tol)[0]:
            keep.append(i)
    return np.concatenate([known, new[keep]]) if keep else known


@dataclass
class Generic:
    """Orbit representatives ``x`` (N, 8) of the fibre over generic complex parameters ``p``."""

    p: np.ndarray
    x: np.ndarray
    stats: dict = field(default_factory=dict)
    history: list = field(default_factory=list)   # orbits known after each loop

    @property
    def count(self) -> int:
        return len(self.x) * nine.ORBIT_SIZE

    def save(self, path: str | Path) -> None:
        buf = io.BytesIO()
        np.savez_compressed(buf, family=np.array(nine.FAMILY), nx=nine.NX, np=nine.NP, orbit_size=nine.ORBIT_SIZE,
                            p=self.p, x=self.x, stats_keys=np.array(list(self.stats), dtype=str),
                            stats_values=np.array([float(v) for v in self.stats.values()]),
                            history=np.array(self.history, dtype=int))
        atomic_write_bytes(path, buf.getvalue())   # the one atomic writer

    @classmethod
    def load(cls, path: str | Path = DATA) -> Generic:
        """A stored set; refused (ValueError naming the file and field) unless it is this family's."""
        try:
            raw = read_regular_file(path, limit=64 * 2**20)   # the one capped reader
        except (FileRefused, OSError) as e:
            raise ValueError(f"{path}: not a nine-point start set ({e})") from None
        try:
            with np.load(io.BytesIO(raw), allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile) as e:
            raise ValueError(f"{path}: not a start set ({e})") from None
        for k, want in (("family", nine.FAMILY), ("nx", nine.NX), ("np", nine.NP), ("orbit_size", nine.ORBIT_SIZE)):
            if k not in d or d[k].item() != want:
                raise ValueError(f"{path}: {k}: expected {want!r}, got {d[k].item() if k in d else 'nothing'!r}")
        x, p = d["x"], d["p"]
        if x.ndim != 2 or x.shape[1] != nine.NX or p.shape != (nine.NP,):
            raise ValueError(f"{path}: x / p: expected shapes (N, {nine.NX}) / ({nine.NP},), got {x.shape} / {p.shape}")
        return cls(p, x, dict(zip(d["stats_keys"].tolist(), d["stats_values"].tolist())),
                   d["history"].tolist() if "history" in d else [])


def monodromy_orbits(seed: int = 0, loops: int = 4, expected: int | None = None,
                     log: Callable[[str], None] | None = None) -> Generic:
    """The generic fibre's orbit representatives by closure under ``loops`` fixed loops (module
    doc), from one start pair made by choosing x first."""
    t0 = time.perf_counter()
    rng = np.random.default_rng([seed, 26])
    x0, p0 = nine.start_pair(rng)
    reps = merge_orbits(np.zeros((0, nine.NX), complex), x0[None])
    tri = []
    for _ in range(loops):
        p1, p2 = (p0 + rng.standard_normal(nine.NP) + 1j * rng.standard_normal(nine.NP) for _ in range(2))
        tri.append([(p0, p1, tr.random_gamma(int(rng.integers(2**31)))),
                    (p1, p2, tr.random_gamma(int(rng.integers(2**31)))),
                    (p2, p0, tr.random_gamma(int(rng.integers(2**31))))])
    done = [0] * loops
    paths, rounds, lost, hist = 0, 0, 0, [len(reps)]
    while any(d < len(reps) for d in done) and (expected is None or len(reps) < expected):
        rounds += 1
        for i, segs in enumerate(tri):
            y, done[i] = reps[done[i]:], len(reps)
            for a, b, g in segs:
                r = tr.track_parameter(nine.F, y, a, b, gamma=g)
                paths += len(y)
                lost += int((~r.ok).sum())
                y = r.x[r.ok]
            y = tr.newton_polish(nine.F, y, p0)[0]
            reps = merge_orbits(reps, y)
            hist.append(len(reps))
            log and log(f"  round {rounds} loop {i}: {len(reps)} orbits ({len(reps) * nine.ORBIT_SIZE} solutions), "
                        f"{paths} paths, {time.perf_counter() - t0:.0f} s")
    stats = {"seed": seed, "loops": loops, "rounds": rounds, "paths": paths, "lost_paths": lost,
             "seconds": time.perf_counter() - t0, "orbits": len(reps)}
    return Generic(p0, reps, stats, hist)


@dataclass
class Instance:
    """The fibre over one (real) instance: every solution, its orbit, its residual, and how every
    stored path ended (synth.homotopy.pathcheck)."""

    x: np.ndarray              # (N, 8) distinct regular solutions, polished
    orbit: np.ndarray          # (N,) the orbit (cognate triple × dyad naming) of each
    residual: np.ndarray       # (N,) relative residual (ninepoint.relative_residual) after polishing
    real: np.ndarray           # (N,) z̄ = conj(z) for all four vectors
    n_paths: int
    tracked_ok: int            # regular on the direct route
    singular: int              # direct route: ended singular (the tracker's test)
    diverged: int
    failed: int
    merged: int                # direct route: regular endpoints in an orbit another path also reached
    seconds: float
    recovered: int = 0         # suspect paths settled regular by a tighter re-track or the endgame
    lost: int = 0              # paths unresolved (each would lose an orbit of six)
    at_infinity: int = 0       # paths the endgame followed to infinity
    singular_ends: list = field(default_factory=list)   # the singular endpoints: dicts (path, cycle, ...)
    paths: list = field(default_factory=list)           # the settled suspect paths: dicts
    notes: list = field(default_factory=list)

    @property
    def triples(self) -> int:
        return len(np.unique(self.orbit))

    @property
    def complete(self) -> bool:
        """Every stored path accounted for: a distinct regular orbit, a singular end, or infinity."""
        return self.lost == 0 and self.triples + len(self.singular_ends) + self.at_infinity == self.n_paths


def is_real(x: np.ndarray, tol: float = 1e-8) -> np.ndarray:
    x = np.atleast_2d(x)
    return np.abs(x[:, 1::2] - x[:, 0::2].conj()).max(axis=1) <= tol * (1 + np.abs(x).max(axis=1))


def _track(x, p0, p1, client, batch: int, seed: int):
    if client is not None:
        return tr.track_parameter_dask(client, nine.F, x, p0, p1, batch=batch, seed=seed)
    return tr.track_parameter(nine.F, x, p0, p1, seed=seed)


def _suspects(c, r) -> list[dict]:
    """The paths not settled on the direct route: how each was, how it ended."""
    out = []
    for i in np.flatnonzero(c.how != "direct"):
        d = {"path": int(i), "direct": "regular" if r.ok[i] else "singular" if r.singular[i] else
             "at infinity" if r.diverged[i] else "failed", "direct_cond": float(r.cond[i]),
             "ended": str(c.kind[i]), "how": str(c.how[i]), "cycle": int(c.cycle[i])}
        if np.all(np.isfinite(c.x[i])):
            d["cond"] = float(c.cond[i]) if np.isfinite(c.cond[i]) else None
            d["size"] = float(np.abs(c.x[i]).max())
            d["moved_rel"] = float(np.abs(c.x[i] - r.x[i]).max() / (1 + np.abs(c.x[i]).max())) \
                if np.all(np.isfinite(r.x[i])) else None
            d["degenerate"] = nine.degeneracy(c.x[i])
        out.append(d)
    return out


def solve(p: np.ndarray, generic: Generic | None = None, client=None, *, seed: int = 0,
          batch: int = 64, polish_iters: int = 8, fallback=True, log=None) -> Instance:
    """All solutions over parameters ``p`` (16,): the stored orbit representatives tracked from
    the generic point (on Dask when ``client`` is given), every path settled
    (:func:`synth.homotopy.pathcheck.check`: the key is the orbit, so two paths in one orbit are
    a jump), the regular endpoints polished and each one's orbit added in closed form and
    polished again (module doc: the group commutes with tracking). ``fallback``: what the check
    hands the paths it cannot settle (True: Bertini 2, ninepoint_bertini.fallback; False: none)."""
    from . import endgame, pathcheck

    if fallback is True:
        from .ninepoint_bertini import fallback

    t0 = time.perf_counter()
    g = Generic.load() if generic is None else generic
    p = np.asarray(p, complex)
    r = _track(g.x, g.p, p, client, batch, seed)
    merged = int(pathcheck.coinciding(invariant(np.where(np.isfinite(r.x), r.x, 0)), r.ok).sum())
    # the few re-tracked paths run here: a second track_parameter_dask of the same F on one client
    # can find its scattered copy released ("lost dependencies")
    c = pathcheck.check(nine.F, g.x, g.p, p, tr.random_gamma(seed), r, key=invariant,
                        fallback=(lambda idx: fallback(g, p, idx)) if fallback else None, log=log)
    reg = c.kind == "regular"
    reps = merge_orbits(np.zeros((0, nine.NX), complex), tr.newton_polish(nine.F, c.x[reg], p, polish_iters)[0])
    x = nine.orbit(reps).reshape(-1, nine.NX)
    x = tr.newton_polish(nine.F, x, p, polish_iters)[0]
    res = nine.relative_residual(x, p)
    sing = np.flatnonzero(c.kind == "singular")
    mult = endgame.multiplicity(c.x[sing]) if sing.size else np.zeros(0, int)
    ends = [{"path": int(i), "cycle": int(c.cycle[i]), "paths_at_point": int(k), "x": c.x[i].tolist(),
             "degenerate": nine.degeneracy(c.x[i])} for i, k in zip(sing, mult)]
    return Instance(x, np.repeat(np.arange(len(reps)), nine.ORBIT_SIZE), res, is_real(x), len(g.x),
                    int(r.ok.sum()), int(r.singular.sum()), int(r.diverged.sum()), int(r.failed.sum()), merged,
                    time.perf_counter() - t0, int(((c.how != "direct") & reg).sum()), c.count("unresolved"),
                    c.count("infinity"), ends, _suspects(c, r), c.log)


def account(inst: Instance) -> tuple[list[str], str]:
    """The lines that say how every stored path ended, and the verdict (certified complete only
    when every path is a distinct regular orbit, a singular endpoint or at infinity)."""
    jumps = [d for d in inst.paths if d["direct"] == "regular"]
    ill = [d for d in inst.paths if d["direct"] != "regular"]
    lines = [f"  paths: {inst.n_paths} stored orbit representatives; {inst.tracked_ok} regular on the direct route, "
             f"{inst.merged} of them in an orbit another path also reached (path jumping), "
             f"{len(ill)} not regular (singular {inst.singular}, at infinity {inst.diverged}, failed {inst.failed})"]
    for d in jumps + ill:
        c = "" if d.get("cond") is None else f", cond {d['cond']:.2g}"
        lines.append(f"    path {d['path']}: direct {d['direct']} (cond {d['direct_cond']:.2g}) -> {d['ended']} by "
                     f"{d['how']} (cycle {d['cycle']}{c}, |x| {d.get('size', float('nan')):.3g}, "
                     f"moved {d.get('moved_rel') if d.get('moved_rel') is None else format(d['moved_rel'], '.2g')})")
    lines += ["  " + s for s in inst.notes]
    lines.append(f"  non-degenerate solutions: {len(inst.x)} ({inst.triples} cognate triples) vs the generic "
                 f"{nine.GENERIC_COUNT} ({nine.GENERIC_COUNT // nine.ORBIT_SIZE})")
    if inst.singular_ends:
        lines.append(f"  singular / degenerate endpoints ({len(inst.singular_ends)}), not counted above:")
        lines += [f"    path {e['path']}: cycle {e['cycle']}, {e['paths_at_point']} paths at the point; "
                  f"{', '.join(e['degenerate']) or 'no vanishing link'}" for e in inst.singular_ends]
    else:
        lines.append("  singular / degenerate endpoints: none")
    parts = (f"{inst.triples} regular orbits + {len(inst.singular_ends)} singular + {inst.at_infinity} at infinity"
             f" = {inst.triples + len(inst.singular_ends) + inst.at_infinity} of {inst.n_paths} paths")
    verdict = (f"certified complete: every stored path accounted for ({parts}); {len(inst.x)} solutions"
               if inst.complete else f"NOT certified complete: {inst.lost} paths unresolved ({parts})")
    return lines, verdict
