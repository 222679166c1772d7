"""``natsynth montecarlo HARDPOINTS.toml``: tolerances on table points → camber / toe / track band,
table semantics (each sample is the moved table rebuilt: the links follow), on the Dask path of
``explore`` (:mod:`natsynth.explore.cluster`); beside it the linear propagation of the table
sensitivities, σ_lin² = Σ (∂m/∂T_j)² σ_j². With ``--realign`` every sample first has its design
toe / camber brought back to the baseline's (Newton's method on the controls), and the
linearised band uses the re-aligned derivatives. Track: wheel-centre y minus the nominal design's (mm)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from natsynth.errors import CLIError

from . import cluster
from .montecarlo import tolerance_pairs
from .table import load, parse_coords, realign_of, travel_of


def parse_table_tolerances(path: str, h, items: list[str] | None, tol_file: str | None) -> dict[str, float]:
    """``POINT=MM``, ``POINT.AXIS=MM`` or ``all=MM`` (every coordinate of every point) → {``P.x``: m}."""
    out: dict[str, float] = {}
    for name, mm, where in tolerance_pairs(items, tol_file, "POINT=MM, POINT.AXIS=MM or all=MM"):
        for c in parse_coords(path, h, None if name == "all" else [name], where):
            out[c] = mm * 1e-3
    return out


def evaluate(h, travel: np.ndarray, realign: tuple[str, ...], target: dict[str, float], names: list[str],
             deltas: np.ndarray, first: int) -> list[dict[str, Any]]:
    """Camber, toe (rad) and wheel-centre y (m) of every moved table (one Dask task)."""
    from natsynth.synth.suspension.table_sensitivity import table_curves

    out = []
    for i, row in enumerate(deltas):
        moves: dict[str, np.ndarray] = {}
        for n, d in zip(names, row):
            p, ax = n.split(".")
            moves.setdefault(p, np.zeros(3))["xyz".index(ax)] += float(d)
        rec: dict[str, Any] = {"sample": first + i, "ok": False}
        try:
            c = table_curves(h.moved(moves), travel, realign, target)
            rec.update(ok=True, camber=c["camber"].tolist(), toe=c["toe"].tolist(), y=c["y"].tolist())
        except Exception as e:  # counted and reported as a failed sample with its reason
            rec["reason"] = f"{type(e).__name__}: {str(e)[:160]}"
        out.append(rec)
    return out


def _bands(recs, s, sig: np.ndarray, y0: float) -> dict[str, dict[str, np.ndarray]]:
    good = [r for r in recs if r["ok"]]
    K = s.travel.size
    bands = {}
    for q, key in (("camber_deg", "camber"), ("toe_deg", "toe"), ("track_mm", "y")):
        f = (lambda a: np.degrees(a)) if key != "y" else (lambda a: (a - y0) * 1000.0)
        scale = math.degrees(1.0) if key != "y" else 1000.0
        S = f(np.array([r[key] for r in good])) if good else np.full((0, K), np.nan)
        nan = np.full(K, np.nan)
        bands[q] = {"nominal": f(s.values[key]), "lin_std": np.sqrt((s.derivs[key] ** 2 * sig**2).sum(axis=1)) * scale,
                    "mc_mean": S.mean(axis=0) if len(S) else nan,
                    "mc_std": S.std(axis=0, ddof=1) if len(S) > 1 else nan,
                    "mc_min": S.min(axis=0) if len(S) else nan, "mc_max": S.max(axis=0) if len(S) else nan}
    return bands


def run_table_montecarlo(path: str, out: str | None, tol_items, tol_file, dist: str, samples: int, seed: int,
                         workers, scheduler, travel, points: int | None, realign: str | None, log=print) -> dict:
    """The Monte Carlo (and its linear propagation) of a table; returns the bands, the stations
    (mm) and the counts (tests, benchmarks)."""
    from natsynth.synth.suspension.table_sensitivity import table_sensitivity

    from .montecarlo import _write, draw, sample_sigma

    h = load(path)
    tol = parse_table_tolerances(path, h, tol_items, tol_file)
    ra = realign_of(realign)
    ends = travel_of(path, h, travel)
    k = 21 if points is None else points
    if not 2 <= k <= 10_000:
        raise CLIError(f"--points {k}: expected 2 to 10000")
    t = np.unique(np.append(np.linspace(ends[0], ends[2], k), 0.0))
    names = list(tol)
    s = table_sensitivity(h, t, names, ra)
    k0 = int(np.flatnonzero(t == 0.0)[0])
    target = {"camber": float(s.values["camber"][k0]), "toe": float(s.values["toe"][k0])}
    deltas = draw(tol, dist, samples, seed)
    with cluster.client(workers, scheduler) as c:
        n_workers = len(c.scheduler_info()["workers"])
        b = max(1, min(32, math.ceil(samples / (8 * n_workers))))
        args = [(deltas[i:i + b], i) for i in range(0, samples, b)]
        res = cluster.run_tasks(c, evaluate, args, "montecarlo: samples", [len(a[0]) for a in args],
                                shared={"h": h, "travel": t, "realign": ra, "target": target, "names": names})
    recs = [r for part in res for r in part]
    failed = [r for r in recs if not r["ok"]]
    bands = _bands(recs, s, sample_sigma(tol, dist), float(s.values["y"][k0]))
    mm = sorted({round(v * 1000, 9) for v in tol.values()})
    tol_txt = (f"{len(tol)} table coordinates ±{mm[0]:g} mm" if len(mm) == 1 and len(tol) > 3
               else ", ".join(f"{n}=±{v * 1000:g} mm" for n, v in tol.items()))
    tol_txt += f", {' and '.join(ra)} re-aligned at design" if ra else ""
    log(f"natsynth montecarlo: {h.name} ({h.architecture}), {samples} samples ({dist}; {tol_txt}), "
        f"{n_workers} workers; table semantics (each sample is the moved table, rebuilt)")
    log(f"  assembled and swept: {len(recs) - len(failed)}; FAILED: {len(failed)}"
        + (f" (first: sample {failed[0]['sample']}: {failed[0]['reason']})" if failed else ""))
    for q in ("camber_deg", "toe_deg", "track_mm"):
        bd = bands[q]
        for end, kk in (("rebound", 0), ("design", k0), ("bump", t.size - 1)):
            held = bd["lin_std"][kk] <= 1e-9 * max(float(bd["lin_std"].max()), 1e-300)
            r = "held at design by the re-alignment" if held else f"ratio {bd['mc_std'][kk] / bd['lin_std'][kk]:.4f}"
            log(f"  {q:<10} σ at {end:<7} ({t[kk] * 1000:+g} mm): Monte Carlo {bd['mc_std'][kk]:.5g}, "
                f"linear {bd['lin_std'][kk]:.5g} ({r})")
    log(f"  (statistical error of a Monte-Carlo σ with {len(recs) - len(failed)} samples: "
        f"±{100 / math.sqrt(2 * max(len(recs) - len(failed) - 1, 1)):.1f} %)")
    if out:
        from ..outputset import OutputSet
        from ..provenance import provenance

        with OutputSet(out, info={"hardpoints": str(Path(path).resolve()), "command": "montecarlo"}) as oset:
            _write(oset.path, t * 1000, bands, recs, h.name, tol_txt, provenance(path))
        log(f"  wrote {Path(out) / 'montecarlo.csv'}, montecarlo.png, failed_samples.csv")
    return {"bands": bands, "travel_mm": t * 1000, "samples": len(recs), "failed": len(failed),
            "workers": n_workers}
