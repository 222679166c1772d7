"""``natsynth sensitivity``: which hardpoint coordinate (or design variable) moves camber, toe and
the wheel-centre track most, per mm, at full bump and rebound — by the implicit function theorem
(:mod:`synth.analysis.sensitivity`) on the synthesised design of a spec with a ``[wheel]`` section."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from natsynth.errors import CLIError
from natsynth.synth.analysis.kinematics import Drive
from natsynth.synth.analysis.sensitivity import WheelSensitivity, wheel_sensitivity
from natsynth.synth.core.model import Model

from .work import _accepted

TO_MM = {"m": 1000.0, "mm": 1.0, "cm": 10.0}


def length_to_mm(model: Model) -> float:
    return TO_MM.get(str(model.meta.get("units", "m")), 1000.0)


def nominal(model: Model, spec: str) -> tuple[Model, dict[str, float], dict[str, dict[str, list[float]]]]:
    """The spec's design, synthesised by its own strategy (the motion strategy may replace the model)."""
    from natsynth.synth.synthesis import synthesize

    r = synthesize(model)
    if not _accepted(r):
        raise CLIError(f"{spec}: synthesis did not converge ({r.message}); no sensitivities of an unsolved design", 1)
    if r.strategy is not None and getattr(r.strategy, "model", None) is not None:
        model = r.strategy.model
    return model, r.design, r.coordinates


def stations(model: Model, pose: dict[str, list[float]], drive: Drive, travel_mm: float, points: int) -> np.ndarray:
    """Wheel-centre heights from −travel to +travel around the reference pose (model units)."""
    ref = drive.value(pose)
    return ref + np.linspace(-travel_mm, travel_mm, points) / length_to_mm(model)


def wheel_setup(model: Model, spec: str) -> tuple[str, str, str, Drive]:
    w = model.meta.get("wheel")
    if not w:
        raise CLIError(f"{spec}: wheel: missing (camber and toe need [wheel] centre, axis_point, side)")
    d = model.meta.get("drive", {})
    if d.get("kind") != "coordinate":
        raise CLIError(f"{spec}: drive.kind: a wheel sweep needs a coordinate drive (wheel-centre height)")
    return w["centre"], w["axis_point"], w.get("side", "left"), Drive.from_meta(d)


def compute(model: Model, spec: str, travel_mm: float = 100.0, points: int = 21) -> tuple[WheelSensitivity, float]:
    """Nominal design and its wheel sensitivities; returns (sensitivities, length unit → mm)."""
    from ..pipeline import reference_pp
    from ..progress import Stage

    if not (0 < travel_mm <= 1e4) or not math.isfinite(travel_mm):
        raise CLIError(f"--travel {travel_mm}: expected a positive travel in mm")
    if not 2 <= points <= 10_000:
        raise CLIError(f"--points {points}: expected 2 to 10000")
    centre, axis_point, side, drive = wheel_setup(model, spec)
    with Stage(f"synthesis and wheel sensitivities ({points} stations)"):
        model, design, coords = nominal(model, spec)
        pose = coords[reference_pp(model)]
        values = stations(model, pose, drive, travel_mm, points)
        try:
            ws = wheel_sensitivity(model, design, pose, drive, values, centre, axis_point, side)
        except ValueError as e:
            raise CLIError(f"{spec}: {e}", 1) from None
    return ws, length_to_mm(model)


def ranking(ws: WheelSensitivity, to_mm: float, model: Model | None = None) -> list[dict[str, Any]]:
    """Per parameter: d camber, d toe (deg) and d track (mm) at full rebound (first station) and
    full bump (last station), per mm of a hardpoint coordinate (``P.x``), per the spec's unit of a
    design variable (mm, mm^2 or 1 in an mm spec: a knuckle coefficient is not a length; "per model
    unit" only in a spec without units)."""
    rows = []
    for j, p in enumerate(ws.parameters):
        hard = _is_hardpoint(p)
        per, unit = (1.0 / to_mm, "per mm") if hard else _design_per(model, p)
        rows.append({"parameter": p, "unit": unit,
                     "camber_deg_bump": math.degrees(ws.d_camber[-1, j]) * per,
                     "toe_deg_bump": math.degrees(ws.d_toe[-1, j]) * per,
                     "track_mm_bump": ws.d_lateral[-1, j] * to_mm * per,
                     "camber_deg_rebound": math.degrees(ws.d_camber[0, j]) * per,
                     "toe_deg_rebound": math.degrees(ws.d_toe[0, j]) * per,
                     "track_mm_rebound": ws.d_lateral[0, j] * to_mm * per})
    return rows


def _design_per(m: Model | None, name: str) -> tuple[float, str]:
    """(factor from per internal unit to per spec unit, label) of a design variable."""
    from natsynth.synth.spec.units import design_to_spec, design_unit

    u = design_unit(m, name) if m is not None else ""
    if not u:
        return 1.0, "per model unit"
    return 1.0 / design_to_spec(m, name), f"per {u} (design variable)"


def _is_hardpoint(p: str) -> bool:
    return "." in p


def run_sensitivity(model: Model, spec: str, out: str | None, travel_mm: float = 100.0, points: int = 21) -> int:
    from .plots import bars_png

    ws, to_mm = compute(model, spec, travel_mm, points)
    rows = ranking(ws, to_mm, model)
    hard = [r for r in rows if r["unit"] == "per mm"]
    print(f"natsynth sensitivity: {model.name}, {len(ws.parameters)} parameters, {points} stations over "
          f"±{travel_mm:g} mm (implicit function theorem at the synthesised design)")
    for metric, label in (("camber_deg_bump", "camber at full bump, deg per mm"),
                          ("toe_deg_bump", "toe at full bump, deg per mm"),
                          ("track_mm_bump", "track at full bump, mm per mm")):
        print(f"  {label} of a hardpoint coordinate (largest first):")
        for r in sorted(hard, key=lambda r: -abs(r[metric]))[:6]:
            print(f"    {r['parameter']:<8} {r[metric]:+.6f}")
    soft = [r for r in rows if r["unit"] != "per mm"]
    if soft:
        top = sorted(soft, key=lambda r: -abs(r["camber_deg_bump"]))[:3]
        print("  design variables, camber at full bump (deg per unit of the variable): "
              + ", ".join(f"{r['parameter']} {r['camber_deg_bump']:+.4g} {r['unit']}" for r in top) + " (see the CSV)")
    if out:
        from natsynth.validate.tables import rows_text, write_table_text

        from ..outputset import OutputSet
        from ..provenance import provenance

        ranked = sorted(rows, key=lambda r: -abs(r["camber_deg_bump"]))
        text = rows_text(list(rows[0]), [[f"{v:.9g}" if isinstance(v, float) else v for v in r.values()]
                                         for r in ranked])
        # one output set (natsynth.outputset): the previous complete folder or this one
        with OutputSet(out, info={"spec": str(Path(spec).resolve()), "command": "sensitivity"}) as oset:
            d = oset.path
            write_table_text(d / "sensitivity.csv", text, provenance=provenance(spec),
                             about=f"natsynth sensitivity of {model.name}: d(metric at full bump)/d(parameter)")
            bars_png(hard, "camber_deg_bump", str(d / "sensitivity_camber.png"),
                     label="d camber at full bump / d coordinate [deg per mm]")
            bars_png(hard, "toe_deg_bump", str(d / "sensitivity_toe.png"),
                     label="d toe at full bump / d coordinate [deg per mm]")
        print(f"  wrote {Path(out) / 'sensitivity.csv'}, sensitivity_camber.png, sensitivity_toe.png")
    return 0
