"""The CSV form of a hardpoint table (docs/hardpoints.md, "CSV"): one row per named point, header
``name,x_mm,y_mm,z_mm`` (or ``_m``), the spin axis as the rows ``wheel_centre`` and
``axle_inboard``, and the few other facts as ``# key: value`` lines above the header (a key is a
lowercase word; any other ``#`` line is a comment). Read into the document of the TOML form, like
the YAML form (:mod:`.formats`); :func:`to_csv` writes the kinematic data back.
"""

from __future__ import annotations

import csv
import io
import re
from typing import Any

from ..core.errors import SpecError, one_line
from ..spec.checks import number
from .formats import _ends, _mm
from .schema import ARCHITECTURES, AXIS_POINT, CENTRE, point_ref, required_points, unknown_point

CSV_SUFFIXES = (".csv",)
_FACT = re.compile(r"^#\s*([a-z][a-z0-9_]*)\s*:\s*(.*?)\s*$")
_UNIT = re.compile(r"^(x|y|z)_([A-Za-z]+)$")
#: preamble key -> (the TOML form's section or "" for the top, its key, kind); a length's key ends
#: in the columns' unit (``tyre_radius_mm`` with ``x_mm``...), written here with ``{u}``
CSV_FACTS: dict[str, tuple[str, str, str]] = {
    "architecture": ("", "architecture", "text"), "side": ("", "side", "text"), "mirror": ("", "mirror", "bool"),
    "name": ("", "name", "text"), "description": ("", "description", "text"), "source": ("", "source", "text"),
    "tyre_radius_{u}": ("tyre", "radius", "number"), "tyre_size": ("tyre", "size", "text"),
    "rack": ("steering", "rack", "text"), "damper_top": ("damper", "top", "text"),
    "damper_bottom": ("damper", "bottom", "text"), "vehicle_axle": ("vehicle", "axle", "text"),
    "vehicle_wheelbase_{u}": ("vehicle", "wheelbase", "number"),
    "vehicle_cg_height_{u}": ("vehicle", "cg_height", "number"),
    "vehicle_brake_front_fraction": ("vehicle", "brake_front_fraction", "number"),
    "vehicle_drive_rear_fraction": ("vehicle", "drive_rear_fraction", "number"),
    "vehicle_brakes": ("vehicle", "brakes", "text"), "vehicle_drive": ("vehicle", "drive", "text")}


def _csv_number(s: str, where: str) -> float:
    try:
        x = float(s)
    except ValueError:
        raise SpecError(where, f"expected a number, got {s!r}") from None
    return number(x, where)


def _csv_header(line: str, lineno: int) -> str:
    """The unit of the header ``name,x_U,y_U,z_U`` (one unit of the TOML form's)."""
    where = f"line {lineno} (header)"
    cols = [c.strip() for c in next(_csv_rows(csv.reader([line]), lineno - 1), [])]
    if len(cols) != 4 or cols[0] != "name" or [(_UNIT.match(c) or [None, None])[1] for c in cols[1:]] != list("xyz"):
        raise SpecError(where, f"expected name,x_mm,y_mm,z_mm (or x_m, y_m, z_m), got {line.strip()!r}")
    units = {_UNIT.match(c).group(2) for c in cols[1:]}
    if len(units) != 1 or not units <= {"mm", "m"}:
        raise SpecError(where, f"unit {', '.join(sorted(units))}: every coordinate column in mm, or every one in m")
    return units.pop()


#: a mount's facts: ``# mount_NAME_kind: spring`` and ``_chassis``, ``_body``, ``_on`` (the TOML form's
#: ``[mounts.NAME]`` keys)
_MOUNT_FACT = re.compile(r"^mount_(\w+)_(kind|chassis|body|on)$")


def _csv_fact(key: str, value: str, unit: str, out: dict[str, Any], where: str) -> None:
    m = _MOUNT_FACT.match(key)
    if m:
        table = out.setdefault("mounts", {}).setdefault(m.group(1), {})
        if m.group(2) in table:
            raise SpecError(where, f"{key} given twice")
        table[m.group(2)] = value
        return
    facts = {k.format(u=unit): v for k, v in CSV_FACTS.items()}
    if key not in facts:
        if re.sub(r"_(mm|m)$", "_{u}", key) in CSV_FACTS:
            raise SpecError(where, f"{key}: the coordinate columns are in {unit}: {key.rsplit('_', 1)[0]}_{unit}")
        raise SpecError(where, f"unknown key {key!r}; allowed: {', '.join(sorted(facts))}")
    section, k, kind = facts[key]
    table = out.setdefault(section, {}) if section else out
    if k in table:
        raise SpecError(where, f"{key} given twice")
    if kind == "number":
        table[k] = _csv_number(value, f"{where}, {key}")
    elif kind == "bool":
        if value not in ("true", "false"):
            raise SpecError(f"{where}, {key}", f"expected true or false, got {value!r}")
        table[k] = value == "true"
    else:
        table[k] = value


def _csv_rows(reader, offset: int):
    """The rows of ``reader``; a csv.Error as a SpecError naming the line."""
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as e:
            raise SpecError(f"line {offset + reader.line_num}", f"not a CSV row: {e}") from None
        yield row


def doc_from_csv(src: str) -> dict[str, Any]:
    """The TOML form's document of a CSV table (every error names its line)."""
    lines = src.splitlines(keepends=True)
    facts: list[tuple[int, str, str]] = []
    n = 0
    while n < len(lines) and (not lines[n].strip() or lines[n].lstrip().startswith("#")):
        m = _FACT.match(lines[n].strip())
        if m:
            facts.append((n + 1, m.group(1), m.group(2)))
        n += 1
    if n == len(lines):
        raise SpecError("file", "no header line name,x_mm,y_mm,z_mm")
    unit = _csv_header(lines[n], n + 1)
    out: dict[str, Any] = {"units": unit}
    for lineno, key, value in facts:
        _csv_fact(key, value, unit, out, f"line {lineno}")
    pts: dict[str, list[float]] = {}
    first: dict[str, int] = {}
    # newline="": the csv module reads its own line ends (a lone CR inside a line is then a line end,
    # not csv.Error); anything it still cannot parse is one line naming where
    reader = csv.reader(io.StringIO("".join(lines[n + 1:]), newline=""))
    for row in _csv_rows(reader, n + 1):
        lineno = n + 1 + reader.line_num
        if not row or not "".join(row).strip():
            continue
        name = row[0]
        where = f"line {lineno}, {name}"
        point_ref(name, f"line {lineno}, name")
        if len(row) != 4:
            cols = ["name", f"x_{unit}", f"y_{unit}", f"z_{unit}"]
            if len(row) < 4:
                raise SpecError(f"{where}.{cols[len(row)]}", "missing")
            raise SpecError(where, f"{len(row)} fields, expected 4 ({','.join(cols)})")
        if name in first:
            raise SpecError(where, f"the point {name!r} is given twice (line {first[name]})")
        first[name] = lineno
        pts[name] = [_csv_number(s.strip(), f"{where}.{ax}_{unit}") for ax, s in zip("xyz", row[1:])]
    for name, what in ((CENTRE, "the spin axis' outboard point"), (AXIS_POINT, "a point inboard on the spin axis")):
        if name not in pts:
            raise SpecError(name, f"missing row: {what}")
    out["spin_axis"] = {"inboard": pts.pop(AXIS_POINT), "outboard": pts.pop(CENTRE)}
    out["hardpoints"] = pts
    _csv_names(out, first)
    return out


def _csv_names(out: dict[str, Any], first: dict[str, int]) -> None:
    """A point row whose name the architecture has not (nor a damper or mount end): unknown, named by its line,
    with the nearest valid name (an unknown architecture is reported by the table's check)."""
    arch = out.get("architecture")
    if arch not in ARCHITECTURES:
        return
    valid, dampers = required_points(arch), _ends(out)
    missing = [n for n in valid if n not in out["hardpoints"]]
    for name in out["hardpoints"]:
        if name not in valid and name not in dampers:
            raise unknown_point(name, arch, f"line {first[name]}, {name}", missing)


def to_csv(h: Any, header: str = "") -> str:
    """A CSV table (mm) of the :class:`Hardpoints` ``h``: the inverse of reading one."""
    buf = io.StringIO()
    for ln in header.split("\n") if header else []:
        buf.write(f"## {one_line(ln)}\n")   # "##": a comment even when it reads "key: value"
    facts = {"architecture": h.architecture, "side": h.side, "name": one_line(h.name),
             "tyre_radius_mm": repr(h.tyre_radius * 1000), "rack": "held"}
    if h.damper:
        facts |= {"damper_top": h.damper[0], "damper_bottom": h.damper[1]}
    for m in h.mounts:
        facts |= {f"mount_{m.name}_{k}": getattr(m, k) for k in ("kind", "chassis", "body", "on")}
    for k, v in h.vehicle.items():
        facts[f"vehicle_{k}_mm" if k in ("wheelbase", "cg_height") else f"vehicle_{k}"] = \
            v if isinstance(v, str) else repr(v * 1000 if k in ("wheelbase", "cg_height") else v)
    for k, v in facts.items():
        buf.write(f"# {k}: {v}\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["name", "x_mm", "y_mm", "z_mm"])
    for n, p in h.points.items():
        w.writerow([n, *(repr(x) for x in _mm(p))])
    return buf.getvalue()
