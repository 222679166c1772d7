"""Every precision point of a coordinate drive (a slider, a wheel's travel) on both continuous
sweeps: the sweep passes through its pose, and each functional target is its own line."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import measure
from ..context import RunContext
from ..sweeps import edge_of, in_range
from ..targets import Target, precision_targets, unchecked


def target_line(ctx: RunContext, group: str, pp: str, t: Target, coords: dict[str, np.ndarray],
                note: str = "", detail: str = "", source: str = "MuJoCo") -> dict[str, Any]:
    """One functional target measured on ``coords`` as one check line, in the target's own unit
    (its own tolerance, else the run's default). A least-squares goal's target without a tolerance
    of its own is a compromise: reported (info), not required."""
    e = t.error(coords)
    if t.kind == "angle":
        tol, u = (t.tolerance if t.tolerance is not None else ctx.vopt["angle_tol_deg"]), "deg"
    elif t.vector:  # a unit vector's components are dimensionless (their default tolerance too)
        tol, u = (t.tolerance if t.tolerance is not None else ctx.vopt["position_tol_rel"]), "unit vector"
    else:
        tol = t.tolerance if t.tolerance is not None else ctx.vopt["position_tol_rel"] * ctx.size
        u = ctx.unit or "length"
    got = ", ".join(f"{v:.6f}" for v in t.measured(coords))
    ctx.report.add(group, f"P{pp}: {t.describe()}{note} ({source} {got})", e, tol, u, detail=detail,
                   info=ctx.least_squares and t.tolerance is None)
    return {"label": t.label, "error": e, "tolerance": tol, "unit": u}


def drive_text(ctx: RunContext, v: float, lo: float, hi: float) -> str:
    """A precision point's drive value as a line's detail reads it, in the model's length unit: a
    value within 1e-12 × the sweep's span of zero is shown as 0 (a solved equilibrium pose's drive
    is zero only to rounding; validation.json keeps the number)."""
    shown = 0.0 if abs(v) <= 1e-12 * (hi - lo) else v
    return f"drive {shown:.6g} {ctx.unit or 'length units'}"


def check(ctx: RunContext) -> None:
    for label in unchecked(ctx.model, ctx.problem):  # PASS means every requirement was measured
        ctx.report.add("targets", f"{label}: a requirement the run cannot measure", math.inf, 0.0,
                       detail="its kind states no target (synth.core.constraints: ConstraintKind.target)")
    if ctx.drive.rotary:
        return  # a crank's precision points are located on its whole circuit (checks.circuit)
    aligned = ctx.s_coords if ctx.aligned else None
    _on_sweep(ctx, ctx.mj, "MuJoCo", aligned)
    if ctx.s_coords:
        solver_side = {"drive": ctx.s_vals, "sites": {p: measure.xyz(ctx.s_coords, p) for p in ctx.points}}
        _on_sweep(ctx, solver_side, "solver", ctx.s_coords)


def _on_sweep(ctx: RunContext, sweep: dict, who: str, solver_coords: list | None) -> None:
    """The continuous sweep (MuJoCo's or the solver's) at every precision point's own drive value
    (a station of the sweep: natsynth.sweeps.with_precision_points); one that is not (outside the
    range) fails its line."""
    model, result, drive = ctx.model, ctx.result, ctx.drive
    names = [n for n, e in model.entities.items() if not e.vector and e.kind != "fixed"]
    targets = precision_targets(model, result.design, drive, ctx.problem)
    group = "targets" if who == "MuJoCo" else "solver"
    rows = []
    for pp in model.precision_points:
        c = result.coordinates[pp]
        v = drive.value(c)
        lo, hi = float(sweep["drive"].min()), float(sweep["drive"].max())
        k = int(np.argmin(np.abs(sweep["drive"] - v)))
        # the station may be the range end a precision point just outside it was clamped to
        # (natsynth.sweeps.in_range): the match allows that edge_of the range too
        near = 1e-9 * max(1.0, abs(v)) + edge_of(lo, hi)
        exact = bool(in_range(v, lo, hi) and abs(sweep["drive"][k] - v) <= near)
        shown = drive_text(ctx, v, lo, hi)
        if not exact:
            ctx.report.add(group, f"P{pp}: on the {who} sweep", math.inf, 0.0,
                           detail=f"{shown} is not a station of the sweep [{lo:.6g}, {hi:.6g}]: "
                                  "its pose and targets are not checked")
            rows.append({"precision_point": pp, "drive": v, "checked": False})
            continue
        err = max(float(np.linalg.norm(sweep["sites"][n][k] - np.pad(c[n], (0, 3 - len(c[n])))))
                  for n in names)
        row = {"precision_point": pp, "drive": v, "pose_error": err, "checked": True, "targets": []}
        ctx.report.add(group, f"P{pp}: {who} sweep passes through the precision pose (max |Δ| / size)",
                       err / ctx.size, ctx.vopt["position_tol_rel"], "rel", detail=shown)
        sites = {n: sweep["sites"][n][k][: model.dim] for n in sweep["sites"]}
        for t in targets[pp]:
            src, coords = who, sites
            if t.vector or t.point not in sites:
                if solver_coords is None:
                    continue  # measured on the solver's sweep, where vectors exist
                src, coords = "solver", {n: np.asarray(x, float) for n, x in solver_coords[k].items()}
            note = "" if src == who else " (solver sweep: MuJoCo has no site for a vector)"
            line = target_line(ctx, group, pp, t, coords, note, detail=shown, source=src)
            row["targets"].append({**line, "source": src})
        rows.append(row)
    ctx.report.data[f"precision_points_{who.lower()}"] = rows
