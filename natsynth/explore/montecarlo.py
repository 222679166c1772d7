"""``natsynth montecarlo``: hardpoint tolerances → N perturbed suspensions → camber / toe / track band
over the wheel travel, on Dask; beside it the linearised band from the IFT sensitivities.

Each sample moves the chosen fixed-point coordinates (uniform in ±tol, or normal with σ = tol/3),
keeps every design variable (rod lengths, knuckle geometry) as synthesised, re-assembles at the
reference wheel height from the nominal pose and sweeps the travel both ways. A sample that does
not assemble, or whose sweep stops, is counted and reported with its reason, never dropped.
Track is the wheel-centre lateral position relative to the nominal equilibrium (one wheel: half
the track change of a symmetric axle).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from natsynth.errors import CLIError
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.core.model import Model
from natsynth.synth.suspension.wheel import wheel_angles

from . import cluster
from .sensitivity import compute, length_to_mm

QUANTITIES = ("camber_deg", "toe_deg", "track_mm")


def tolerance_pairs(items: list[str] | None, path: str | None, forms: str) -> list[tuple[str, float, str]]:
    """(name, mm, where) of every ``--tolerance NAME=MM`` and every entry of the ``[tolerance]``
    table of ``--tolerance-file``: each a positive number of mm up to 1000, one line otherwise
    (``forms``: the NAME forms the command takes, for the message when there is none)."""
    pairs: list[tuple[str, Any, str]] = [(*s.partition("=")[::2], "--tolerance") for s in items or []]
    if path:
        from natsynth.synth.core.errors import SpecError
        from natsynth.synth.spec.load import read_toml

        try:
            doc = read_toml(path)
        except SpecError as e:
            raise CLIError(f"--tolerance-file {path}: {e.problem}") from None
        tab = doc.get("tolerance")
        if not isinstance(tab, dict) or not tab:
            raise CLIError(f"{path}: tolerance: missing or empty (expected a [tolerance] table of POINT = MM)")
        pairs += [(str(k), v, f"{path}: tolerance") for k, v in tab.items()]
    if not pairs:
        raise CLIError(f"--tolerance: give at least one {forms} (or --tolerance-file)")
    out = []
    for name, raw, where in pairs:
        try:
            mm = float(raw)
        except (TypeError, ValueError):
            raise CLIError(f"{where} {name}={raw}: expected POINT[.AXIS]=MM with a number of mm") from None
        if not (math.isfinite(mm) and 0 < mm <= 1000):
            raise CLIError(f"{where} {name}={raw}: the tolerance must be a positive number of mm up to 1000")
        out.append((name, mm, where))
    return out


def parse_tolerances(model: Model, items: list[str] | None, path: str | None) -> dict[str, float]:
    """``POINT=MM`` (every coordinate of a fixed point) or ``POINT.AXIS=MM`` → {``P.x``: tol in
    model units}. A [tolerance] table in a TOML file gives the same pairs."""
    to_mm = length_to_mm(model)
    out: dict[str, float] = {}
    for name, mm, where in tolerance_pairs(items, path, "POINT=MM"):
        point, _, axis = name.partition(".")
        e = model.entities.get(point)
        if e is None or e.kind != "fixed" or e.vector:
            fixed = [n for n, x in model.entities.items() if x.kind == "fixed" and not x.vector]
            raise CLIError(f"{where} {name}: not a fixed point of the spec; fixed points: {', '.join(fixed)}")
        axes = "xyz"[: model.dim]
        if axis and (len(axis) != 1 or axis not in axes):
            raise CLIError(f"{where} {name}: axis must be one of {', '.join(axes)}")
        for a in axis or axes:
            if isinstance(e.value["xyz".index(a)], str):
                raise CLIError(f"{where} {name}: {point}.{a} is the design variable {e.value['xyz'.index(a)]!r}, "
                               "not a hardpoint coordinate")
            out[f"{point}.{a}"] = mm / to_mm
    return out


def draw(tol: dict[str, float], dist: str, n: int, seed: int) -> np.ndarray:
    """(n, P) perturbations: uniform in ±tol, or normal with σ = tol / 3."""
    rng = np.random.default_rng(seed)
    t = np.array(list(tol.values()))
    if dist == "uniform":
        return rng.uniform(-1.0, 1.0, (n, t.size)) * t
    return rng.standard_normal((n, t.size)) * (t / 3.0)


def sample_sigma(tol: dict[str, float], dist: str) -> np.ndarray:
    t = np.array(list(tol.values()))
    return t / math.sqrt(3.0) if dist == "uniform" else t / 3.0


def evaluate(model: Model, design: dict[str, float], pose: dict[str, list[float]], drive: Drive,
             values: np.ndarray, wheel: tuple[str, str, str], names: list[str], deltas: np.ndarray,
             first: int) -> list[dict[str, Any]]:
    """Camber, toe (rad) and wheel-centre y over ``values`` for every perturbation row (a task)."""
    centre, axis_point, side = wheel
    ref = drive.value(pose)
    up, down = values[values >= ref], values[values < ref][::-1]
    out = []
    for i, row in enumerate(deltas):
        m = model.copy()
        for n, d in zip(names, row):
            p, ax = n.split(".")
            m.entities[p].value["xyz".index(ax)] = float(m.entities[p].value["xyz".index(ax)]) + float(d)
        rec: dict[str, Any] = {"sample": first + i, "ok": False}
        try:
            an = Analysis(m, design, pose, drive)
            q0, ok = an.solve(ref, an.q0)
            if not ok:
                rec["reason"] = "does not assemble at the reference wheel height"
                out.append(rec)
                continue
            qs = {}
            for part in (down, up):
                if part.size:
                    sw = an.sweep(part, q_start=q0, value_start=ref)
                    if not sw.complete:
                        raise ValueError(f"sweep stops: {sw.message}")
                    qs.update({float(v): q for v, q in zip(part, sw.q)})
            lay = an.problem.layout
            Z = np.array([an.problem.z(qs[float(v)]) for v in values])
            c = Z[:, lay.entity_index[centre][0]]
            a = Z[:, lay.entity_index[axis_point][0]]
            cam, toe = wheel_angles(c, a, side)
            rec.update(ok=True, camber=cam.tolist(), toe=toe.tolist(), y=c[:, 1].tolist())
        except Exception as e:  # counted and reported as a failed sample with its reason
            rec["reason"] = f"{type(e).__name__}: {str(e)[:160]}"
        out.append(rec)
    return out


def run_montecarlo(model: Model, spec: str, out: str | None, tol: dict[str, float], dist: str, samples: int,
                   seed: int = 0, workers: int | None = None, scheduler: str | None = None, points: int = 21,
                   travel_mm: float = 100.0, log=print) -> int:
    from ..pipeline import reference_pp
    from .sensitivity import nominal, stations, wheel_setup

    centre, axis_point, side, drive = wheel_setup(model, spec)
    ws, to_mm = compute(model, spec, travel_mm, points)
    model_n, design, coords = nominal(model, spec)
    pose = coords[reference_pp(model_n)]
    values = stations(model_n, pose, drive, travel_mm, points)
    names = list(tol)
    deltas = draw(tol, dist, samples, seed)
    with cluster.client(workers, scheduler) as c:
        n_workers = len(c.scheduler_info()["workers"])
        b = max(1, min(32, math.ceil(samples / (8 * n_workers))))
        args = [(deltas[i:i + b], i) for i in range(0, samples, b)]
        res = cluster.run_tasks(c, evaluate, args, "montecarlo: samples", [len(a[0]) for a in args],
                                shared={"model": model_n, "design": design, "pose": pose, "drive": drive,
                                        "values": values, "wheel": (centre, axis_point, side), "names": names})
    recs = [r for part in res for r in part]
    good = [r for r in recs if r["ok"]]
    failed = [r for r in recs if not r["ok"]]
    y_ref = ws.lateral[int(np.argmin(np.abs(values - drive.value(pose))))]
    jj = [ws.parameters.index(n) for n in names]
    sig = sample_sigma(tol, dist)
    travel = (values - drive.value(pose)) * to_mm
    nominal_q = {"camber_deg": np.degrees(ws.camber), "toe_deg": np.degrees(ws.toe),
                 "track_mm": (ws.lateral - y_ref) * to_mm}
    deriv = {"camber_deg": np.degrees(ws.d_camber[:, jj]), "toe_deg": np.degrees(ws.d_toe[:, jj]),
             "track_mm": ws.d_lateral[:, jj] * to_mm}
    bands: dict[str, dict[str, np.ndarray]] = {}
    for q, key, f in (("camber_deg", "camber", math.degrees), ("toe_deg", "toe", math.degrees),
                      ("track_mm", "y", None)):
        S = np.array([r[key] for r in good]) if good else np.full((0, values.size), np.nan)
        S = np.degrees(S) if f else (S - y_ref) * to_mm
        lin = np.sqrt((deriv[q] ** 2 * sig**2).sum(axis=1))
        bands[q] = {"nominal": nominal_q[q], "lin_std": lin,
                    "mc_mean": S.mean(axis=0) if len(S) else np.full(values.size, np.nan),
                    "mc_std": S.std(axis=0, ddof=1) if len(S) > 1 else np.full(values.size, np.nan),
                    "mc_min": S.min(axis=0) if len(S) else np.full(values.size, np.nan),
                    "mc_max": S.max(axis=0) if len(S) else np.full(values.size, np.nan)}
    mm = sorted({round(v * to_mm, 9) for v in tol.values()})
    tol_txt = (f"{len(tol)} hardpoint coordinates ±{mm[0]:g} mm" if len(mm) == 1 and len(tol) > 3
               else ", ".join(f"{n}=±{v * to_mm:g} mm" for n, v in tol.items()))
    log(f"natsynth montecarlo: {model.name}, {samples} samples ({dist}; {tol_txt}), {n_workers} workers")
    log(f"  assembled and swept: {len(good)}; FAILED: {len(failed)}"
        + (f" (first: sample {failed[0]['sample']}: {failed[0]['reason']})" if failed else ""))
    for q, bd in bands.items():
        ratio = float(np.nanmax(bd["mc_std"]) / max(float(np.max(bd["lin_std"])), 1e-300))
        shift = float(np.nanmax(np.abs(bd["mc_mean"] - bd["nominal"])) / max(float(np.max(bd["lin_std"])), 1e-300))
        bd["ratio"], bd["shift"] = ratio, shift
        log(f"  {q:<11} max σ over travel: Monte Carlo {np.nanmax(bd['mc_std']):.4g}, linearised "
            f"{np.max(bd['lin_std']):.4g} (ratio {ratio:.3f}); mean shift {shift:.3f} σ_lin")
    se = 1.0 / math.sqrt(2 * max(len(good) - 1, 1))
    log(f"  (statistical error of a Monte-Carlo σ with {len(good)} samples: ±{100 * se:.1f} %)")
    if out:
        from ..outputset import OutputSet
        from ..provenance import provenance

        # one output set (natsynth.outputset): the previous complete folder or this one
        with OutputSet(out, info={"spec": str(Path(spec).resolve()), "command": "montecarlo"}) as oset:
            _write(oset.path, travel, bands, recs, model.name, tol_txt, provenance(spec))
        log(f"  wrote {Path(out) / 'montecarlo.csv'}, montecarlo.png, failed_samples.csv")
    return 0


def _write(d: Path, travel, bands, recs, name, tol_txt, prov) -> None:
    from natsynth.validate.tables import write_table

    from .plots import band_png

    cols = ["nominal", "mc_mean", "mc_std", "mc_min", "mc_max", "lin_std"]
    table = {"travel_mm": np.asarray(travel, float)}
    table.update({f"{q}_{c}": np.asarray(bands[q][c], float) for q in bands for c in cols})
    write_table(d / "montecarlo.csv", table, provenance=prov,
                about=f"natsynth montecarlo of {name}: {tol_txt}; the unit of a band is its quantity's")
    write_table(d / "failed_samples.csv", {"sample": [r["sample"] for r in recs if not r["ok"]],
                                           "reason": [r["reason"] for r in recs if not r["ok"]]},
                provenance=prov, about=f"natsynth montecarlo of {name}: the samples that did not assemble")
    band_png(travel, bands, str(d / "montecarlo.png"), f"{name}: {tol_txt}")
