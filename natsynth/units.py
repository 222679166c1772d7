"""The model's length unit where people read lengths (mm): one conversion, written once."""

from __future__ import annotations

from synth.model import Model

#: mm per model length unit; a model without a unit is in metres (SI inside)
TO_MM = {"m": 1000.0, "mm": 1.0, "cm": 10.0, "": 1000.0}


def length_to_mm(model: Model) -> float:
    """Factor from the model's length unit to mm."""
    unit = str(model.meta.get("units", ""))
    if unit not in TO_MM:
        raise ValueError(f"mechanism.units: unknown length unit {unit!r}; known: m, mm, cm")
    return TO_MM[unit]
