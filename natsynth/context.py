"""What a run knows as it goes: one typed object handed to every check (no string-keyed state)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from natsynth.synth.analysis.kinematics import Drive
from natsynth.synth.core.model import Model
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers.result import SynthesisResult

from .report import RunReport


@dataclass
class RunContext:
    """The spec's model and its result, the drive and reference pose, the run's options, and the
    sweeps once they are made. ``report`` collects the check lines; everything else is state."""

    spec: str
    model: Model
    original: Model                      # the model as loaded: the baseline design and its poses
    result: SynthesisResult
    outdir: Path                         # the staging folder of this run's output set
    drive: Drive
    pose: dict[str, list[float]]         # the reference configuration (exported, swept from)
    size: float
    vopt: dict[str, Any]                 # [validate], typed (synth.spec.load.validate_options)
    report: RunReport = field(default_factory=RunReport)
    motion: Any = None                   # the motion strategy's motion check, if it ran
    #: what the checked design is: "synthesised", or "perturbed" / "jittered" when --perturb /
    #: --jitter changed it after synthesis (its curves and golden file are named so, never as
    #: the synthesised design's)
    design_label: str = "synthesised"
    values: np.ndarray | None = None     # drive values of the sweeps
    xml: Path | None = None
    points: list[str] = field(default_factory=list)
    branches: dict | None = None         # the solver's branch report (crank drives)
    solver_circuit: list | None = None   # the solver's whole-circuit trace (coordinates)
    solver_branch: list | None = None    # the branch label of each sample of that trace (canonical)
    trace: Any = None                    # MuJoCo's circuit trace (validate.circuit)
    mj: dict[str, Any] = field(default_factory=dict)   # MuJoCo's sweep (natsynth.sweeps.mujoco_sweep)
    s_coords: list = field(default_factory=list)       # the solver's sweep: coordinates per station
    s_vals: np.ndarray | None = None
    s_msg: str = ""
    curves: dict[str, dict[str, np.ndarray]] = field(default_factory=lambda: {"solver": {}, "mujoco": {}})
    #: (precision point, input deg, target deg, MuJoCo deg, tolerance deg) of every output-angle
    #: target measured at its input (a function generator's structural error)
    angle_targets: list[tuple[str, float, float, float, float | None]] = field(default_factory=list)

    #: natsynth.provenance.provenance(spec): in result.json, validation.json, every CSV's sidecar, the MJCF
    provenance: dict[str, Any] = field(default_factory=dict)

    #: natsynth.plots_worker.FigureWorker drawing this run's figures, or None (drawn in process)
    figures: Any = None

    _problem: Any = None

    @property
    def problem(self) -> Any:
        """``model`` compiled, once for every check that needs its layout."""
        if self._problem is None:
            self._problem = Problem.from_model(self.model)
        return self._problem

    @property
    def least_squares(self) -> bool:
        return self.model.meta.get("solver", {}).get("goal") == "least_squares"

    @property
    def unit(self) -> str:
        """The model's length unit as the spec states it ("" for the paper's unitless examples)."""
        return str(self.model.meta.get("units", ""))

    @property
    def aligned(self) -> bool:
        """Solver and MuJoCo sweeps cover the same stations."""
        return self.values is not None and len(self.s_coords) == len(self.values) == len(self.mj.get("drive", []))
