"""A wheel's curves over its travel: solver vs MuJoCo agreement of camber, toe and the wheel-centre
displacement, the spec's ``[validate]`` targets on MuJoCo's curves, and the closest approach of two
rods along MuJoCo's sweep."""

from __future__ import annotations

import math

import numpy as np

from natsynth.synth.spec.units import length_label

from .. import measure
from ..context import RunContext
from ..sweeps import edge_of, in_range


def travel_mm(ctx: RunContext) -> np.ndarray:
    """Wheel travel of every station, mm from the reference configuration."""
    return (ctx.values - ctx.drive.value(ctx.pose)) * length_label(ctx.model)[0]


def solver_curves(ctx: RunContext) -> dict[str, np.ndarray] | None:
    """The solver sweep's wheel curves (None when it did not reach every station)."""
    if len(ctx.s_coords) != len(ctx.values):
        return None
    w = ctx.model.meta["wheel"]
    return measure.wheel_curves(ctx.s_coords, w["centre"], w["axis_point"], w.get("side", "left"),
                                np.asarray(ctx.pose[w["centre"]], float), length_label(ctx.model)[0])


def check(ctx: RunContext) -> None:
    if "wheel" not in ctx.model.meta:
        return
    from natsynth.mjcf_export import site_name

    r, v = ctx.report, ctx.vopt
    meas = ctx.mj["measurement"]
    # the settled stations only (natsynth.sweeps.mujoco_sweep): an unsettled one is no measurement
    keep = np.asarray(meas.settled, bool)
    mc = {k: v[keep] for k, v in meas.curves(length_label(ctx.model)[0]).items()}
    travel = travel_mm(ctx)[keep]
    if not keep.any():
        r.add("targets", "wheel quantities (MuJoCo)", math.inf, 0.0, detail="no station of the MuJoCo sweep settled")
        return
    r.data["wheel_mujoco"] = {k: mc[k].tolist() for k in ("camber_deg", "toe_deg", "lateral_mm",
                                                          "longitudinal_mm", "vertical_mm")}
    sc = solver_curves(ctx)
    if sc is not None:
        for q, tol, unit in (("camber_deg", v["agreement_tol_deg"], "deg"), ("toe_deg", v["agreement_tol_deg"], "deg"),
                             ("lateral_mm", v["agreement_tol_mm"], "mm"),
                             ("longitudinal_mm", v["agreement_tol_mm"], "mm")):
            r.add("agreement", f"{q}, solver vs MuJoCo", float(np.abs(sc[q][keep] - mc[q]).max(initial=0.0)),
                  tol, unit)
    for t in v["targets"]["point"]:
        q, at_mm = t["quantity"], float(t["travel_mm"])
        if not in_range(at_mm, travel.min(), travel.max()):  # up to edge_of the range (sweeps)
            r.add("targets", f"{q} at {at_mm:+.0f} mm travel = {t['value']:g}", math.inf, float(t["tolerance"]),
                  q.rsplit("_", 1)[-1], detail=f"outside the swept travel {travel.min():+.1f}..{travel.max():+.1f} mm")
            continue
        val = float(np.interp(at_mm, travel, mc[q]))
        r.add("targets", f"{q} at {at_mm:+.0f} mm travel = {t['value']:g} (MuJoCo {val:.6g})",
              abs(val - float(t["value"])), float(t["tolerance"]), q.rsplit("_", 1)[-1])
    for t in v["targets"]["bound"]:
        q = t["quantity"]
        lo, hi = t.get("travel_mm", [travel.min(), travel.max()])
        edge = edge_of(travel.min(), travel.max())
        sel = (travel >= lo - edge) & (travel <= hi + edge)
        dev = float(np.abs(mc[q][sel] - float(t.get("value", 0.0))).max()) if sel.any() else math.inf
        r.add("targets", f"worst |{q} − {t.get('value', 0.0):g}| over {lo:+.0f}..{hi:+.0f} mm (MuJoCo)",
              dev, float(t["tolerance"]), q.rsplit("_", 1)[-1])
    rods = [b["points"] for b in ctx.model.meta.get("body", []) if len(b["points"]) == 2]
    if len(rods) > 1 and v["min_rod_clearance"] is not None:
        paths = {n: meas.path(site_name(n))[keep] for rod in rods for n in rod}
        worst, pair = math.inf, None
        for i in range(len(rods)):
            for j in range(i + 1, len(rods)):
                a, b = rods[i], rods[j]
                if set(a) & set(b):
                    continue
                dmin = float(measure.segment_distance(paths[a[0]], paths[a[1]], paths[b[0]], paths[b[1]]).min())
                if dmin < worst:
                    worst, pair = dmin, (a, b)
        need, to_mm = float(v["min_rod_clearance"]), length_label(ctx.model)[0]
        r.add("targets", f"closest approach of two rods over the sweep ≥ {need * to_mm:g} mm "
              "(MuJoCo; value = shortfall)", max(0.0, need - worst) * to_mm, 0.0, "mm",
              detail=f"{worst * to_mm:.2f} mm between rods {pair}")
        r.data["min_rod_clearance_mm"] = worst * to_mm
