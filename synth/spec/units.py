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
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from ..core.errors import SpecError

#: metres per unit
UNIT_SCALE = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}

#: length power of every field of every kind (tests/test_scaling.py checks that each kind's
#: ``fields`` are all listed): an int, "row" (the instance's row power, :func:`row_power`), a
#: function ``(fields, is_vector) -> power`` (one power, or a list of powers for a list field),
#: or None (an entity reference or a flag: not a number to convert)
_Power = int | str | Callable[[dict, Callable[[Any], bool]], "int | list[int]"] | None


def _seg(name: str) -> Callable[[dict, Callable[[Any], bool]], int]:
    """The operand ``name`` is a segment (a length) or a unit vector (dimensionless)."""
    return lambda c, isv: 0 if isinstance(c.get(name), str) else 1


def _lincomb_coefficients(c: dict, isv: Callable[[Any], bool]) -> list[int]:
    # r − r₀ = Σ cⱼ eⱼ: cⱼ carries the point's length power less the operand's own
    rp = 0 if isv(c.get("point")) else 1
    return [rp - (0 if isinstance(b, str) else 1) for b in (c.get("basis") or [])]


FIELD_POWERS: dict[str, dict[str, _Power]] = {
    "distance": {"points": None, "length": 1},
    "angle": {"a": None, "b": None, "la": _seg("a"), "lb": _seg("b"), "angle": 0, "angle_deg": 0},
    "angle2d": {"point": None, "origin": None, "length": 1, "angle": 0, "angle_deg": 0},
    # ξ, η are in units of |r₂ − r₁| (the paper's ξ/d₁₂): dimensionless
    "local2d": {"point": None, "origin": None, "axis": None, "xi": 0, "eta": 0},
    "coordinate": {"point": None, "axis": None, "value": "row"},
    "position": {"point": None, "target": "row", "components": None},
    "dot": {"a": None, "b": None, "value": "row"},
    "cross2d": {"points": None, "value": "row"},
    "triple": {"a": None, "b": None, "c": None, "value": "row"},
    "collinear": {"a": None, "b": None, "rows": None},
    "unit": {"vector": None},
    "point_on_line": {"point": None, "origin": None, "direction": None},
    "point_on_plane": {"point": None, "origin": None, "normal": None},
    "point_on_circle": {"point": None, "centre": None, "axis": None, "radius": 1, "offset": 1},
    "joint_angle": {"point": None, "centre": None, "axis": None, "reference": None, "radius": 1,
                    "angle": 0, "angle_deg": 0},
    "joint_slide": {"point": None, "origin": None, "axis": None, "value": 1},
    "lincomb": {"point": None, "origin": None, "basis": None, "coefficients": _lincomb_coefficients},
    "linedet": {"lines": None, "value": "row", "max": "row", "min": "row"},
    # the reference has the power of what it anchors (a design variable's: known once every other
    # constraint has been read, so anchors are converted last)
    "anchor": {"design": None, "point": None, "reference": "anchor"},
}
#: tolerance unit per kind: degrees (0) or the length unit (1); other kinds: the row's power
_TOL_POWER = {"angle": 0, "angle2d": 0, "joint_angle": 0, "joint_slide": 1, "distance": 1, "position": "row",
              "coordinate": "row"}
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


def row_power(kind: str, c: dict, is_vector: Callable[[Any], bool]) -> int:
    """Length power of the rows of a ``kind`` constraint with fields ``c`` (what its ``build``
    sets as ``length_power``); ``is_vector(ref)``: the reference names a unit vector."""
    def segs(names: tuple[str, ...]) -> int:
        return sum(1 for n in names if n in c and not isinstance(c[n], str))

    if kind in ("coordinate", "position", "lincomb", "anchor"):
        return 0 if is_vector(c.get("point")) else 1
    if kind in ("dot", "angle", "collinear"):
        return segs(("a", "b"))
    if kind == "triple":
        return segs(("a", "b", "c"))
    if kind in ("cross2d", "distance"):
        return 2
    if kind == "point_on_line":
        return 1 + segs(("direction",))
    if kind == "point_on_plane":
        return 1 + segs(("normal",))
    if kind == "linedet":
        lines = c.get("lines") or []
        return 3 + sum(1 for ln in lines if isinstance(ln, list) and len(ln) == 2 and not is_vector(ln[1]))
    if kind == "local2d":
        return 1
    return 0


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
        table = FIELD_POWERS.get(kind, {}) if isinstance(kind, str) else {}
        rp = row_power(kind, c, self.is_vector) if isinstance(kind, str) else 0
        for f, p in table.items():
            if f not in c or p is None:
                continue
            if p == "anchor":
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
        tp = _TOL_POWER.get(kind, "row")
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
    for i, c in sorted(cons, key=lambda ic: ic[1].get("kind") == "anchor"):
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
