"""What one Dask task does: solve a batch of starts, classify a solved design, prove one in MuJoCo.

These functions run on the workers; they take plain data (the model, arrays, dicts) and return
plain data, so any scheduler can ship them. Nothing here prints.
"""

from __future__ import annotations

import copy
import math
import time
import traceback
from collections import OrderedDict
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
                method: str | None = None, exact_tol: float = 1e-9, kernel: str | None = None,
                reuse: bool = True) -> list[dict[str, Any]]:
    """Solve every start of ``rows`` (start numbers ``first``, ``first + 1``, ...) with the spec's
    strategy. A start that raises is recorded as failed with the error, never dropped.

    ``kernel``: the Gauss-Newton kernel every start runs (``"numpy"`` / ``"compiled"``, passed to
    ``synthesize``; None: the process's own selection, synth.solvers.compiled.selected).
    ``reuse``: each start's problem takes the compiled set-up of the model's problem in this
    process (:func:`start_problem`) instead of compiling its own; the records are the same
    (tests/test_explore.py compares them with ``reuse=False``)."""
    from natsynth.synth.synthesis import synthesize

    base = base_problem(model) if reuse else None
    opts = {} if kernel is None else {"kernel": kernel}
    out = []
    for j, row in enumerate(rows):
        t0 = time.perf_counter()
        rec: dict[str, Any] = {"start": first + j}
        try:
            # a start far from any design overflows on its way to failing: counted as failed,
            # not printed as thousands of numpy warnings
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                m = start_model(model, box, row, share=base is not None)
                r = synthesize(m if base is None else start_problem(base, m), method=method, **opts)
            size = size_of(r.coordinates[model.precision_points[0]])
            req = max([c["max_abs"] for c in r.constraints if c["kind"] not in PREFERENCES] + [0.0])
            ok = _accepted(r) and all(np.isfinite(r.x))
            rec.update(accepted=ok, exact=bool(ok and req <= exact_tol * size**2), status=r.status_name,
                       objective=float(r.objective_final), requirement_max=float(req), size=size,
                       message=r.message, design=dict(r.design), coordinates=r.coordinates,
                       key=solution_vector(model, r.design, r.coordinates) if ok else None,
                       kernel=getattr(r, "kernel", "numpy"))
        except Exception as e:  # a start that breaks the solver is a result too: counted, reported
            rec.update(accepted=False, exact=False, status="error", objective=math.nan,
                       requirement_max=math.nan, message=f"{type(e).__name__}: {e}",
                       trace=traceback.format_exc(limit=3), key=None)
        rec["time_s"] = time.perf_counter() - t0
        out.append(rec)
    return out


#: the compiled problems of the models this process has solved starts of, by the model's pickle
#: (a worker receives the model with every task: its problem is compiled once per process)
_BASES: OrderedDict[bytes, tuple[Any, dict[str, Any], bool] | None] = OrderedDict()


def base_problem(model: Model) -> tuple[Any, dict[str, Any], bool] | None:
    """``model``'s compiled problem, its set-up (every attribute but the model's own values,
    :data:`Problem.OWN`) and whether :func:`start_vector` gives its layout's start; or None when a
    start changes more than the start vector: the problem
    of a start other than the model's own is compiled too and must have the same constants (an
    anchor's reference, taken from the start values, is a constant: such a spec compiles every
    start, as before)."""
    import hashlib
    import pickle

    from natsynth.synth.core.problem import Problem
    from natsynth.synth.solvers.outcome import prepare_verdict

    key = hashlib.blake2b(pickle.dumps(model, protocol=5), digest_size=20).digest()
    if key in _BASES:
        _BASES.move_to_end(key)
        return _BASES[key]
    kept = None
    try:
        p = Problem.from_model(model)
        other = _shifted(model)
        q = Problem.from_model(other) if other is not None else None
        if q is not None and q.nx == p.nx and np.array_equal(q.consts, p.consts) \
                and not np.array_equal(q.x0, p.x0):
            # start_vector is Layout's x0 (checked on both models; else Layout itself, per start)
            own = all(np.array_equal(start_vector(a), b.x0) for a, b in ((model, p), (other, q)))
            prepare_verdict(p)  # its plan reads the constraints a start leaves as they are
            kept = (p, {k: v for k, v in p.__dict__.items() if k not in Problem.OWN}, own)
    except Exception:  # the spec does not compile: every start says so on its own
        kept = None
    _BASES[key] = kept
    while len(_BASES) > 4:
        _BASES.popitem(last=False)
    return kept


def _shifted(model: Model) -> Model | None:
    """A copy of ``model`` with every start value moved (None: it has none to move)."""
    m = model.copy()
    moved = False
    for e in m.entities.values():
        if e.kind == "moving":
            for pp, v in e.initial.items():
                a = np.asarray(v, float)
                e.initial[pp] = (a / max(float(np.linalg.norm(a)), 1e-12) if e.vector else a * 1.25 + 0.375)
                moved = True
    for v in m.design.values():
        if not v.fixed:
            v.value = float(np.clip(v.value * 0.875 + 0.0625, v.lower, v.upper))
            moved = True
    return m if moved else None


def start_vector(m: Model) -> np.ndarray:
    """The unknowns' start of ``m`` in :class:`synth.core.layout.Layout`'s order (moving entities
    point by point, then the free design variables), without the rest of a layout."""
    moving = [e for e in m.entities.values() if e.kind == "moving"]
    q = [np.asarray(e.initial[p], float)[:m.dim] for p in m.precision_points for e in moving]
    return np.array((np.concatenate(q).tolist() if q else []) + [v.value for v in m.design.values() if not v.fixed])


def start_problem(base: tuple[Any, dict[str, Any], bool], m: Model) -> Any:
    """The compiled problem of ``m`` (a start of the base problem's model: other start values,
    nothing else): the base's set-up and constants with ``m``'s start vector, the numbers of
    ``Problem.from_model(m)`` without binding its constraints again."""
    from natsynth.synth.core.layout import Layout
    from natsynth.synth.core.problem import Problem

    p0, setup, own = base
    lay = copy.copy(p0.layout)
    lay.model, lay.x0 = m, start_vector(m) if own else Layout(m).x0
    p = object.__new__(Problem)
    p.__dict__.update(setup)
    p._bind(lay, p0.instances, p0.checks)
    return p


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
