"""``natsynth run --perturb NAME=DELTA``: a what-if that the checks must catch."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from natsynth.errors import CLIError
from natsynth.output_files import write_json
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.core.model import Model
from natsynth.synth.solvers.result import SynthesisResult
from natsynth.synth.spec.units import design_to_spec, design_unit, result_to_spec_units

from .provenance import provenance
from .report import RunReport


def apply(model: Model, result: SynthesisResult, drive: Drive, pose: dict[str, list[float]],
          perturb: dict[str, float], report: RunReport, outdir: Path, spec: str) -> dict[str, list[float]]:
    """What-if: change design variables after synthesis (to prove the checks catch it). The
    synthesised result (``result.json``) is kept as it was; ``result.perturbed.json`` records the
    perturbation, the changed design and its poses re-assembled at every precision point's input
    (None where the changed design does not assemble there). Returns the re-assembled reference
    pose; ``result.design`` is the changed design from here on (export and sweeps use it)."""
    design = dict(result.design)
    internal = {}
    for k, dv in perturb.items():
        if k not in design:
            raise CLIError(f"--perturb: unknown design variable {k!r}; known: {', '.join(design)}")
        if not math.isfinite(dv):
            raise CLIError(f"--perturb: {k}={dv}: the change must be a finite number")
        # DELTA is typed in the spec's unit (mm in an mm spec), as every design value is shown
        f, unit = design_to_spec(model, k), design_unit(model, k)
        unit = "" if unit in ("", "1") else f" {unit}"
        internal[k] = dv / f
        design[k] += internal[k]
        report.notes.append(f"design variable {k} perturbed by {dv:+g}{unit} after synthesis")
        print(f"natsynth run: --perturb {k} {dv:+g}{unit} -> {design[k] * f:.6g}{unit} (after synthesis)")
    coords: dict[str, Any] = {}
    for pp in model.precision_points:
        an = Analysis(model, design, result.coordinates[pp], drive)
        q, ok = an.solve(drive.value(result.coordinates[pp]), an.q0)
        coords[pp] = an.coordinates(q) if ok else None
    an = Analysis(model, design, pose, drive)
    q, ok = an.solve(drive.value(pose), an.q0)
    if not ok:
        raise CLIError("--perturb: the perturbed design does not assemble at the reference input", 1)
    # in the spec's length unit, like result.json (synth.spec.units; result_file converts back)
    write_json(outdir / "result.perturbed.json", result_to_spec_units(model, {
        "outcome": "perturbed", "solved": False,
        "note": "a what-if: the synthesised design changed by --perturb after synthesis; not a synthesis "
                "result (result.json holds the synthesised design)",
        "perturbation": internal, "design_synthesised": dict(result.design), "design": design,
        "coordinates": coords, "spec": str(Path(spec).resolve()), "method": result.method,
        "provenance": provenance(spec)}))
    result.design.update(design)
    return an.coordinates(q)
