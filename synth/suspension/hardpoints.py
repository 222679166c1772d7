"""Suspension hardpoint files → natural-coordinate models (the user never writes a constraint).

A hardpoint file names points in mm (or m) in ISO 8855 vehicle axes (x forward, y left, z up) and
an ``architecture``; :func:`load_hardpoints` reads and checks it (TOML, or the YAML and CSV forms of
:mod:`synth.suspension.formats`, by its suffix), :func:`build_model` turns it into a
:class:`synth.core.model.Model` in metres (SI inside; mm only at this boundary), and
:func:`table_text` writes one back in any of the three forms.

Templates (every one: a knuckle carrying an orthonormal frame kx, ky, kz = vehicle axes at design,
every upright point ``r = wc + a kx + b ky + c kz`` with its design offsets held, a coordinate
drive on the wheel-centre height, the track-rod inner point held (rack held)):

``double_wishbone``
    Upper and lower A-arms, each a rigid triangle turning about its inboard axis; written as its
    two legs (two rods from the inboard front / rear pivots to the one outboard ball joint): with
    spherical ends they allow exactly the triangle's rotation about the inboard axis, so the
    kinematics are the triangle's. Plus the track rod: five rods.
``macpherson``
    Lower A-arm (two legs), track rod, and the strut: the chassis top mount lies on the strut axis,
    the line fixed in the upright through the clamp strut_bottom along strut_top - strut_bottom
    (point-on-line: ``collinear``; exported as a strut body on a ball at the top mount, sliding
    along the axis and welded to the upright: mjcf_export/strut.py). The axis may miss the lower
    ball joint (an offset strut): its second upright point is then derived, ``strut_axis_foot``
    (:attr:`Hardpoints.strut_axis`). Steering axis = lower ball joint → top mount, offset or not.
``multilink``
    Five rods from chassis to upright (four locating links + track rod).

The TOML layout (every key, unit, default and range of the three forms: docs/hardpoints.md; the schema:
:mod:`synth.suspension.schema`; examples: examples/suspensions/*.toml)::

    architecture = "double_wishbone"      # | "macpherson" | "multilink"
    units = "mm"                          # default; or "m"
    side = "left"                         # points are given for this side
    mirror = false                        # true: build the other side, mirrored through y = 0
    [hardpoints]  NAME = [x, y, z] ...    # the architecture's required names, see REQUIRED
    [spin_axis]   inboard = [..], outboard = [..]   (or centre = [..], direction = [..])
    [tyre]        radius = 313.6  or  size = "270/55 R13"
    [steering]    rack = "held"           # the track-rod inner point is chassis-fixed in bump
    [damper]      top = NAME, bottom = NAME          (optional; bottom on the upright or a rod)
    [mounts.NAME] kind, chassis = NAME, body = NAME, on = BODY   (optional: synth.suspension.mounts)
    [vehicle]     wheelbase, cg_height, brake_front_fraction, drive_rear_fraction, axle (optional)
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import SpecError, one_line
from ..core.model import Model, check_name
from ..spec.checks import as_table
from ..spec.files import read_regular_file, read_toml
from ..spec.load import model_from_dict
from .checks import check_geometry, design_pose, strut_foot  # noqa: F401 — design_pose: re-exported
from .formats import YAML_SUFFIXES, doc_from_yaml, parse_yaml, to_yaml
from .formats_csv import CSV_SUFFIXES, doc_from_csv, to_csv
from .mounts import check_mounts, mounts_from_tables
from .schema import (  # noqa: F401 — RODS, EXTRA, CENTRE, AXIS_POINT, required_points: re-exported (home: schema)
    ARCHITECTURES,
    AXIS_POINT,
    CENTRE,
    EXTRA,
    MAX_RADIUS_M,
    MAX_VEHICLE_M,
    RODS,
    STRUT_FOOT,
    UNITS,
    check_sections,
    required_points,
    unknown_point,
    vec3,
)

#: steering axis (lower point, upper point) where it is a ball-joint line
STEER_AXIS = {"double_wishbone": ("lower_wishbone_outboard", "upper_wishbone_outboard"),
              "macpherson": ("lower_wishbone_outboard", "strut_top")}
RACK = "trackrod_inboard"
#: the point whose height is held while the rack moves (the steering screw axis): the lower link's
#: outboard joint (on a double wishbone its A-arm is then held, so the axis is the ball-joint line)
STEER_HELD = {"double_wishbone": "lower_wishbone_outboard", "macpherson": "lower_wishbone_outboard",
              "multilink": "lower_rear_link_outboard"}
#: a strut axis passing this close (m) to the lower ball joint goes through it: the ball joint is then
#: the axis' second upright point (the model of a coincident strut, bit for bit); farther, the
#: derived point STRUT_FOOT is (an offset strut)
STRUT_COINCIDENT_M = 1e-9

_TYRE_SIZE = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*/\s*(\d+(?:\.\d+)?)\s*Z?R\s*(\d+(?:\.\d+)?)\s*$", re.I)


def tyre_radius_from_size(size: str) -> float:
    """Unloaded radius (mm) of an ISO metric size ``W/A R D``: D·25.4/2 + W·A/100."""
    m = _TYRE_SIZE.match(size)
    if not m:
        raise ValueError(f"tyre size {size!r}: expected e.g. '270/55 R13'")
    w, a, d = (float(g) for g in m.groups())
    return d * 25.4 / 2 + w * a / 100


@dataclass
class Hardpoints:
    """A checked hardpoint file, in metres, for the side it will be built on."""

    architecture: str
    side: str
    points: dict[str, np.ndarray]           # name -> (3,) m (incl. wheel_centre, axle_inboard)
    tyre_radius: float                      # m
    name: str = "suspension"
    damper: tuple[str, str] | None = None   # (top point, bottom point)
    vehicle: dict[str, float] = field(default_factory=dict)   # lengths in m, fractions
    file: str = ""
    warnings: list[str] = field(default_factory=list)   # WARNING lines of synth.suspension.checks
    mounts: tuple = ()                      # synth.suspension.mounts.Mount, the [mounts.*] tables

    @property
    def rods(self) -> list[tuple[str, str, str]]:
        return RODS[self.architecture]

    @property
    def chassis_points(self) -> list[str]:
        pts = [c for _, c, _ in self.rods]
        return pts + (["strut_top"] if self.architecture == "macpherson" else [])

    @property
    def upright_points(self) -> list[str]:
        out = [CENTRE, AXIS_POINT]
        for _, _, u in self.rods:
            if u not in out:
                out.append(u)
        if self.architecture == "macpherson":
            out.append("strut_bottom")
        return out

    @property
    def strut_axis(self) -> tuple[str, dict[str, np.ndarray]]:
        """A MacPherson's strut axis (the line through strut_bottom along strut_top - strut_bottom,
        fixed in the upright): ``(its upright point besides strut_bottom, {derived point: position})``.
        The point is the axis' foot of the perpendicular from the lower ball joint; when that is the
        ball joint itself (a coincident strut, today's tables) the ball joint, and nothing is derived."""
        foot, off = strut_foot(self.points)
        if off < STRUT_COINCIDENT_M:
            return "lower_wishbone_outboard", {}
        return STRUT_FOOT, {STRUT_FOOT: foot}

    def mirrored(self) -> Hardpoints:
        """The other side: every point mirrored through y = 0."""
        flip = np.array([1.0, -1.0, 1.0])
        return Hardpoints(self.architecture, "right" if self.side == "left" else "left",
                          {k: v * flip for k, v in self.points.items()}, self.tyre_radius, self.name,
                          self.damper, dict(self.vehicle), self.file, mounts=self.mounts)

    def moved(self, moves: dict[str, np.ndarray]) -> Hardpoints:
        """A copy with points displaced by ``moves`` (m). A coincident MacPherson strut stays
        coincident: its clamp follows its axis (projected onto the moved line lower ball joint -> top
        mount); an offset strut's points move as given (its axis is strut_bottom -> strut_top)."""
        pts = {k: v + np.asarray(moves.get(k, 0.0), float) for k, v in self.points.items()}
        if self.architecture == "macpherson" and not self.strut_axis[1]:
            a, t, b = pts["lower_wishbone_outboard"], pts["strut_top"], pts["strut_bottom"]
            pts["strut_bottom"] = a + (b - a) @ (t - a) / ((t - a) @ (t - a)) * (t - a)
        return Hardpoints(self.architecture, self.side, pts, self.tyre_radius, self.name, self.damper,
                          dict(self.vehicle), self.file, mounts=self.mounts)


def _points(hp: Any, arch: str, damper: dict[str, str], scale: float,
            mounts: dict[str, dict[str, str]] | None = None) -> dict[str, np.ndarray]:
    """The [hardpoints] table in metres: every required name of the architecture, plus the damper
    and mount ends; any other name is refused (a misspelt point would otherwise be ignored)."""
    ends = {n for t in (mounts or {}).values() for n in (t["chassis"], t["body"])}
    need = required_points(arch)
    pts = {}
    for k, v in as_table(hp, "hardpoints").items():
        check_name(k, f"hardpoints.{k}", "hardpoint name")
        if k in (CENTRE, AXIS_POINT):
            raise SpecError(f"hardpoints.{k}", "is given by [spin_axis] (outboard / centre, inboard)")
        pts[k] = np.array(vec3(v, f"hardpoints.{k}")) * scale
    refs = [(f"damper.{k}", n) for k, n in damper.items()]
    refs += [(f"mounts.{name}.{k}", t[k]) for name, t in (mounts or {}).items() for k in ("chassis", "body")]
    for where, n in refs:     # a reference first: its misspelling would also make its point look unknown
        if n not in pts:
            import difflib

            near = difflib.get_close_matches(n, list(pts), n=1)
            raise SpecError(where, f"unknown hardpoint {n!r} (" + (f"did you mean {near[0]!r}?" if near else
                                                                    "name it in [hardpoints]") + ")")
    missing = [n for n in need if n not in pts]
    for k in pts:
        if k == STRUT_FOOT and arch == "macpherson":
            raise SpecError(f"hardpoints.{k}", "is derived (the strut axis' point nearest the lower ball joint), "
                            "not given")
        if k not in need and k not in damper.values() and k not in ends:
            raise unknown_point(k, arch, f"hardpoints.{k}", missing)
    if missing:
        raise SpecError(f"hardpoints.{missing[0]}", f"missing (a {arch} needs {', '.join(need)})")
    return pts


def _spin_axis(ax: dict[str, list[float]], side: str, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(inboard, outboard = wheel centre), metres."""
    if "outboard" in ax or "inboard" in ax:
        for k in ("inboard", "outboard"):
            if k not in ax:
                raise SpecError(f"spin_axis.{k}", "missing")
        inb, outb = np.array(ax["inboard"]) * scale, np.array(ax["outboard"]) * scale
    elif "centre" in ax and "direction" in ax:
        outb, d = np.array(ax["centre"]) * scale, np.array(ax["direction"])
        if np.linalg.norm(d) == 0:
            raise SpecError("spin_axis.direction", "zero vector")
        inb = outb - 0.15 * d / np.linalg.norm(d)   # an inboard point 150 mm in, rigid on the upright
    else:
        raise SpecError("spin_axis", "expected inboard + outboard, or centre + direction")
    if np.linalg.norm(outb - inb) < 1e-6:
        raise SpecError("spin_axis", "inboard and outboard points coincide")
    if (outb[1] - inb[1]) * (1 if side == "left" else -1) <= 0:
        raise SpecError("spin_axis.outboard", f"must lie outboard of the inboard point on a {side} corner")
    return inb, outb


def _tyre_radius(tyre: dict[str, Any], scale: float) -> float:
    if "radius" in tyre:
        r = tyre["radius"] * scale
        if r > MAX_RADIUS_M:
            raise SpecError("tyre.radius", f"{tyre['radius']:g} is {r:g} m: more than {MAX_RADIUS_M:g} m")
        return r
    if "size" in tyre:
        try:
            return tyre_radius_from_size(tyre["size"]) * 1e-3
        except ValueError as e:
            raise SpecError("tyre.size", str(e)) from None
    raise SpecError("tyre", "missing: radius = <unloaded radius> or size = '270/55 R13'")


def hardpoints_from_dict(doc: dict[str, Any], file: str = "") -> Hardpoints:
    """Check a parsed hardpoint document (:mod:`synth.suspension.schema`) and convert it to metres
    (raises SpecError)."""
    sec = check_sections(doc)
    top = sec[""]
    if "architecture" not in top:
        raise SpecError("architecture", f"missing; one of {', '.join(ARCHITECTURES)}")
    arch, side, s = top["architecture"], top.get("side", "left"), UNITS[top.get("units", "mm")]
    if "hardpoints" not in top:
        raise SpecError("hardpoints", "missing table of named points")
    if "spin_axis" not in top:
        raise SpecError("spin_axis", "missing: inboard = [..], outboard = [..] (or centre, direction)")
    if "tyre" not in top:
        raise SpecError("tyre", "missing: radius = <unloaded radius> or size = '270/55 R13'")
    pts = _points(top["hardpoints"], arch, sec["damper"], s, sec["mounts"])
    pts[AXIS_POINT], pts[CENTRE] = _spin_axis(sec["spin_axis"], side, s)
    radius = _tyre_radius(sec["tyre"], s)
    damper = (sec["damper"]["top"], sec["damper"]["bottom"]) if sec["damper"] else None
    vehicle: dict[str, Any] = {}
    for k, v in sec["vehicle"].items():
        vehicle[k] = v * s if k in ("wheelbase", "cg_height") else v
        if k in ("wheelbase", "cg_height") and vehicle[k] > MAX_VEHICLE_M:
            raise SpecError(f"vehicle.{k}", f"{v:g} is {vehicle[k]:g} m: more than {MAX_VEHICLE_M:g} m")
    h = Hardpoints(arch, side, pts, radius, top.get("name", arch), damper, vehicle, file,
                   mounts=mounts_from_tables(sec["mounts"]))
    check_mounts(arch, h.rods, pts, h.upright_points, h.mounts)
    units = f'units = "{top["units"]}"' if "units" in top else 'units "mm" (the default)'
    warnings = check_geometry(h, units)
    h = h.mirrored() if top.get("mirror", False) else h
    h.warnings = warnings
    return h


def load_hardpoints(path: str | Path) -> Hardpoints:
    """Read and check a hardpoint table, TOML, YAML (``.yaml``/``.yml``) or CSV (``.csv``) by its
    suffix (:mod:`synth.suspension.formats`); SpecError names the file and the field."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in YAML_SUFFIXES + CSV_SUFFIXES:
        doc = read_toml(path)   # the one reader: regular file, capped, nesting and numbers bounded
    try:
        if suffix in YAML_SUFFIXES:
            doc = doc_from_yaml(parse_yaml(read_regular_file(path)))
        elif suffix in CSV_SUFFIXES:
            raw = read_regular_file(path)
            try:
                doc = doc_from_csv(raw.decode("utf-8-sig"))   # a spreadsheet's byte-order mark dropped
            except UnicodeDecodeError as e:
                raise SpecError("file", f"is not UTF-8 (byte {e.start})") from None
        return hardpoints_from_dict(doc, str(path))
    except SpecError as e:
        raise e.in_file(str(path)) from None


def table_text(h: Hardpoints, suffix: str, header: str = "") -> str:
    """``h`` as a table in the form of ``suffix`` (``.toml``, ``.yaml``/``.yml``, ``.csv``): what
    ``natsynth tune`` writes back, in its input's form."""
    suffix = suffix.lower()
    if suffix in YAML_SUFFIXES:
        return to_yaml(h, header)
    return to_csv(h, header) if suffix in CSV_SUFFIXES else to_toml(h, header)


# ---------------------------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------------------------
def _m(v: np.ndarray) -> list[float]:
    return [float(x) for x in v]


def model_dict(h: Hardpoints, rack_offset: float = 0.0, drive_point: str = CENTRE) -> dict[str, Any]:
    """The spec document of the natural-coordinate model (metres). ``rack_offset`` moves the rack
    pickup along vehicle y (m): a steer input; ``drive_point``: the point whose height drives it."""
    axis_point, derived = h.strut_axis if h.architecture == "macpherson" else ("", {})
    P = {**h.points, **derived}
    upright = h.upright_points + list(derived)
    wc = P[CENTRE]
    doc: dict[str, Any] = {
        "mechanism": {"name": re.sub(r"[^A-Za-z0-9_]", "_", h.name) or "suspension", "dim": 3,
                      "precision_points": ["design"], "units": "m",
                      "description": f"{h.architecture} {h.side} corner from hardpoints"},
        "points": {}, "vectors": {}, "design": {}, "constraint": [], "body": []}
    pts, cons, des = doc["points"], doc["constraint"], doc["design"]
    for n in h.chassis_points:
        p = P[n] + (np.array([0.0, rack_offset, 0.0]) if n == RACK else 0.0)
        pts[n] = {"fixed": _m(p)}
    for n in upright:
        pts[n] = {"initial": _m(P[n])}
    for k, e in (("kx", [1.0, 0, 0]), ("ky", [0, 1.0, 0]), ("kz", [0, 0, 1.0])):
        doc["vectors"][k] = {"initial": e}
        cons.append({"kind": "unit", "label": f"unit_{k}", "vector": k})
    for a, b in (("kx", "ky"), ("ky", "kz"), ("kz", "kx")):
        cons.append({"kind": "dot", "label": f"normal_{a}_{b}", "a": a, "b": b, "value": 0.0})
    for n in upright[1:]:
        local = P[n] - wc
        for i, ax in enumerate("xyz"):
            des[f"{n}_{ax}"] = {"value": float(local[i]), "fixed": True}
        cons.append({"kind": "lincomb", "label": f"upright_{n}", "point": n, "origin": CENTRE,
                     "basis": ["kx", "ky", "kz"], "coefficients": [f"{n}_{ax}" for ax in "xyz"]})
    for rod, c, u in h.rods:
        L = float(np.linalg.norm(P[u] - P[c]))
        des[f"L_{rod}"] = {"value": L, "fixed": True}
        cons.append({"kind": "distance", "label": rod, "points": [c, u], "length": f"L_{rod}"})
        doc["body"].append({"name": rod, "points": [c, u]})
    if h.architecture == "macpherson":
        # point-on-line: the top mount lies on the strut axis (a line of the upright through its point
        # axis_point and the clamp; Hardpoints.strut_axis). Two rows, not three: the components of the
        # cross product off the strut's dominant axis are independent while it stays dominant (a strut
        # stays near vertical), so the pose equations are square, as the motion strategy needs
        axis = np.abs(P["strut_bottom"] - P[axis_point])
        keep = [c for i, c in enumerate("xyz") if i != int(np.argmax(axis))]
        cons.append({"kind": "collinear", "label": "strut_axis", "a": [axis_point, "strut_bottom"],
                     "b": [axis_point, "strut_top"], "rows": keep})
    doc["body"].append({"name": "upright", "points": upright, "vectors": ["kx", "ky", "kz"]})
    zd = float(P[drive_point][2])
    doc["drive"] = {"kind": "coordinate", "point": drive_point, "axis": "z", "range": [zd - 0.1, zd + 0.1]}
    doc["wheel"] = {"centre": CENTRE, "axis_point": AXIS_POINT, "side": h.side, "radius": h.tyre_radius}
    return doc


def build_model(h: Hardpoints, rack_offset: float = 0.0, drive_point: str = CENTRE) -> Model:
    """The natural-coordinate :class:`Model` of the hardpoints (metres)."""
    return model_from_dict(model_dict(h, rack_offset, drive_point))


def to_toml(h: Hardpoints, header: str = "") -> str:
    """A hardpoint file (mm) of ``h``: the inverse of :func:`load_hardpoints` for the kinematic data.

    Written by tomli_w, which quotes and escapes every key and string (a name holding ``"``, a
    newline and ``mirror = true`` stays one name; tests/test_hostile_inputs.py round-trips a corpus
    of such names); ``header`` becomes comment lines, each made one line by :func:`one_line`.
    """
    import tomli_w  # ~4 ms (python -X importtime), only for the command that writes hardpoints

    def mm(p: np.ndarray) -> list[float]:
        return [round(float(x) * 1000, 9) for x in p]

    doc: dict[str, Any] = {
        "architecture": h.architecture, "units": "mm", "side": h.side, "name": h.name,
        "hardpoints": {n: mm(p) for n, p in h.points.items() if n not in (CENTRE, AXIS_POINT)},
        "spin_axis": {"inboard": mm(h.points[AXIS_POINT]), "outboard": mm(h.points[CENTRE])},
        "tyre": {"radius": h.tyre_radius * 1000}, "steering": {"rack": "held"}}
    if h.damper:
        doc["damper"] = {"top": h.damper[0], "bottom": h.damper[1]}
    if h.mounts:
        doc["mounts"] = {m.name: {"kind": m.kind, "chassis": m.chassis, "body": m.body, "on": m.on} for m in h.mounts}
    if h.vehicle:
        doc["vehicle"] = {k: val * 1000 if k in ("wheelbase", "cg_height") else val for k, val in h.vehicle.items()}
    comments = "".join(f"# {one_line(ln)}\n" for ln in header.split("\n")) if header else ""
    return comments + tomli_w.dumps(doc)
