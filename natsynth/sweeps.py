"""The sweeps of a run: the drive values, the solver's continuous kinematic analysis and MuJoCo's
quasi-static sweep of the exported MJCF (through ``validate``, which never imports ``synth``)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.core.batch import sorted_unique
from natsynth.synth.core.model import Model
from natsynth.synth.spec.load import analysis_options


def size_of(coords: dict[str, list[float]]) -> float:
    """The mechanism size: the largest extent of its points (the scale of relative tolerances)."""
    p = np.array(list(coords.values()), float)
    return max(float(np.ptp(p, axis=0).max()), 1e-12)


def reference_pp(model: Model) -> str:
    """The configuration the export writes and sweeps start from: ``[analysis] reference``;
    else, for a coordinate drive with a range (wheel travel), the precision point nearest the
    middle of the range (equilibrium); else the first precision point."""
    ref = analysis_options(model)["reference"]
    if ref is not None:
        return ref
    d = model.meta.get("drive", {})
    if d.get("kind") == "coordinate" and "range" in d:
        mid = 0.5 * sum(d["range"])
        drv = Drive.from_meta(d)
        vals = {}
        for p in model.precision_points:
            e = model.entities[drv.point]
            c = e.initial.get(p) if e.kind != "fixed" else None
            if c is not None:
                vals[p] = abs(float(c["xyz".index(drv.axis)]) - mid)
        if vals:
            return min(vals, key=vals.get)
    return model.precision_points[0]


def sweep_values(model: Model, drive: Drive, result, branches: dict | None,
                 steps: int = 0) -> np.ndarray:
    """Default drive values: the spec's range; else a full turn for a crank that turns fully, the
    reference branch between its limit positions otherwise; else the precision-point range with
    margin. Values run from the reference configuration outwards, ordered along the sweep."""
    meta = model.meta.get("drive", {})
    ref = drive.value(result.coordinates[reference_pp(model)])
    if drive.rotary:
        if "range_deg" in meta:
            lo, hi = (math.radians(v) for v in meta["range_deg"])
        elif branches and branches["full_rotation"]:
            lo, hi = ref, ref + 2 * math.pi
        elif branches and branches["limit_positions"]:
            lims = sorted(lm["drive"] for lm in branches["limit_positions"][:2])
            lo, hi = lims[0] + 1e-3, lims[-1] - 1e-3
        else:
            vals = [drive.value(result.coordinates[p]) for p in model.precision_points]
            lo, hi = min(vals) - math.radians(10), max(vals) + math.radians(10)
        n = steps or 361
    else:
        if "range" in meta:
            lo, hi = meta["range"]
        else:
            vals = [drive.value(result.coordinates[p]) for p in model.precision_points]
            span = max(vals) - min(vals) or 1.0
            lo, hi = min(vals) - 0.1 * span, max(vals) + 0.1 * span
        n = steps or 201
    return with_precision_points(np.linspace(lo, hi, n), model, drive, result)


#: how far (relative to the swept range) a precision point's drive value, or a target's travel, may lie
#: outside the range and still be its end station. It was an absolute 1e-12 (1e-9 mm in the wheel
#: check), so a suspension's +0.1 m precision point solved (or jittered, natsynth.jitter) to
#: 0.1 + 1e-10, or an equilibrium 1e-9 m off zero, fell out of its sweep and failed as "not a station"
#: / "outside the swept travel": a verdict on the last bits of a solved pose. 1e-6 is above what a
#: solved design may leave (every hard row within 1e-8 x size, a few 1e-8 of a range for any bundled
#: example) and below half the finest station spacing (100 000 steps: 1e-5 of the range), so it
#: never makes one station of two.
EDGE_REL = 1e-6


def edge_of(lo: float, hi: float) -> float:
    """How far outside ``[lo, hi]`` a value is still at its end: EDGE_REL of the range."""
    return EDGE_REL * max(hi - lo, 1e-300)


def in_range(v: float, lo: float, hi: float) -> bool:
    """``v`` within ``[lo, hi]`` up to :func:`edge_of` (the sweeps' and the checks' one test)."""
    edge = edge_of(lo, hi)
    return lo - edge <= v <= hi + edge


def with_precision_points(values: np.ndarray, model: Model, drive: Drive, result) -> np.ndarray:
    """``values`` (ascending) with every precision point's own drive value inserted, so each
    precision point is a sweep station and can be compared exactly, for every drive kind. A crank
    angle is first brought into the swept interval (mod 360°); a value outside the range is left
    out here and reported by the precision-point checks."""
    lo, hi = float(values[0]), float(values[-1])
    extra = []
    for p in model.precision_points:
        v = drive.value(result.coordinates[p])
        if drive.rotary:
            v = lo + (v - lo) % (2 * math.pi)
        if in_range(v, lo, hi):
            extra.append(min(max(v, lo), hi))
    out = sorted_unique(np.concatenate([values, extra]))  # np.unique's result; it would import numpy.ma (~30 ms)
    # two stations closer than 1e-9 of the range would be one station twice: keep the inserted one
    keep = np.ones(out.size, bool)
    gap = 1e-9 * max(hi - lo, 1e-300)
    ex = np.asarray(extra)
    for i in range(1, out.size):
        if out[i] - out[i - 1] < gap:
            drop = i - 1 if ex.size and np.min(np.abs(ex - out[i])) < gap else i
            keep[drop] = False
    return out[keep]


def _two_way(values: np.ndarray, ref: float) -> tuple[np.ndarray, np.ndarray]:
    """Split sorted ``values`` into the part above ``ref`` (ascending) and below (descending)."""
    up = values[values >= ref]
    down = values[values < ref][::-1]
    return up, down


def solver_sweep(model: Model, design: dict[str, float], pose: dict[str, list[float]],
                 drive: Drive, values: np.ndarray) -> tuple[list[dict], np.ndarray, str]:
    """Continuous kinematic analysis from ``pose`` through ``values`` (both ways from it)."""
    an = Analysis(model, design, pose, drive)
    ref = drive.value(pose)
    up, down = _two_way(values, ref)
    out_up = an.sweep(up) if len(up) else None
    out_dn = an.sweep(down) if len(down) else None
    coords, vals, msgs = [], [], []
    if out_dn is not None:
        coords += out_dn.coordinates[::-1]
        vals += list(down[out_dn.ok][::-1])
        msgs.append(out_dn.message)
    if out_up is not None:
        coords += out_up.coordinates
        vals += list(up[out_up.ok])
        msgs.append(out_up.message)
    complete = all(m == "complete" for m in msgs)
    return coords, np.array(vals), "complete" if complete else "; ".join(msgs)


def mujoco_sweep(xml: Path, values: np.ndarray, points: list[str]) -> dict[str, Any]:
    """One MuJoCo sweep of the MJCF through ``values`` (validate walks outward from the written
    pose, both ways); the measured arrays, keyed by the spec's point names (the MJCF's site names
    are their escaped forms, :func:`mjcf_export.site_name`), plus the measurement itself.

    ``drive`` and ``sites`` hold the settled stations only (``stations`` are their commanded
    values): a station that did not settle, or lies beyond a limit position the sweep met, is no
    measurement, so it stays out of every swing, comparison and ``curves_mujoco.csv``; ``settled``
    (over all ``values``) and ``message`` say which were left out and why."""
    from natsynth import validate
    from natsynth.mjcf_export import site_name

    sites = {p: site_name(p) for p in points}
    meas = validate.sweep(str(xml), values=values, sites=list(sites.values()), warn=False)
    keep = np.asarray(meas.settled, bool)
    return {
        "drive": np.asarray(meas.drive_actual)[keep], "stations": np.asarray(values, float)[keep],
        "sites": {p: np.asarray(meas.path(s))[keep] for p, s in sites.items()},
        "settled": keep, "max_violation": float(np.max(meas.eq_violation[keep], initial=0.0)),
        "branch_jumps": [float(values[j]) for j in meas.branch_jumps],
        "ok": meas.ok, "message": "; ".join(meas.messages) or "settled at every point",
        "points_per_s": meas.points_per_s, "measurement": meas,
    }
