"""Suspension hardpoint files → natural-coordinate models (the user never writes a constraint).

A hardpoint file (TOML) names points in mm (or m) in ISO 8855 vehicle axes (x forward, y left,
z up) and an ``architecture``; :func:`load_hardpoints` reads and checks it, :func:`build_model`
turns it into a :class:`synth.model.Model` in metres (SI inside; mm only at this boundary).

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
    a line fixed in the upright through the lower ball joint and the strut clamp (point-on-line:
    ``collinear``; exported as a strut body on a ball at the top mount, sliding along the axis and
    welded to the upright: mjcf_export/strut.py). Steering axis = lower ball joint → top mount.
``multilink``
    Five rods from chassis to upright (four locating links + track rod).

File layout (see examples/suspensions/*.toml)::

    architecture = "double_wishbone"      # | "macpherson" | "multilink"
    units = "mm"                          # default; or "m"
    side = "left"                         # points are given for this side
    mirror = false                        # true: build the other side, mirrored through y = 0
    [hardpoints]  NAME = [x, y, z] ...    # the architecture's required names, see REQUIRED
    [spin_axis]   inboard = [..], outboard = [..]   (or centre = [..], direction = [..])
    [tyre]        radius = 313.6  or  size = "270/55 R13"
    [steering]    rack = "held"           # the track-rod inner point is chassis-fixed in bump
    [damper]      top = NAME, bottom = NAME          (optional; bottom on the upright or a rod)
    [vehicle]     wheelbase, cg_height, brake_front_fraction, drive_rear_fraction, axle (optional)
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import SpecError
from .model import Model
from .spec import model_from_dict
from .spec_io import read_toml

ARCHITECTURES = ("double_wishbone", "macpherson", "multilink")
UNITS = {"mm": 1e-3, "m": 1.0}
TOP_KEYS = {"architecture", "units", "side", "mirror", "name", "description", "source", "hardpoints",
            "spin_axis", "tyre", "steering", "damper", "vehicle"}

#: rods per architecture: (rod name, chassis point, upright point)
RODS: dict[str, list[tuple[str, str, str]]] = {
    "double_wishbone": [
        ("upper_wishbone_front_leg", "upper_wishbone_inboard_front", "upper_wishbone_outboard"),
        ("upper_wishbone_rear_leg", "upper_wishbone_inboard_rear", "upper_wishbone_outboard"),
        ("lower_wishbone_front_leg", "lower_wishbone_inboard_front", "lower_wishbone_outboard"),
        ("lower_wishbone_rear_leg", "lower_wishbone_inboard_rear", "lower_wishbone_outboard"),
        ("trackrod", "trackrod_inboard", "trackrod_outboard")],
    "macpherson": [
        ("lower_wishbone_front_leg", "lower_wishbone_inboard_front", "lower_wishbone_outboard"),
        ("lower_wishbone_rear_leg", "lower_wishbone_inboard_rear", "lower_wishbone_outboard"),
        ("trackrod", "trackrod_inboard", "trackrod_outboard")],
    "multilink": [
        ("upper_front_link", "upper_front_link_inboard", "upper_front_link_outboard"),
        ("upper_rear_link", "upper_rear_link_inboard", "upper_rear_link_outboard"),
        ("lower_front_link", "lower_front_link_inboard", "lower_front_link_outboard"),
        ("lower_rear_link", "lower_rear_link_inboard", "lower_rear_link_outboard"),
        ("trackrod", "trackrod_inboard", "trackrod_outboard")],
}
#: extra points: MacPherson strut (top mount chassis-fixed, clamp on the upright)
EXTRA = {"macpherson": ["strut_top", "strut_bottom"]}
#: steering axis (lower point, upper point) where it is a ball-joint line
STEER_AXIS = {"double_wishbone": ("lower_wishbone_outboard", "upper_wishbone_outboard"),
              "macpherson": ("lower_wishbone_outboard", "strut_top")}
RACK = "trackrod_inboard"
#: the point whose height is held while the rack moves (the steering screw axis): the lower link's
#: outboard joint (on a double wishbone its A-arm is then held, so the axis is the ball-joint line)
STEER_HELD = {"double_wishbone": "lower_wishbone_outboard", "macpherson": "lower_wishbone_outboard",
              "multilink": "lower_rear_link_outboard"}
CENTRE, AXIS_POINT = "wheel_centre", "axle_inboard"

_TYRE_SIZE = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*/\s*(\d+(?:\.\d+)?)\s*Z?R\s*(\d+(?:\.\d+)?)\s*$", re.I)


def required_points(architecture: str) -> list[str]:
    """Hardpoint names an architecture needs (besides the spin axis)."""
    names = []
    for _, c, u in RODS[architecture]:
        names += [n for n in (c, u) if n not in names]
    return names + EXTRA.get(architecture, [])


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

    def mirrored(self) -> Hardpoints:
        """The other side: every point mirrored through y = 0."""
        flip = np.array([1.0, -1.0, 1.0])
        return Hardpoints(self.architecture, "right" if self.side == "left" else "left",
                          {k: v * flip for k, v in self.points.items()}, self.tyre_radius, self.name,
                          self.damper, dict(self.vehicle), self.file)

    def moved(self, moves: dict[str, np.ndarray]) -> Hardpoints:
        """A copy with points displaced by ``moves`` (m). A MacPherson's strut clamp follows its axis
        (projected onto the moved line lower ball joint -> top mount), so the strut still assembles."""
        pts = {k: v + np.asarray(moves.get(k, 0.0), float) for k, v in self.points.items()}
        if self.architecture == "macpherson":
            a, t, b = pts["lower_wishbone_outboard"], pts["strut_top"], pts["strut_bottom"]
            pts["strut_bottom"] = a + (b - a) @ (t - a) / ((t - a) @ (t - a)) * (t - a)
        return Hardpoints(self.architecture, self.side, pts, self.tyre_radius, self.name, self.damper,
                          dict(self.vehicle), self.file)


def _vec3(v: Any, where: str, scale: float) -> np.ndarray:
    if (not isinstance(v, list) or len(v) != 3
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
        raise SpecError(where, f"expected [x, y, z] numbers, got {v!r}")
    a = np.array(v, float) * scale
    if not np.all(np.isfinite(a)):
        raise SpecError(where, f"not finite: {v!r}")
    return a


def _number(v: Any, where: str, positive: bool = True) -> float:
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise SpecError(where, f"expected a number, got {v!r}")
    if positive and v <= 0:
        raise SpecError(where, f"must be positive, got {v!r}")
    return float(v)


def hardpoints_from_dict(doc: dict[str, Any], file: str = "") -> Hardpoints:
    """Check a parsed hardpoint document and convert it to metres (raises SpecError)."""
    for k in doc:
        if k not in TOP_KEYS:
            raise SpecError(k, f"unknown key; allowed: {', '.join(sorted(TOP_KEYS))}")
    arch = doc.get("architecture")
    if arch is None:
        raise SpecError("architecture", f"missing; one of {', '.join(ARCHITECTURES)}")
    if arch not in ARCHITECTURES:
        raise SpecError("architecture", f"unknown architecture {arch!r}; known: {', '.join(ARCHITECTURES)}")
    units = doc.get("units", "mm")
    if units not in UNITS:
        raise SpecError("units", f"expected 'mm' or 'm', got {units!r}")
    s = UNITS[units]
    side = doc.get("side", "left")
    if side not in ("left", "right"):
        raise SpecError("side", f"expected 'left' or 'right', got {side!r}")
    hp = doc.get("hardpoints")
    if not isinstance(hp, dict):
        raise SpecError("hardpoints", "missing table of named points")
    pts = {str(k): _vec3(v, f"hardpoints.{k}", s) for k, v in hp.items()}
    for n in required_points(arch):
        if n not in pts:
            raise SpecError(f"hardpoints.{n}", f"missing (a {arch} needs {', '.join(required_points(arch))})")
    ax = doc.get("spin_axis")
    if not isinstance(ax, dict):
        raise SpecError("spin_axis", "missing: inboard = [..], outboard = [..] (or centre, direction)")
    if "outboard" in ax or "inboard" in ax:
        for k in ("inboard", "outboard"):
            if k not in ax:
                raise SpecError(f"spin_axis.{k}", "missing")
        inb, outb = _vec3(ax["inboard"], "spin_axis.inboard", s), _vec3(ax["outboard"], "spin_axis.outboard", s)
    elif "centre" in ax and "direction" in ax:
        outb = _vec3(ax["centre"], "spin_axis.centre", s)
        d = _vec3(ax["direction"], "spin_axis.direction", 1.0)
        if np.linalg.norm(d) == 0:
            raise SpecError("spin_axis.direction", "zero vector")
        inb = outb - 0.15 * d / np.linalg.norm(d)   # an inboard point 150 mm in, rigid on the upright
    else:
        raise SpecError("spin_axis", "expected inboard + outboard, or centre + direction")
    if np.linalg.norm(outb - inb) < 1e-6:
        raise SpecError("spin_axis", "inboard and outboard points coincide")
    if (outb[1] - inb[1]) * (1 if side == "left" else -1) <= 0:
        raise SpecError("spin_axis.outboard", f"must lie outboard of the inboard point on a {side} corner")
    pts[CENTRE], pts[AXIS_POINT] = outb, inb
    tyre = doc.get("tyre")
    if not isinstance(tyre, dict) or not ({"radius", "size"} & set(tyre)):
        raise SpecError("tyre", "missing: radius = <unloaded radius> or size = '270/55 R13'")
    if "radius" in tyre:
        radius = _number(tyre["radius"], "tyre.radius") * s
    else:
        try:
            radius = tyre_radius_from_size(str(tyre["size"])) * 1e-3
        except ValueError as e:
            raise SpecError("tyre.size", str(e)) from None
    steer = doc.get("steering", {"rack": "held"})
    if not isinstance(steer, dict) or steer.get("rack", "held") not in ("held", "swept"):
        raise SpecError("steering.rack", "expected 'held' or 'swept'")
    damper = None
    if "damper" in doc:
        dm = doc["damper"]
        if not isinstance(dm, dict) or set(dm) - {"top", "bottom"} or len(dm) != 2:
            raise SpecError("damper", "expected top = NAME, bottom = NAME (hardpoint names)")
        for k in ("top", "bottom"):
            if dm[k] not in pts:
                raise SpecError(f"damper.{k}", f"unknown hardpoint {dm[k]!r}")
        damper = (dm["top"], dm["bottom"])
    vehicle = {}
    for k, v in (doc.get("vehicle") or {}).items():
        if k == "axle":
            if v not in ("front", "rear"):
                raise SpecError("vehicle.axle", f"expected 'front' or 'rear', got {v!r}")
            vehicle[k] = v
        elif k in ("wheelbase", "cg_height"):
            vehicle[k] = _number(v, f"vehicle.{k}") * s
        elif k in ("brake_front_fraction", "drive_rear_fraction"):
            vehicle[k] = _number(v, f"vehicle.{k}", positive=False)
        else:
            raise SpecError(f"vehicle.{k}", "unknown key; allowed: axle, wheelbase, cg_height, "
                            "brake_front_fraction, drive_rear_fraction")
    if arch == "macpherson":
        a, t, b = pts["lower_wishbone_outboard"], pts["strut_top"], pts["strut_bottom"]
        off = np.linalg.norm(np.cross(b - a, t - a)) / np.linalg.norm(t - a)
        if off > 1e-4:
            raise SpecError("hardpoints.strut_top", f"the points do not assemble as a macpherson: strut_bottom is "
                            f"{off * 1000:.3g} mm off the strut axis lower_wishbone_outboard -> strut_top")
    h = Hardpoints(arch, side, pts, radius, str(doc.get("name", arch)), damper, vehicle, file)
    return h.mirrored() if doc.get("mirror", False) is True else h


def load_hardpoints(path: str | Path) -> Hardpoints:
    """Read and check a hardpoint TOML file (SpecError names the file and the field)."""
    path = Path(path)
    doc = read_toml(path)   # the one reader: regular file, capped, nesting and numbers bounded
    try:
        return hardpoints_from_dict(doc, str(path))
    except SpecError as e:
        raise e.in_file(str(path)) from None


# ---------------------------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------------------------
def _m(v: np.ndarray) -> list[float]:
    return [float(x) for x in v]


def model_dict(h: Hardpoints, rack_offset: float = 0.0, drive_point: str = CENTRE) -> dict[str, Any]:
    """The spec document of the natural-coordinate model (metres). ``rack_offset`` moves the rack
    pickup along vehicle y (m): a steer input; ``drive_point``: the point whose height drives it."""
    P = h.points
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
    for n in h.upright_points:
        pts[n] = {"initial": _m(P[n])}
    for k, e in (("kx", [1.0, 0, 0]), ("ky", [0, 1.0, 0]), ("kz", [0, 0, 1.0])):
        doc["vectors"][k] = {"initial": e}
        cons.append({"kind": "unit", "label": f"unit_{k}", "vector": k})
    for a, b in (("kx", "ky"), ("ky", "kz"), ("kz", "kx")):
        cons.append({"kind": "dot", "label": f"normal_{a}_{b}", "a": a, "b": b, "value": 0.0})
    for n in h.upright_points[1:]:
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
        # point-on-line: the top mount lies on the strut axis (lower ball joint -> clamp, in the upright)
        # two rows, not three: the components of the cross product off the strut's dominant axis are
        # independent while it stays dominant (a strut stays near vertical), so the pose equations
        # are square, as the motion strategy needs
        axis = np.abs(P["strut_bottom"] - P["lower_wishbone_outboard"])
        keep = [c for i, c in enumerate("xyz") if i != int(np.argmax(axis))]
        cons.append({"kind": "collinear", "label": "strut_axis",
                     "a": ["lower_wishbone_outboard", "strut_bottom"],
                     "b": ["lower_wishbone_outboard", "strut_top"], "rows": keep})
    doc["body"].append({"name": "upright", "points": h.upright_points, "vectors": ["kx", "ky", "kz"]})
    zd = float(P[drive_point][2])
    doc["drive"] = {"kind": "coordinate", "point": drive_point, "axis": "z", "range": [zd - 0.1, zd + 0.1]}
    doc["wheel"] = {"centre": CENTRE, "axis_point": AXIS_POINT, "side": h.side, "radius": h.tyre_radius}
    return doc


def build_model(h: Hardpoints, rack_offset: float = 0.0, drive_point: str = CENTRE) -> Model:
    """The natural-coordinate :class:`Model` of the hardpoints (metres)."""
    return model_from_dict(model_dict(h, rack_offset, drive_point))


def design_pose(model: Model) -> dict[str, list[float]]:
    """The design configuration (every entity at its hardpoint / initial value)."""
    p = model.compile()
    return p.coordinates(p.x0)["design"]


def to_toml(h: Hardpoints, header: str = "") -> str:
    """A hardpoint file (mm) of ``h``: the inverse of :func:`load_hardpoints` for the kinematic data."""
    def v(p: np.ndarray) -> str:
        return "[" + ", ".join(repr(round(float(x) * 1000, 9)) for x in p) + "]"

    lines = [f"# {ln}" for ln in header.splitlines()] + [
        f'architecture = "{h.architecture}"', 'units = "mm"', f'side = "{h.side}"', f'name = "{h.name}"', "",
        "[hardpoints]"]
    for n, p in h.points.items():
        if n not in (CENTRE, AXIS_POINT):
            lines.append(f"{n} = {v(p)}")
    lines += ["", "[spin_axis]", f"inboard = {v(h.points[AXIS_POINT])}", f"outboard = {v(h.points[CENTRE])}", "",
              "[tyre]", f"radius = {h.tyre_radius * 1000!r}", "", "[steering]", 'rack = "held"']
    if h.damper:
        lines += ["", "[damper]", f'top = "{h.damper[0]}"', f'bottom = "{h.damper[1]}"']
    if h.vehicle:
        lines += ["", "[vehicle]"] + [f"{k} = {(val * 1000 if k in ('wheelbase', 'cg_height') else val)!r}"
                                      if not isinstance(val, str) else f'{k} = "{val}"' for k, val in h.vehicle.items()]
    return "\n".join(lines) + "\n"
