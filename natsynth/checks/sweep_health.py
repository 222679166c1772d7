"""Did both sweeps run as sweeps: MuJoCo settled at every station with its loops closed and no
branch jump, the solver's continuous analysis reached every station."""

from __future__ import annotations

import json

from ..context import RunContext


def check(ctx: RunContext) -> None:
    mj, r = ctx.mj, ctx.report
    r.add("mujoco", "settled at every sweep point", 0.0 if mj["ok"] else 1.0, 0.0, detail=mj["message"])
    r.add("mujoco", "largest loop-closure violation", mj["max_violation"] / ctx.size,
          ctx.vopt["position_tol_rel"], "rel")
    r.add("mujoco", "branch jumps in the sweep", float(len(mj["branch_jumps"])), 0.0,
          detail=json.dumps(mj["branch_jumps"])[:200])
    r.add("solver", "continuous kinematic sweep", 0.0 if ctx.s_msg == "complete" else 1.0, 0.0,
          detail=ctx.s_msg)
