"""The motion strategy's own motion check (solver side), as one line."""

from __future__ import annotations

from ..context import RunContext


def check(ctx: RunContext) -> None:
    if ctx.motion is None:
        return
    md = ctx.motion.to_dict()
    ctx.report.data["motion_check_solver"] = md
    ctx.report.add("solver", "motion check: the continuous sweep from equilibrium passes through every "
                   "precision pose and meets the targets", 0.0 if ctx.motion.ok else 1.0, 0.0,
                   detail="; ".join(md.get("problems", [])) or "ok")
