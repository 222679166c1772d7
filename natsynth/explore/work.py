"""What one Dask task does: solve a batch of starts, classify a solved design, prove one in MuJoCo.

These functions run on the workers; they take plain data (the model, arrays, dicts) and return
plain data, so any scheduler can ship them. Nothing here prints.
"""

from __future__ import annotations

import math
import time
import traceback
from types import SimpleNamespace
from typing import Any

import numpy as np

from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.core.model import Model

from .starts import StartBox, start_model
from .topology import four_bar, grashof, ground_drives, joint_links

#: constraint kinds that are preferences, not requirements: an exact design may leave them unmet
PREFERENCES = ("anchor",)


def _accepted(result) -> bool:
    """The one place that reads the result's verdict: solved, or a least-squares minimum the spec
    asked for (synth.solvers.result.SynthesisResult.accepted); ``exact`` is judged apart, on the
    requirement rows."""
    return bool(result.accepted)


def size_of(coords: dict[str, list[float]]) -> float:
    """Extent of one configuration (length unit): the scale of every relative tolerance here."""
    p = np.array(list(coords.values()), float)
    return max(float(np.ptp(p, axis=0).max()), 1e-12)


def solution_vector(model: Model, design: dict[str, float], coords: dict[str, dict[str, list[float]]]) -> list[float]:
    """Design variables then every moving entity at every precision point: what makes two
    solutions the same."""
    v = [float(design[n]) for n in model.design]
    for pp in model.precision_points:
        for n, e in model.entities.items():
            if e.kind == "moving":
                v.extend(float(x) for x in coords[pp][n])
    return v


def solve_batch(model: Model, box: StartBox, rows: np.ndarray, first: int,
                method: str | None = None, exact_tol: float = 1e-9) -> list[dict[str, Any]]:
    """Solve every start of ``rows`` (start numbers ``first``, ``first + 1``, ...) with the spec's
    strategy. A start that raises is recorded as failed with the error, never dropped."""
    from natsynth.synth.synthesis import synthesize

    out = []
    for j, row in enumerate(rows):
        t0 = time.perf_counter()
        rec: dict[str, Any] = {"start": first + j}
        try:
            # a start far from any design overflows on its way to failing: counted as failed,
            # not printed as thousands of numpy warnings
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                r = synthesize(start_model(model, box, row), method=method)
            size = size_of(r.coordinates[model.precision_points[0]])
            req = max([c["max_abs"] for c in r.constraints if c["kind"] not in PREFERENCES] + [0.0])
            ok = _accepted(r) and all(np.isfinite(r.x))
            rec.update(accepted=ok, exact=bool(ok and req <= exact_tol * size**2), status=r.status_name,
                       objective=float(r.objective_final), requirement_max=float(req), size=size,
                       message=r.message, design=dict(r.design), coordinates=r.coordinates,
                       key=solution_vector(model, r.design, r.coordinates) if ok else None)
        except Exception as e:  # a start that breaks the solver is a result too: counted, reported
            rec.update(accepted=False, exact=False, status="error", objective=math.nan,
                       requirement_max=math.nan, message=f"{type(e).__name__}: {e}",
                       trace=traceback.format_exc(limit=3), key=None)
        rec["time_s"] = time.perf_counter() - t0
        out.append(rec)
    return out


def _travel_indices(br: dict[str, Any]) -> tuple[int, int] | None:
    reached = [p for p in br["precision_points"] if p["reached"]]
    if len(reached) < 2:
        return None
    ks = sorted(p["sample"] for p in reached)
    return ks[0], ks[-1]


def _drive_report(model: Model, design, coords, drive: Drive, tol: float) -> dict[str, Any]:
    from natsynth.synth.analysis.branches import branch_report

    try:
        br = branch_report(model, design, coords, drive, tol=tol)
    except Exception as e:  # a design the analysis cannot follow: say so, do not guess
        return {"drive": f"{drive.pivot}-{drive.point}", "defects": [f"analysis failed ({type(e).__name__})"],
                "ok": False, "limits_deg": [], "branches": [], "sequence": []}
    return {"drive": f"{drive.pivot}-{drive.point}", "defects": list(br["defects"]), "ok": bool(br["ok"]),
            "limits_deg": [lm["drive_deg"] for lm in br["limit_positions"]],
            "branches": [p["branch"] for p in br["precision_points"]], "sequence": br["sequence"],
            "full_rotation": br["full_rotation"], "_br": br}


def classify(model: Model, design: dict[str, float], coords: dict[str, dict[str, list[float]]],
             tol: float = 1e-6) -> dict[str, Any]:
    """The checks of ``natsynth run`` on the solver side, for one solved design: branch / circuit /
    order defects for the declared crank and for every other ground link as the input, Grashof
    type, minimum transmission angle over the travel between the precision points, link-length
    ratio; plus the probe point's curve over the declared input's circuit (for the atlas)."""
    pp0 = model.precision_points[0]
    out: dict[str, Any] = {"drives": [], "curve": None}
    for i, drive in enumerate(ground_drives(model)):
        rep = _drive_report(model, design, coords, drive, tol)
        br = rep.pop("_br", None)
        if i == 0 and br is not None:
            circ = br["_circuit"]
            an = Analysis(model, design, coords[pp0], drive)
            cfg = [an.coordinates(q) for q in circ.q]
            out["_configs"] = cfg
            out["travel"] = _travel_indices(br)
        out["drives"].append(rep)
    moving = [n for n, e in model.entities.items() if e.kind != "fixed" and not e.vector]
    probe = next((n for n in moving if model.entities[n].kind == "prescribed"), moving[-1] if moving else None)
    out["probe"] = probe
    cfg = out.pop("_configs", None)
    if cfg is not None and probe is not None:
        out["curve"] = np.array([c[probe] for c in cfg])[:, :2].tolist()
    fb = four_bar(model)
    if fb is not None:
        L = fb.lengths(coords[pp0])
        out["links"] = L
        out["grashof"] = grashof(L)
        span = out.get("travel")
        if cfg is not None and span is not None:
            out["min_transmission_deg"] = min(fb.transmission_deg(c) for c in cfg[span[0]:span[1] + 1])
        else:
            out["min_transmission_deg"] = min(fb.transmission_deg(coords[p]) for p in model.precision_points)
    else:
        out["grashof"] = "n/a"
        out["min_transmission_deg"] = math.nan
    links = joint_links(model, coords[pp0])
    out["link_ratio"] = max(links) / min(links) if links else math.nan
    out.pop("travel", None)
    return out


def prove(model: Model, design: dict[str, float], coords: dict[str, dict[str, list[float]]],
          workdir: str, provenance: dict[str, Any] | None = None, tol: float = 1e-6) -> dict[str, Any]:
    """Export the design as MJCF (with ``provenance``, natsynth.provenance of the spec) and let
    MuJoCo trace its circuit from the declared crank: every precision point located on MuJoCo's
    own trace (distance / size), its branch and the order. Returns the MJCF text and the proof
    (``ok`` only when all of it held)."""
    import os

    import natsynth.validate.circuit as vc

    from ..export_pose import export_assembled
    from ..pipeline import reference_pp, sweep_values

    drive = Drive.from_meta(model.meta["drive"])
    ref = reference_pp(model)
    res = SimpleNamespace(coordinates=coords)
    values = sweep_values(model, drive, res, None if not drive.rotary else _branches_for_range(
        model, design, coords, drive, tol))
    xml_text = export_assembled(model, design, coords[ref], drive_range=(float(values[0]), float(values[-1])),
                                provenance=provenance)
    path = os.path.join(workdir, f"proof-{os.getpid()}-{time.monotonic_ns()}.xml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(xml_text)
    try:
        moving = [n for n, e in model.entities.items() if e.kind != "fixed" and not e.vector]
        probe = next((n for n in moving if model.entities[n].kind == "prescribed"), moving[-1])
        trace = vc.trace_circuit(path, moving)
        size = size_of(coords[ref])
        hits = []
        for pp in model.precision_points:
            target = np.pad(np.asarray(coords[pp][probe], float), (0, 3 - model.dim))
            h = vc.locate(trace, probe, target, tol=tol)
            hits.append({"precision_point": pp, "reached": bool(h["reached"]), "branch": h.get("branch"),
                         "sample": h.get("sample"), "distance_rel": float(h["distance"]) / size
                         if "distance" in h else math.inf,
                         "drive_deg": math.degrees(h["drive"]) if "drive" in h else None})
    finally:
        os.unlink(path)
    order = [h["sample"] for h in hits]
    one_branch = len({h["branch"] for h in hits}) == 1
    ranks = [int(i) for i in np.argsort(order)] if None not in order else []
    n = len(ranks)
    in_order = bool(ranks) and any(ranks == [(r0 + s * i) % n for i in range(n)] for r0 in range(n) for s in (1, -1)) \
        if trace.closed else (ranks == sorted(ranks) or ranks == sorted(ranks, reverse=True))
    ok = all(h["reached"] for h in hits) and one_branch and in_order
    return {"xml": xml_text, "proof": {
        "ok": bool(ok), "all_reached": all(h["reached"] for h in hits), "one_branch": one_branch,
        "in_order": bool(in_order), "circuit_closed": bool(trace.closed), "trace": trace.message,
        "limit_positions_deg": [math.degrees(lm["drive"]) for lm in trace.limits],
        "max_distance_rel": max(h["distance_rel"] for h in hits), "tolerance_rel": tol,
        "precision_points": hits}}


def _branches_for_range(model, design, coords, drive, tol) -> dict[str, Any] | None:
    from natsynth.synth.analysis.branches import branch_report

    try:
        br = branch_report(model, design, coords, drive, tol=tol)
    except Exception:
        return None
    br.pop("_circuit", None)
    return br
