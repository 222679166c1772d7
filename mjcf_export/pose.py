"""Whether the pose to write assembles: the design's equations evaluated once at it, no solve.

MuJoCo holds whatever geometry the file states, so a pose that is not a configuration of the
design would be exported as a silently different mechanism. The exporter does not move the pose
(that is kinematic analysis, the caller's: ``natsynth.export_pose`` Newton-polishes it with
synth's own analysis); it evaluates the residual of the problem that analysis solves — the
design held, the constraints that describe one configuration, the drive held at the pose's own
value — and refuses a pose whose largest row exceeds ``ASSEMBLY_RESIDUAL`` × scale².
"""

from __future__ import annotations

from typing import Any

import numpy as np
from natsynth.synth.core.constraints import KINDS, describes_configuration
from natsynth.synth.core.drive import Drive, configuration_model, fixed_values
from natsynth.synth.core.errors import SpecError
from natsynth.synth.core.model import Model
from natsynth.synth.core.problem import Problem

from .errors import ExportError
from .inputs import check_pose_entities
from .text import one_line, quote

#: accepted max |Φ| / scale² at the written pose, scale the largest |z| of the problem (a design
#: whose redundant equations disagree slightly, e.g. a synthesised triple-product value a little
#: off 1, has only a least-squares assembly: the residual kinematic analysis accepts for it)
ASSEMBLY_RESIDUAL = 1e-6
DRIVE_VALUE = "__drive__"  # the held design variable of the drive row


def configuration_drive(model: Model) -> Drive | None:
    """The drive whose row holds the pose's own drive value, or None: no drive, or a spatial crank
    (synth's ``angle2d`` driver row is planar; the pose states the crank angle anyway)."""
    drive = model.meta.get("drive")
    if drive is None or (drive["kind"] == "crank" and model.dim != 2):
        return None
    return Drive.from_meta(drive)


def geometric(model: Model) -> Model:
    """``model`` with the constraints that describe one configuration only (no requirement, no
    ``name@pp``, no value per precision point)."""
    out = model.copy()
    out.constraints = [c for c in out.constraints if describes_configuration(KINDS[c.kind], c.fields, c.at)]
    return out


def check_assembled(model: Model, design: dict[str, float], pose: dict[str, Any]) -> float:
    """Largest residual of the design's equations at ``pose`` (synth's residual units: length² for
    a distance, ...); an :class:`ExportError` naming the largest row and the tolerance if the pose
    does not assemble. ``design``: every design variable (``inputs.full_design``)."""
    check_pose_entities(model, pose)
    full = {**fixed_values(model, design), **{n: list(v) for n, v in pose.items()}}
    try:
        problem = Problem.from_model(configuration_model(geometric(model), design, full,
                                                         configuration_drive(model), DRIVE_VALUE))
    except SpecError as e:  # the one-configuration model rebuilt from this model and pose is refused
        raise ExportError(f"the pose cannot be checked: {one_line(str(e))}") from e
    r = np.abs(problem.residual(problem.x0))
    if r.size == 0:
        return 0.0
    scale = max(float(np.abs(problem.z(problem.x0)).max()), 1e-12)
    tol = ASSEMBLY_RESIDUAL * scale**2
    worst = int(np.argmax(np.where(np.isfinite(r), r, np.inf)))
    if r[worst] <= tol:
        return float(r[worst])
    raise ExportError(f"the pose does not assemble at the given design: {_row(problem, worst)} has residual "
                      f"{r[worst]:.3g} (tolerance {tol:.3g}, {ASSEMBLY_RESIDUAL:g} x scale {scale:.3g} squared): "
                      "assemble the pose on the design first",
                      api="natsynth.export_pose.export_assembled polishes it with synth's kinematic analysis; "
                          "check_pose=False writes the pose as it is")


def _row(problem: Any, k: int) -> str:
    """Which constraint (and which of its equations) residual entry ``k`` of ``problem`` is."""
    for inst, sl in zip(problem.instances, problem.slices):
        if sl.start <= k < sl.stop:
            n_eq = inst.kind.n_eq()
            eq = f", equation {(k - sl.start) % n_eq + 1} of {n_eq}" if n_eq > 1 else ""
            return f"constraint {quote(inst.label)} ({inst.kind.name}{eq})"
    return f"residual row {k}"
