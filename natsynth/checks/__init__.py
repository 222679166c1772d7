"""The checks of a run, small units with one interface: ``check(ctx: RunContext) -> None`` adds
check lines to ``ctx.report`` (and JSON-able summaries to ``ctx.report.data``); a check that does
not apply to the run (a crank check on a coordinate drive) adds nothing. They run in
:data:`CHECKS` order, after the export and the sweeps (``natsynth.pipeline``)."""

from __future__ import annotations

from . import agreement, circuit, motion, precision, sweep_health, wheel

#: every check of a run, in the order its lines are printed
CHECKS = (motion.check, sweep_health.check, agreement.check, precision.check, circuit.check,
          wheel.check)

__all__ = ["CHECKS"]
