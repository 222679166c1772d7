"""A wheel run's artefacts besides its checks: the original design swept for comparison (solver
and MuJoCo), golden curve files of both designs, and the suspension-curves figure."""

from __future__ import annotations

import numpy as np

from natsynth.output_files import atomic_write_text
from natsynth.synth.core.problem import Problem
from natsynth.synth.spec.units import length_label

from . import measure
from .checks.wheel import solver_curves, travel_mm
from .context import RunContext
from .sweeps import reference_pp, solver_sweep

GOLDEN_COLUMNS = ["travel_mm", "camber_deg", "toe_deg", "lateral_mm", "longitudinal_mm", "vertical_mm"]


def compare(ctx: RunContext) -> dict | None:
    """The original design swept for comparison (solver and MuJoCo, ``model_original.xml``) and the
    suspension-curves figure asked for: everything the figure needs exists once both sweeps of the
    synthesised design are in, so a worker (natsynth.plots_worker) draws it while the checks run
    and the files are written here. Returns what :func:`write` finishes (None: not a wheel run);
    a note is kept for :func:`write`, so validation.json lists it where it always has."""
    if "wheel" not in ctx.model.meta:
        return None
    from natsynth import validate

    from . import plots
    from .export_pose import export_assembled
    from .plots_worker import draw

    w = ctx.model.meta["wheel"]
    side, to_mm = w.get("side", "left"), length_label(ctx.model)[0]
    travel = travel_mm(ctx)
    meas = ctx.mj["measurement"]
    series = {}
    sc = solver_curves(ctx)
    label = ctx.design_label  # a what-if's curves are never labelled as the synthesised design's
    if sc is not None:
        series[f"{label}: solver"] = {"travel_mm": travel, **sc}
    series[f"{label}: MuJoCo"] = {"travel_mm": travel, **meas.curves(to_mm)}
    # the panels and these curves drawn now (by a worker: while the original design is swept here)
    figure = ctx.outdir / "suspension_curves.png"
    draw(ctx.figures, figure.name, plots.suspension_begin, figure, travel, dict(series))
    values = ctx.values
    m0, notes = None, []
    try:  # the original design, for comparison: context, not a check — say why it is missing
        base = ctx.original
        p0 = Problem.from_model(base)
        pose0 = p0.coordinates(p0.x0)[reference_pp(base)]
        design0 = p0.design_values(p0.x0)
        c0, _, _ = solver_sweep(base, design0, pose0, ctx.drive, values)
        if len(c0) == len(values):
            series["original: solver"] = {"travel_mm": travel, **measure.wheel_curves(
                c0, w["centre"], w["axis_point"], side, np.asarray(pose0[w["centre"]], float), to_mm)}
        xml0 = ctx.outdir / "model_original.xml"
        atomic_write_text(xml0, export_assembled(base, design0, pose0,
                                                 drive_range=(float(values[0]), float(values[-1])),
                                                 provenance=ctx.provenance))
        m0 = validate.sweep(str(xml0), values=values, warn=False)
        series["original: MuJoCo"] = {"travel_mm": travel, **m0.curves(to_mm)}
    except Exception as e:  # noqa: BLE001 - any failure of the comparison is reported, never fatal
        m0 = None
        notes.append(f"original design not swept: {type(e).__name__}: {e}")
    marks: dict[str, list[tuple[float, float]]] = {}
    for t in ctx.vopt["targets"]["point"]:
        marks.setdefault(t["quantity"], []).append((float(t["travel_mm"]), float(t["value"])))
    draw(ctx.figures, figure.name, plots.suspension_curves, figure,
         f"{ctx.model.name}: wheel travel {travel.min():+.0f}..{travel.max():+.0f} mm", travel, series, marks)
    return {"original": m0, "notes": notes}


def write(ctx: RunContext, compared: dict | None) -> None:
    """The golden curve files of both designs (``compared``: :func:`compare`'s, after the checks):
    ``golden_original.csv`` and ``golden_<design_label>.csv`` (synthesised, or a what-if's)."""
    if compared is None:
        return
    to_mm = length_label(ctx.model)[0]
    ctx.report.notes.extend(compared["notes"])
    m0 = compared["original"]
    if m0 is not None:
        try:
            m0.to_csv(ctx.outdir / "golden_original.csv", length_scale=to_mm, columns=GOLDEN_COLUMNS,
                      provenance=ctx.provenance)
        except Exception as e:  # noqa: BLE001 - as above: the comparison is context, never fatal
            ctx.report.notes.append(f"original design not swept: {type(e).__name__}: {e}")
    ctx.mj["measurement"].to_csv(ctx.outdir / f"golden_{ctx.design_label}.csv", length_scale=to_mm,
                                 columns=GOLDEN_COLUMNS, provenance=ctx.provenance)
