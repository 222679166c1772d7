"""The motion strategy (method ``"motion"``): synthesis whose precision poses lie on the design's
own continuous motion.

A precision-point formulation solved all at once may put the poses on different branches or
assembly modes (the paper's five-link trap). This strategy composes the spec's switches, each of
which can be deleted from the spec:

* ``[analysis] start = "kinematic"`` — the precision poses start from a sweep of the start design
  from the reference pose, not from whatever the spec lists (:func:`synth.analysis.assembly.kinematic_poses`);
* ``[solver] continuation`` — precision points added in order of travel from the reference (§3.4;
  :mod:`synth.strategies.continuation`), each stage started from the previous design;
* ``[analysis] poses = "analysis"`` — every design step solves the poses by kinematic analysis and
  differentiates through it (:mod:`synth.solvers.motion`); else each stage is the paper's
  simultaneous Gauss-Newton;
* ``[analysis] motion_check`` — the result is swept from the reference pose and checked on the
  motion (:func:`synth.suspension.motion_check.motion_check`: camber, lateral, rods).

It is reached through the one front, :func:`synth.synthesis.synthesize`, which picks it when the spec
switches any of these on (or ``method = "motion"``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.errors import SpecError
from ..core.model import Model
from ..core.problem import Problem
from ..solvers.result import SynthesisResult

if TYPE_CHECKING:
    from ..analysis.assembly import Coords

METHOD = "motion"


def switches(model: Model) -> list[str]:
    """The motion-strategy switches a spec turns on (empty: the simultaneous methods apply)."""
    a = model.meta.get("analysis", {})
    on = []
    if a.get("start") == "kinematic":
        on.append("[analysis] start = \"kinematic\"")
    if a.get("poses") == "analysis":
        on.append("[analysis] poses = \"analysis\"")
    if a.get("motion_check"):
        on.append("[analysis] motion_check")
    if model.meta.get("solver", {}).get("continuation"):
        on.append("[solver] continuation")
    return on


@dataclass
class MotionStrategy:
    """What the motion strategy did besides the final solve: the stages, the motion check (None
    when switched off), the working model (start poses and design as solved) and wall times (s)."""

    model: Model
    stages: list[dict[str, Any]]
    motion: Any = None
    time_synthesis: float = 0.0
    time_check: float = 0.0
    switches: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True unless the motion check ran and failed."""
        return self.motion is None or bool(self.motion.ok)

    def to_dict(self) -> dict[str, Any]:
        return {"method": METHOD, "switches": self.switches, "stages": self.stages,
                "motion_check": None if self.motion is None else self.motion.to_dict(),
                "time_synthesis_s": self.time_synthesis, "time_check_s": self.time_check}


#: ``check(model, result, baseline=, step=) -> report`` with ``ok`` and ``to_dict()``: what the
#: ``[analysis] motion_check`` switch runs on the result (the caller's, e.g. the suspension's)
MotionCheck = Callable[..., Any]


def synthesize_on_motion(model: Model, *, start: str | None = None, continuation: Any = None,
                         check: bool | None = None, poses: str | None = None,
                         motion_check: MotionCheck | None = None, **solver: Any) -> SynthesisResult:
    """Synthesise ``model`` with the motion strategy its spec switches on; keyword arguments
    override the spec's switches. ``motion_check`` is what ``check`` (or the spec's
    ``[analysis] motion_check``) runs on the result: the strategy knows no vehicle, its caller
    passes the check (:func:`synth.synthesis.synthesize` passes the suspension's). Returns the
    final stage's :class:`SynthesisResult` with ``result.strategy`` a :class:`MotionStrategy`."""
    # the strategy's machinery (assembly, kinematics, continuation: ~25 ms) only when it runs:
    # synth.synthesis imports this module for switches() on every synthesize
    from ..analysis.assembly import analysis_config, drive_values, kinematic_poses, reference_point
    from ..core.reuse import compile_model
    from ..spec.load import solver_options
    from .continuation import continuation_stages

    t0 = time.perf_counter()
    cfg = analysis_config(model)
    opts = solver_options(model)
    opts.update(solver)
    opts.pop("method", None)  # the stages use the paper's Gauss-Newton (or the reduced method)
    goal = opts.pop("goal", None) or model.meta.get("solver", {}).get("goal", "exact")
    start = cfg.get("start", "spec") if start is None else start
    cont = model.meta.get("solver", {}).get("continuation", False) if continuation is None \
        else continuation
    check = bool(cfg.get("motion_check", False)) if check is None else check
    step = float(cfg.get("sweep_step", 0.005))
    pose_mode = cfg.get("poses", "unknowns") if poses is None else poses
    baseline = model
    work = model.copy()
    problem = compile_model(work)
    travel = drive_values(work, problem)
    reference = reference_point(work, travel)
    design = problem.design_values(problem.x0)
    ref_pose = problem.coordinates(problem.x0)[reference]
    tv = np.array(list(travel.values()))
    # start poses need no fine sweep: ten stations over the travel (branch jumps still refused)
    start_step = max(step, float(np.ptp(tv)) / 10.0)
    if start == "kinematic":
        start_poses, tr = kinematic_poses(work, design, ref_pose, travel, start_step,
                                          travel[reference])
        if not tr.ok.all():
            raise SpecError("analysis.start", f"the start design does not sweep the travel: "
                            f"{tr.message}")
        _set_poses(work, start_poses, list(work.precision_points))
    stages = continuation_stages(work, travel, reference, cont)
    res, log = _run_stages(work, stages, travel, reference, start, start_step, pose_mode, goal, opts)
    assert res is not None
    t_synth = time.perf_counter() - t0
    report = None
    t1 = time.perf_counter()
    if check:
        if motion_check is None:
            raise SpecError("analysis.motion_check", "the motion strategy was given no check to run: "
                            "synthesize through natsynth.synth.synthesize, or pass motion_check")
        report = motion_check(work, res, baseline=baseline, step=step)
    res.strategy = MotionStrategy(work, log, report, t_synth, time.perf_counter() - t1,
                                  switches(model))
    return res


def _run_stages(work: Model, stages: list[list[str]], travel: dict[str, float], reference: str, start: str,
                start_step: float, pose_mode: str, goal: str, opts: dict[str, Any]):
    """Solve each continuation stage in turn, carrying its design and poses into ``work``: (the
    last stage's result, one log entry per stage)."""
    from ..analysis.assembly import kinematic_poses
    from ..solvers.front import solve
    from ..solvers.motion import solve_on_motion
    from .continuation import restrict

    log: list[dict[str, Any]] = []
    solved: list[str] = []
    res = None
    for k, pps in enumerate(stages):
        new = [p for p in pps if p not in solved]
        if solved and new and start == "kinematic":
            # new precision points start on the motion of the current design
            d = res.design
            seeds, _ = kinematic_poses(restrict(work, solved + new), d, res.coordinates[reference],
                                       {p: travel[p] for p in solved + new}, start_step,
                                       travel[reference])
            _set_poses(work, seeds, new)
        sub = work if k == len(stages) - 1 and set(pps) == set(work.precision_points) \
            else restrict(work, pps)
        ts = time.perf_counter()
        if pose_mode == "analysis":
            res = solve_on_motion(sub, {p: travel[p] for p in pps}, goal=goal, **opts)
        else:
            res = solve(Problem.from_model(sub), method="gn", goal=goal, **opts)
        log.append({"precision_points": list(pps), "iterations": res.iterations,
                    "objective_initial": res.objective_initial,
                    "objective_final": res.objective_final, "status": res.status_name,
                    "time": time.perf_counter() - ts})
        # carry the design and the solved poses into the working model
        for name, v in res.design.items():
            if name in work.design:
                work.design[name].value = v
        _set_poses(work, res.coordinates, list(pps))
        solved = list(pps)
    return res, log


def _set_poses(model: Model, poses: dict[str, Coords], pps: list[str]) -> None:
    """Set the initial values of moving entities at ``pps`` from ``poses``."""
    for e in model.entities.values():
        if e.kind == "moving":
            for p in pps:
                e.initial[p] = np.asarray(poses[p][e.name], float)
