"""Did both sweeps run as sweeps: MuJoCo settled at every station with its loops closed and no
branch jump, the solver's continuous analysis reached every station."""

from __future__ import annotations

import math

from ..context import RunContext

#: jumps named in a line's detail (every one is in validation.json's mujoco_sweep)
SHOWN = 10


def check(ctx: RunContext) -> None:
    mj, r = ctx.mj, ctx.report
    r.add("mujoco", "settled at every sweep point", 0.0 if mj["ok"] else 1.0, 0.0, detail=mj["message"])
    r.add("mujoco", "largest loop-closure violation", mj["max_violation"] / ctx.size,
          ctx.vopt["position_tol_rel"], "rel")
    r.add("mujoco", "branch jumps in the sweep", float(len(mj["branch_jumps"])), 0.0,
          detail=jumps_text(ctx, mj["branch_jumps"]))
    r.add("solver", "continuous kinematic sweep", 0.0 if ctx.s_msg == "complete" else 1.0, 0.0,
          detail=ctx.s_msg)


def jumps_text(ctx: RunContext, at: list[float]) -> str:
    """Where MuJoCo's sweep jumped branch (the drive values of the stations, SI), in the drive's
    unit as the run shows it (a crank in degrees); "none" when it did not."""
    if not at:
        return "none"
    rotary = ctx.drive.rotary
    unit = "deg" if rotary else (ctx.unit or "length units")
    shown = ", ".join(f"{math.degrees(v) if rotary else v:.6g}" for v in at[:SHOWN])
    more = f" ({len(at)} in all)" if len(at) > SHOWN else ""
    return f"at drive {shown} {unit}{more}"
