"""The pose an export writes: the given configuration Newton-polished on its design.

A synthesis result satisfies its constraints only to the solver tolerance (or, for an
over-determined problem, not at all), and MuJoCo holds whatever geometry the file states. The
exporter solves nothing (``natsynth.mjcf_export.pose`` only checks that the pose assembles), so
its callers in the app assemble the pose first with synth's own kinematic analysis
(:class:`natsynth.synth.analysis.kinematics.Analysis`, the design's geometric constraints at the pose's own
drive value) and hand the largest point correction to the file as ``natsynth:pose_correction``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from natsynth import mjcf_export
from natsynth.mjcf_export.errors import ExportError
from natsynth.mjcf_export.inputs import (
    check_meta,
    check_pose_entities,
    full_design,
    point_coords,
)
from natsynth.mjcf_export.pose import ASSEMBLY_RESIDUAL, geometric
from natsynth.mjcf_export.text import one_line, quote
from natsynth.synth.core.drive import Drive, fixed_values
from natsynth.synth.core.errors import SpecError
from natsynth.synth.core.model import Model

Coords = dict[str, list[float]]


def _polish(model: Model, design: dict[str, float], pose: dict[str, Any]) -> Coords:
    """Every entity's coordinates after Newton on the frozen design's geometric constraints at the
    pose's own drive value. A design whose redundant equations disagree slightly has no exact
    assembly: its least-squares one is accepted below ``ASSEMBLY_RESIDUAL`` × scale²."""
    from natsynth.synth.analysis.kinematics import Analysis

    drive = model.meta["drive"]
    if drive["kind"] == "crank" and model.dim != 2:
        raise ExportError("synth's kinematic analysis has no spatial crank, so the pose cannot be "
                          "polished", api="pass an exactly assembled pose to natsynth.mjcf_export.export_mjcf")
    drv = Drive.from_meta(drive)
    full = {**fixed_values(model, design), **{n: list(v) for n, v in pose.items()}}
    try:
        an = Analysis(geometric(model), design, full, drv)
        q, _ = an.solve(drv.value(full), an.q0, tol=1e-14, max_iter=50)
        residual = an.residual_norm(q)
    except SpecError as e:  # the analysis model rebuilt from this model and pose is refused
        raise ExportError(f"the pose cannot be assembled: {one_line(str(e))}") from e
    except np.linalg.LinAlgError as e:
        raise ExportError(f"the pose cannot be assembled: the assembly equations are singular ({e})") from e
    if not np.all(np.isfinite(q)) or not residual <= ASSEMBLY_RESIDUAL * an.scale ** 2:
        raise ExportError(f"the pose does not assemble at the given design (Newton stops at residual "
                          f"{residual:.3g}): it is not a configuration of this design",
                          api="pass a configuration of this design")
    return an.coordinates(q)


def assembled_pose(model: Model, design: dict[str, float], pose: dict[str, Any], *,
                   max_correction: float = 1e-2) -> tuple[Coords, float | None]:
    """``pose`` assembled on ``design`` and the largest point correction that made (length unit), for
    ``export_mjcf(model, design, pose, pose_correction=correction)``; a model without a drive has
    no analysis to assemble it: ``pose`` as given and None.

    ``max_correction`` is the largest accepted correction relative to the mechanism size
    (bounding-box diagonal): a bigger one means ``pose`` is far from any configuration of
    ``design`` (or Newton went to another branch), which is an :class:`ExportError`. The default
    1 % admits the mm-sized corrections of a least-squares (not exact) synthesis such as the
    motion-valid five-link."""
    if isinstance(max_correction, bool) or not isinstance(max_correction, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(max_correction) and max_correction > 0):
        raise ExportError(f"max_correction: expected a positive finite number, got {quote(max_correction, 40)}")
    bound = float(max_correction)
    if not isinstance(model, Model):
        raise ExportError(f"model: expected a natsynth.synth.Model, got {type(model).__name__}")
    check_meta(model)
    if model.meta.get("drive") is None:
        return pose, None
    values = full_design(model, design)
    given = point_coords(model, values, pose)  # checks the pose before anything uses it
    check_pose_entities(model, pose)
    try:
        polished = {**pose, **_polish(model, values, pose)}
    except ExportError:
        raise
    except (ValueError, KeyError, IndexError, TypeError, ArithmeticError) as e:  # one line, as the exporter's
        raise ExportError(f"cannot export mechanism {quote(model.name)}: unexpected "
                          f"{type(e).__name__}: {one_line(str(e))}") from e
    coords = point_coords(model, values, polished)
    worst = max(coords, key=lambda p: float(np.abs(coords[p] - given[p]).max()))
    correction = float(np.abs(coords[worst] - given[worst]).max())
    allc = np.array(list(given.values()))
    size = float(np.linalg.norm(allc.max(axis=0) - allc.min(axis=0))) or 1.0
    if correction > bound * size:
        raise ExportError(f"the pose does not assemble at the given design: assembling it moves point "
                          f"{quote(worst)} by {correction:.3g} (more than {bound:g} x the "
                          f"mechanism size {size:.3g})", api="pass a configuration of this design")
    return polished, correction


def export_assembled(model: Model, design: dict[str, float], pose: dict[str, Any], *,
                     max_correction: float = 1e-2, **options: Any) -> str:
    """:func:`natsynth.mjcf_export.export_mjcf` of ``pose`` assembled on ``design`` first
    (:func:`assembled_pose`); ``options`` are the exporter's keywords."""
    polished, correction = assembled_pose(model, design, pose, max_correction=max_correction)
    return mjcf_export.export_mjcf(model, design, polished, pose_correction=correction, **options)
