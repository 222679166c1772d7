"""Length units of a spec: ``[mechanism] units = "m" | "mm" | "cm"``, SI inside.

A spec may give its lengths in millimetres (hardpoints in this field are). The loader converts
every length of the spec to metres before the model is built (:func:`to_si`), so the problem the
solvers see is the same, to rounding, whatever unit the spec was written in: the same design (1e-9
relative), the same iteration count and the same verdicts with every method. Residual rows are
then in m**k (k the row's ``length_power``): distance rows m², angle rows dimensionless, positions
m — comparable for mechanisms of metre size, which is what SI gives every spec that states a unit.
``docs/units.md`` has the rule and the list of converted fields.

A spec without ``units`` is unitless: nothing is converted and no output claims a unit (no ``_mm``
column). :func:`length_to_mm` says by how much an internal length is multiplied to get mm.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from typing import Any

import numpy as np

from ..core.constraints import KINDS, ConstraintKind
from ..core.errors import SpecError

#: metres per unit
UNIT_SCALE = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}

#: lengths outside the constraints, by section
_SECTION_LENGTHS = {"analysis": ("lateral_tolerance", "min_rod_clearance", "sweep_step"),
                    "wheel": ("radius", "width"), "validate": ("min_rod_clearance",)}


def unit_scale(doc: dict[str, Any]) -> float:
    """Metres per spec length unit (1 for a unitless spec)."""
    units = doc.get("mechanism", {}).get("units") if isinstance(doc.get("mechanism"), dict) else None
    if units is None:
        return 1.0
    if units not in UNIT_SCALE:
        raise SpecError("mechanism.units", f"unknown length unit {units!r}; known: {', '.join(UNIT_SCALE)}")
    return UNIT_SCALE[units]


def kind_of(kind: Any) -> type[ConstraintKind] | None:
    """The registered kind named ``kind`` (None for an unknown one or a value that is no name:
    the loader reports those; conversion leaves their fields as they are)."""
    return KINDS.get(kind) if isinstance(kind, str) else None


def converted_last(kind: Any) -> bool:
    """Whether a constraint of ``kind`` has a length whose power is that of what it anchors
    (a design variable's: known once every other constraint has been read)."""
    cls = kind_of(kind)
    return cls is not None and "anchored" in cls.field_powers.values()


class Scaler:
    """Multiplies lengths by ``s`` (to the power of each field) and notes the power of every
    design variable it meets: one power per variable, or a one-line error."""

    def __init__(self, s: float, design: Iterable[str], vectors: Iterable[str],
                 bits: int | None = None) -> None:
        self.s = s
        #: round every converted number to this many significant bits (None: exact product);
        #: see synth.solvers.scaling for why
        self.bits = bits
        self.design, self.vectors = set(design), set(vectors)
        self.design_power: dict[str, tuple[int, str]] = {}

    def is_vector(self, ref: Any) -> bool:
        return isinstance(ref, str) and ref.partition("@")[0] in self.vectors

    def note(self, name: str, power: int, where: str) -> None:
        old = self.design_power.setdefault(name, (power, where))
        if old[0] != power:
            raise SpecError(where, f"design variable {name!r} is a length**{power} here but a "
                            f"length**{old[0]} at {old[1]}: with units set, one variable has one unit")

    def power_of(self, name: str) -> int:
        """The length power of design variable ``name`` (0 when no length field uses it)."""
        return self.design_power.get(name, (0, ""))[0]

    def value(self, v: Any, power: int, where: str) -> Any:
        """``v`` (number, design-variable name, list or {pp: value}) with its lengths converted."""
        if isinstance(v, bool):
            return v
        if isinstance(v, (int, float)):
            return self._round(v * self.s**power) if power else v
        if isinstance(v, str):
            if v in self.design:
                self.note(v, power, where)
            return v
        if isinstance(v, np.ndarray):
            return self._round(v * self.s**power) if power else v
        if isinstance(v, list):
            return [self.value(x, power, f"{where}[{i}]") for i, x in enumerate(v)]
        if isinstance(v, dict):
            return {k: self.value(x, power, f"{where}.{k}") for k, x in v.items()}
        return v

    def _round(self, v: Any) -> Any:
        if self.bits is None:
            return v
        m, e = np.frexp(v)
        out = np.ldexp(np.round(m * 2.0**self.bits) / 2.0**self.bits, e)
        return float(out) if np.ndim(out) == 0 else out

    def constraint(self, kind: Any, c: dict, where: str, tolerance: Any = None) -> Any:
        """Convert the fields of one constraint in place (``c`` without kind / weight / label /
        at); returns the converted ``tolerance``. Anchors: call after every other constraint."""
        cls = kind_of(kind)
        table = cls.field_powers if cls is not None else {}
        rp = cls.row_power(c, self.is_vector) if cls is not None else 0
        for f, p in table.items():
            if f not in c or p is None:
                continue
            if p == "anchored":
                if "design" in c:
                    p = self.power_of(c["design"]) if isinstance(c["design"], str) else 0
                else:
                    p = rp
            elif p == "row":
                p = rp
            elif callable(p):
                p = p(c, self.is_vector)
            if isinstance(p, list):  # one power per entry (lincomb coefficients)
                v = c[f]
                if isinstance(v, list):
                    c[f] = [self.value(x, p[i] if i < len(p) else 0, f"{where}.{f}[{i}]")
                            for i, x in enumerate(v)]
                continue
            c[f] = self.value(c[f], int(p), f"{where}.{f}")
        if tolerance is None:
            return None
        tp = cls.tolerance_power if cls is not None else "row"
        return self.value(tolerance, rp if tp == "row" else tp, f"{where}.tolerance")

    def sections(self, doc: dict) -> None:
        """Convert the lengths of the spec's other sections (drive range, analysis, wheel,
        validate) in place; ``doc`` is a parsed spec or a model's ``meta``."""
        drive = doc.get("drive")
        if isinstance(drive, dict) and drive.get("kind") in ("coordinate", "slide", "prismatic") \
                and "range" in drive:
            drive["range"] = self.value(drive["range"], 1, "drive.range")
        for section, keys in _SECTION_LENGTHS.items():
            t = doc.get(section)
            if isinstance(t, dict):
                for k in keys:
                    if k in t:
                        t[k] = self.value(t[k], 1, f"{section}.{k}")


def to_si(doc: dict[str, Any], powers: dict[str, int] | None = None) -> dict[str, Any]:
    """A copy of the parsed spec ``doc`` with every length in metres (``doc`` unchanged);
    ``powers``, when given, receives the length power of every design variable (0: not a length)."""
    s = unit_scale(doc)
    if s == 1.0 and (powers is None or doc.get("mechanism", {}).get("units") is None):
        return doc
    doc = copy.deepcopy(doc)
    design = doc.get("design") if isinstance(doc.get("design"), dict) else {}
    vectors = doc.get("vectors") if isinstance(doc.get("vectors"), dict) else {}
    sc = Scaler(s, design, vectors)
    for section, power in (("points", 1), ("vectors", 0)):
        for name, body in (doc.get(section) or {}).items():
            if isinstance(body, dict):
                for k in ("fixed", "initial", "prescribed"):
                    if k in body:
                        body[k] = sc.value(body[k], power, f"{section}.{name}.{k}")
    cons = doc.get("constraint") or []
    cons = [(i, c) for i, c in enumerate(cons if isinstance(cons, list) else []) if isinstance(c, dict)]
    # anchors last: an anchored design variable's power comes from the constraints that use it
    for i, c in sorted(cons, key=lambda ic: converted_last(ic[1].get("kind"))):
        tol = sc.constraint(c.get("kind"), c, f"constraint[{i}]", c.get("tolerance"))
        if tol is not None:
            c["tolerance"] = tol
    for name, body in design.items():
        power = sc.power_of(name)
        if power == 0:
            continue
        if isinstance(body, dict):
            for k in ("value", "lower", "upper"):
                if k in body:
                    body[k] = sc.value(body[k], power, f"design.{name}.{k}")
        else:
            design[name] = sc.value(body, power, f"design.{name}")
    sc.sections(doc)
    if powers is not None:
        powers.update({str(name): sc.power_of(name) for name in design})
    return doc


# -- what outputs are in -----------------------------------------------------------------------
def spec_unit(model: Any) -> str | None:
    """The length unit the spec was written in (``model.meta["spec_units"]``), None when unitless."""
    return model.meta.get("spec_units")


def length_to_mm(model: Any) -> float | None:
    """Factor from an internal length to millimetres: 1000 for a spec with units (SI inside);
    None for a unitless spec (its outputs must not claim mm: label them in model units)."""
    return 1000.0 if spec_unit(model) else None


def length_to_spec(model: Any) -> float:
    """Factor from an internal length (m) back to the spec's own unit (1 when unitless)."""
    u = spec_unit(model)
    return 1.0 / UNIT_SCALE[u] if u else 1.0


def length_label(model: Any) -> tuple[float, str]:
    """(factor, unit suffix) for a length column: (1000, "mm") with units, (1, "u") without."""
    f = length_to_mm(model)
    return (f, "mm") if f is not None else (1.0, "u")


# -- results in the spec's own unit ---------------------------------------------------------------
#: the result fields written in the spec's length unit (everything else in a result stays SI); the
#: design-like ones map design variable -> value (or change of value: a --perturb what-if's)
DESIGN_FIELDS = ("design", "design_initial", "design_synthesised", "perturbation")
SPEC_UNIT_FIELDS = (*DESIGN_FIELDS, "coordinates")


def design_power(model: Any, name: str) -> int:
    """Length power of design variable ``name`` (1 a length, 2 an area, 0 not a length)."""
    return int(model.meta.get("design_length_power", {}).get(name, 0))


def design_to_spec(model: Any, name: str) -> float:
    """Factor from the internal value of design variable ``name`` to the spec's unit."""
    return length_to_spec(model) ** design_power(model, name)


def design_unit(model: Any, name: str) -> str:
    """``"mm"``, ``"mm^2"``, ``"1"`` (not a length) or ``""`` (a unitless spec)."""
    u = spec_unit(model)
    if not u:
        return ""
    p = design_power(model, name)
    return "1" if p == 0 else u if p == 1 else f"{u}^{p}"


def units_record(model: Any, fields: list[str] | None = None) -> dict[str, Any] | None:
    """result.json's ``units``: the spec's length unit, the unit of each design variable, and
    which ``fields`` are in it; None for a unitless spec (its numbers are as written)."""
    u = spec_unit(model)
    if not u:
        return None
    fields = list(fields or [])
    return {"length": u, "angle": "rad", "design": {n: design_unit(model, n) for n in model.design},
            "fields": fields,
            "note": f"{', '.join(fields)} are in the spec's unit ({u}); every other length in "
                    "this file (residuals, tolerances, sizes, strategy) is in m, natsynth's internal SI"}


def _scaled(v: Any, f: float) -> Any:
    """``v * f`` for a number (a bool is no number here); anything else as it is."""
    return v * f if isinstance(v, (int, float)) and not isinstance(v, bool) else v


def _convert(model: Any, d: dict[str, Any], f: float) -> dict[str, Any]:
    out = dict(d)
    for key in DESIGN_FIELDS:
        if isinstance(d.get(key), dict):
            out[key] = {k: _scaled(v, f ** design_power(model, k)) for k, v in d[key].items()}
    if isinstance(d.get("coordinates"), dict):
        vec = {n for n, e in model.entities.items() if e.vector}  # unit vectors have no length

        def pose(ents: Any) -> Any:
            if not isinstance(ents, dict):
                return ents
            return {n: [_scaled(x, f) for x in v] if n not in vec and isinstance(v, list) else v
                    for n, v in ents.items()}
        out["coordinates"] = {pp: pose(ents) for pp, ents in d["coordinates"].items()}
    return out


def result_to_spec_units(model: Any, d: dict[str, Any]) -> dict[str, Any]:
    """A result dict (``SynthesisResult.to_dict()``, SI) with ``SPEC_UNIT_FIELDS`` in the spec's
    length unit and ``units`` saying so; a unitless spec's dict unchanged (no ``units``)."""
    rec = units_record(model, [k for k in SPEC_UNIT_FIELDS if isinstance(d.get(k), dict)])
    if rec is None:
        return d
    out = _convert(model, d, length_to_spec(model))
    out["units"] = rec
    return out


def result_to_si(model: Any, d: dict[str, Any]) -> dict[str, Any]:
    """The inverse of :func:`result_to_spec_units` for a result read back; a dict without
    ``units`` (a unitless spec, or a file from before the field) is SI already."""
    rec = d.get("units")
    if not isinstance(rec, dict):
        return d
    u = rec.get("length")
    if u not in UNIT_SCALE:
        raise SpecError("units.length", f"unknown length unit {u!r}; known: {', '.join(UNIT_SCALE)}")
    return _convert(model, d, UNIT_SCALE[u])
