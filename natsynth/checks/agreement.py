"""Solver and MuJoCo agree along the whole sweep: every point's path, every output angle."""

from __future__ import annotations

import math

import numpy as np

from ..context import RunContext


def check(ctx: RunContext) -> None:
    r, v, cm, cs = ctx.report, ctx.vopt, ctx.curves["mujoco"], ctx.curves["solver"]
    if ctx.aligned:
        dmax = max(float(np.abs(cm[p] - cs[p]).max()) for p in ctx.points)
        r.add("agreement", "point paths, solver vs MuJoCo (max |Δ| / size)", dmax / ctx.size,
              v["agreement_tol_rel"], "rel")
    else:
        r.add("agreement", "point paths, solver vs MuJoCo", math.inf, v["agreement_tol_rel"],
              detail=f"sweeps cover {len(ctx.s_coords)} (solver) and {len(ctx.mj['drive'])} (MuJoCo) "
                     f"of {len(ctx.values)} points")
    for o in ctx.model.meta.get("output", []):
        if o["kind"] != "angle":
            continue
        a_mj = cm[o["name"]]
        if o["name"] in cs:
            r.add("agreement", f"{o['name']} angle, solver vs MuJoCo", float(np.abs(cs[o["name"]] - a_mj).max()),
                  v["agreement_tol_deg"], "deg")
        r.data.setdefault("swing", {})[o["name"]] = {
            "min_deg": float(a_mj.min()), "max_deg": float(a_mj.max()),
            "swing_deg": float(a_mj.max() - a_mj.min())}
