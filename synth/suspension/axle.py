"""An axle: the left and right corners of one hardpoint table (mirrored, or a second table) in one
natural-coordinate model, with a coil spring on each corner and an anti-roll bar.

File layout: a hardpoint table (docs/hardpoints.md) plus an ``[axle]`` table (keys: the same page)::

    [axle]           right = "other.toml"   (optional: the right corner's own table; else mirrored)
    [axle.spring]    chassis = [x, y, z], link = "lower_wishbone_front_leg", link_point = [x, y, z],
                     rate = 35.0                                    # N/mm, per corner
    [axle.anti_roll_bar]  pivot = [x, y, z], arm_end = [x, y, z], link = NAME, link_point = [x, y, z],
                     stiffness = 10.0                               # Nm/deg of bar twist
    [axle.steering]  rack_mm_per_rev = 50.0                         # optional: the steering ratio

Points are the left corner's (mm or m as the table's ``units``); the right one is their mirror.
A spring's or a drop link's arm end lies on a link's centreline (``link_point`` within 0.01 mm of
the line; its design fraction along the link is kept, as a damper on a link). The bar turns about
the lateral axis through ``pivot`` and its mirror image; each bar arm (``pivot`` -> ``arm_end``)
swings in the plane normal to it, and a drop link of fixed length joins ``arm_end`` to the
link point. The bar's twist is the left arm's angle minus the right one's (zero in heave).

The model (metres): every name of a corner prefixed ``left_`` / ``right_``; the drive is the left
wheel-centre height, the right one is held by a ``coordinate`` constraint whose value is the design
variable ``right_wheel_centre_z`` and each rack point's y the variable ``{side}_rack_y``: a sweep
sets those three per station (:func:`axle_stations`), which is how heave, roll and steer are one model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import SpecError
from ..spec.checks import as_table
from ..spec.files import read_toml
from .hardpoints import CENTRE, RACK, Hardpoints, hardpoints_from_dict, load_hardpoints, model_dict
from .schema import check_table, num, text, vec3

SIDES = ("left", "right")
FLIP = np.array([1.0, -1.0, 1.0])
#: how far a link point may lie off its link's centreline, m
ON_LINK_TOL = 1e-5


def _link_point(v: Any, where: str) -> list[float]:
    return vec3(v, where)


AXLE = {"right": text(1000), "spring": as_table, "anti_roll_bar": as_table, "steering": as_table}
SPRING = {"chassis": vec3, "link": text(200), "link_point": _link_point, "rate": num(0.0, 1e9, lo_open=True)}
ARB = {"pivot": vec3, "arm_end": vec3, "link": text(200), "link_point": _link_point,
       "stiffness": num(0.0, 1e12)}
STEERING = {"rack_mm_per_rev": num(0.0, 1e6, lo_open=True)}


@dataclass
class OnLink:
    """A point on a link's centreline: ``a + t (b - a)`` (a: chassis end, b: outboard end)."""

    link: str
    a: str
    b: str
    t: float


@dataclass
class Axle:
    """A checked axle, metres and SI: spring rate N/m, bar stiffness Nm/rad."""

    left: Hardpoints
    right: Hardpoints
    spring_chassis: np.ndarray       # left corner's spring top (chassis)
    spring_on: OnLink
    spring_rate: float
    arb_pivot: np.ndarray            # left bar bushing, on the bar axis
    arb_arm_end: np.ndarray          # left bar arm end (drop link top)
    arb_on: OnLink
    arb_stiffness: float
    rack_per_rev: float | None = None   # m of rack per steering-wheel turn
    file: str = ""

    def corner(self, side: str) -> Hardpoints:
        return self.left if side == "left" else self.right

    def side_point(self, p: np.ndarray, side: str) -> np.ndarray:
        return p if side == "left" else p * FLIP

    @property
    def track(self) -> float:
        """Wheel-centre track, m."""
        return float(self.left.points[CENTRE][1] - self.right.points[CENTRE][1])


def _on_link(h: Hardpoints, link: str, p: np.ndarray, where: str) -> OnLink:
    # a wishbone's leg: the arm it belongs to is one rigid body in the export (a hinge about its
    # inboard axis); the track rod is refused (it hangs from the rack, which a steer sweep moves)
    rods = {r: (c, u) for r, c, u in h.rods if r.endswith("_leg")}
    if link not in rods:
        raise SpecError(f"{where}.link", f"{link!r} is not a wishbone leg of a {h.architecture} (one of "
                        f"{', '.join(rods)})")
    a, b = rods[link]
    pa, pb = h.points[a], h.points[b]
    t = float((p - pa) @ (pb - pa) / ((pb - pa) @ (pb - pa)))
    off = float(np.linalg.norm(pa + t * (pb - pa) - p))
    if off > ON_LINK_TOL:
        raise SpecError(f"{where}.link_point", f"is {off * 1000:.3g} mm off the centreline of {link} (at most "
                        f"{ON_LINK_TOL * 1000:g} mm)")
    return OnLink(link, a, b, t)


def axle_from_dict(doc: dict[str, Any], file: str = "", base: Path | None = None) -> Axle:
    """Check a parsed axle document (raises SpecError naming the field)."""
    doc = dict(doc)
    if "axle" not in doc:
        raise SpecError("axle", "missing: [axle.spring] and [axle.anti_roll_bar] (docs/hardpoints.md)")
    ax = check_table(doc.pop("axle"), AXLE, "axle")
    left = hardpoints_from_dict(doc, file)
    if left.side != "left":
        raise SpecError("side", "an axle table gives the left corner (side = \"left\", mirror = false)")
    if left.architecture != "double_wishbone":
        raise SpecError("architecture", f"an axle is built for a double_wishbone, got {left.architecture!r}")
    scale = 1e-3 if doc.get("units", "mm") == "mm" else 1.0
    if "right" in ax:
        right = load_hardpoints((base or Path(".")) / ax["right"])
        if right.side != "right" or right.architecture != left.architecture:
            raise SpecError("axle.right", f"{ax['right']}: must be a right {left.architecture} corner")
    else:
        right = left.mirrored()
    for key in ("spring", "anti_roll_bar"):
        if key not in ax:
            raise SpecError(f"axle.{key}", "missing table")
    sp = check_table(ax["spring"], SPRING, "axle.spring")
    rb = check_table(ax["anti_roll_bar"], ARB, "axle.anti_roll_bar")
    st = check_table(ax.get("steering", {}), STEERING, "axle.steering")
    for tab, schema, where in ((sp, SPRING, "axle.spring"), (rb, ARB, "axle.anti_roll_bar")):
        for k in schema:
            if k not in tab:
                raise SpecError(f"{where}.{k}", "missing")
    spring_on = _on_link(left, sp["link"], np.array(sp["link_point"]) * scale, "axle.spring")
    arb_on = _on_link(left, rb["link"], np.array(rb["link_point"]) * scale, "axle.anti_roll_bar")
    pivot, arm = np.array(rb["pivot"]) * scale, np.array(rb["arm_end"]) * scale
    if pivot[1] <= 0:
        raise SpecError("axle.anti_roll_bar.pivot", "must lie left of the centreline (y > 0)")
    if abs(arm[1] - pivot[1]) > ON_LINK_TOL:
        raise SpecError("axle.anti_roll_bar.arm_end", f"is {abs(arm[1] - pivot[1]) * 1000:.3g} mm off the plane "
                        "normal to the bar axis through pivot (y must equal pivot's)")
    if math.hypot(arm[0] - pivot[0], arm[2] - pivot[2]) < 1e-3:
        raise SpecError("axle.anti_roll_bar.arm_end", "the bar arm is shorter than 1 mm about the bar axis")
    return Axle(left, right, np.array(sp["chassis"]) * scale, spring_on, sp["rate"] * 1e3, pivot, arm, arb_on,
                rb["stiffness"] * 180 / math.pi,
                st["rack_mm_per_rev"] * 1e-3 if "rack_mm_per_rev" in st else None, file)


def load_axle(path: str | Path) -> Axle:
    """Read and check an axle table (SpecError names the file and the field)."""
    path = Path(path)
    doc = read_toml(path)
    try:
        return axle_from_dict(doc, str(path), path.parent)
    except SpecError as e:
        raise e.in_file(str(path)) from None


# ---------------------------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------------------------
_NAME_FIELDS = ("point", "points", "a", "b", "vector", "origin", "basis", "normal", "direction", "length",
                "coefficients", "value")


def _prefixed(doc: dict[str, Any], pre: str) -> dict[str, Any]:
    """A corner's spec document with every entity, design variable and label prefixed."""
    names = set(doc["points"]) | set(doc["vectors"]) | set(doc["design"])

    def ren(v: Any) -> Any:
        if isinstance(v, str):
            return pre + v if v in names else v
        if isinstance(v, list):
            return [ren(x) for x in v]
        return v

    out = {"points": {pre + k: v for k, v in doc["points"].items()},
           "vectors": {pre + k: v for k, v in doc["vectors"].items()},
           "design": {pre + k: v for k, v in doc["design"].items()},
           "constraint": [], "body": []}
    for c in doc["constraint"]:
        out["constraint"].append({k: (pre + v if k == "label" else ren(v) if k in _NAME_FIELDS else v)
                                  for k, v in c.items()})
    for b in doc["body"]:
        out["body"].append({k: (pre + v if k == "name" else ren(v)) for k, v in b.items()})
    return out


def _m(v: np.ndarray) -> list[float]:
    return [float(x) for x in v]


def _add_side(ax: Axle, side: str, doc: dict[str, Any]) -> None:
    """One corner (prefixed), its rack point on a design variable, its bar arm and drop link."""
    h, pre = ax.corner(side), f"{side}_"
    d = _prefixed(model_dict(h), pre)
    rack = d["points"][pre + RACK]["fixed"]
    doc["design"][f"{side}_rack_y"] = {"value": rack[1], "fixed": True}
    d["points"][pre + RACK] = {"fixed": [rack[0], f"{side}_rack_y", rack[2]]}
    for k in ("points", "vectors", "design"):
        doc[k].update(d[k])
    doc["constraint"] += d["constraint"]
    on, P = ax.arb_on, h.points
    drop, arm, piv = f"{side}_arb_link_point", f"{side}_arb_arm_end", f"{side}_arb_pivot"
    pv, ae = ax.side_point(ax.arb_pivot, side), ax.side_point(ax.arb_arm_end, side)
    dp = P[on.a] + on.t * (P[on.b] - P[on.a])
    for s_ in SIDES:            # both bar ends: the bar axis is their line
        doc["points"].setdefault(f"{s_}_arb_pivot", {"fixed": _m(ax.side_point(ax.arb_pivot, s_))})
    doc["points"][drop] = {"initial": _m(dp)}
    doc["points"][arm] = {"initial": _m(ae)}
    doc["design"][f"{side}_arb_t"] = {"value": on.t, "fixed": True}
    doc["design"][f"{side}_arb_arm_length"] = {"value": float(np.linalg.norm(ae - pv)), "fixed": True}
    doc["design"][f"{side}_arb_drop_length"] = {"value": float(np.linalg.norm(ae - dp)), "fixed": True}
    doc["constraint"] += [
        {"kind": "lincomb", "label": f"{side}_arb_on_link", "point": drop, "origin": pre + on.a,
         "basis": [[pre + on.a, pre + on.b]], "coefficients": [f"{side}_arb_t"]},
        {"kind": "distance", "label": f"{side}_arb_arm", "points": [piv, arm], "length": f"{side}_arb_arm_length"},
        {"kind": "point_on_plane", "label": f"{side}_arb_arm_plane", "point": arm, "origin": piv,
         "normal": ["right_arb_pivot", "left_arb_pivot"]},
        {"kind": "distance", "label": f"{side}_arb_drop_link", "points": [arm, drop],
         "length": f"{side}_arb_drop_length"}]
    # export bodies: a wishbone carrying the drop link is one rigid A-arm (a hinge about its
    # inboard axis), not its two legs; the bar arm hangs on a hinge about the bar axis
    arm_of = on.link.rsplit("_", 2)[0] if on.link.endswith(("_front_leg", "_rear_leg")) else None
    legs = [f"{arm_of}_front_leg", f"{arm_of}_rear_leg"] if arm_of else [on.link]
    merged: list[str] = []
    for b in d["body"]:
        if b["name"] in {pre + n for n in legs}:
            merged += [p for p in b["points"] if p not in merged]
        else:
            doc["body"].append(b)
    doc["body"] += [{"name": pre + (arm_of or on.link), "points": merged + [drop]},
                    {"name": f"{side}_arb_arm", "points": ["left_arb_pivot", "right_arb_pivot", arm]},
                    {"name": f"{side}_arb_drop_link", "points": [arm, drop]}]


def _empty(name: str, what: str) -> dict[str, Any]:
    return {"mechanism": {"name": name, "dim": 3, "precision_points": ["design"], "units": "m",
                          "description": what}, "points": {}, "vectors": {}, "design": {}, "constraint": [], "body": []}


def axle_model_dict(ax: Axle) -> dict[str, Any]:
    """The spec document of the axle (see the module docstring)."""
    doc = _empty("axle", "double_wishbone axle from hardpoints: two corners, anti-roll bar")
    for side in SIDES:
        _add_side(ax, side, doc)
    zr = float(ax.right.points[CENTRE][2])
    doc["design"]["right_wheel_centre_z"] = {"value": zr, "fixed": True}
    doc["constraint"].append({"kind": "coordinate", "label": "right_wheel_height", "point": "right_" + CENTRE,
                              "axis": "z", "value": "right_wheel_centre_z"})
    zl = float(ax.left.points[CENTRE][2])
    doc["drive"] = {"kind": "coordinate", "point": "left_" + CENTRE, "axis": "z", "range": [zl - 0.1, zl + 0.1]}
    return doc


def side_model_dict(ax: Axle, side: str, travel: float = 0.1) -> dict[str, Any]:
    """One side of the axle (corner, bar arm, drop link) driven by its wheel-centre height over
    ± ``travel`` (m): what the two-wheel MJCF is assembled from (natsynth.axle_mujoco)."""
    doc = _empty(f"axle_{side}", f"double_wishbone axle, {side} side: corner, anti-roll bar arm, drop link")
    _add_side(ax, side, doc)
    z = float(ax.corner(side).points[CENTRE][2])
    doc["drive"] = {"kind": "coordinate", "point": f"{side}_{CENTRE}", "axis": "z", "range": [z - travel, z + travel]}
    return doc


def axle_stations(ax: Axle, travel_left: np.ndarray, travel_right: np.ndarray,
                  rack: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Solve the axle model at each station (wheel travels in m from design, rack in m along y for
    both track rods' inner points), continued from the station nearest the design outward both
    ways. Returns entity -> (K, 3), with the chassis points (spring tops) added."""
    from ..analysis.assembly import analysis
    from ..spec.load import model_from_dict
    from .hardpoints import design_pose
    from .metrics import TravelNotReached

    tl, tr = np.asarray(travel_left, float), np.asarray(travel_right, float)
    rk = np.zeros_like(tl) if rack is None else np.asarray(rack, float)
    m = model_from_dict(axle_model_dict(ax))
    an = analysis(m, {k: v.value for k, v in m.design.items()}, design_pose(m))
    p = an.problem
    slot = {k: p.layout.design_index[k] - p.nx for k in ("right_wheel_centre_z", "left_rack_y", "right_rack_y")}
    base = {k: float(p.consts[i]) for k, i in slot.items()}
    zl0 = float(ax.left.points[CENTRE][2])
    k0 = int(np.argmin(np.abs(tl) + np.abs(tr) + np.abs(rk)))
    qs: list[np.ndarray | None] = [None] * len(tl)
    for order in (range(k0, len(tl)), range(k0 - 1, -1, -1)):
        q = an.q0 if qs[k0] is None else qs[k0]
        for k in order:
            p.consts[slot["right_wheel_centre_z"]] = base["right_wheel_centre_z"] + tr[k]
            p.consts[slot["left_rack_y"]] = base["left_rack_y"] + rk[k]
            p.consts[slot["right_rack_y"]] = base["right_rack_y"] + rk[k]
            q, ok = an.solve(zl0 + tl[k], q)
            if not ok:
                raise TravelNotReached(f"the axle does not assemble at left travel {tl[k] * 1e3:.4g} mm, right "
                                       f"{tr[k] * 1e3:.4g} mm, rack {rk[k] * 1e3:.4g} mm (from the neighbour)")
            qs[k] = q
    cs = [an.coordinates(q) for q in qs]
    out = {n: np.array([c[n] for c in cs], float) for n in cs[0]}
    K = len(tl)
    for side in SIDES:
        h = ax.corner(side)
        out[f"{side}_spring_chassis"] = np.broadcast_to(ax.side_point(ax.spring_chassis, side), (K, 3)).copy()
        out[f"{side}_arb_pivot"] = np.broadcast_to(ax.side_point(ax.arb_pivot, side), (K, 3)).copy()
        for n, v in h.points.items():
            out.setdefault(f"{side}_{n}", np.broadcast_to(v, (K, 3)).copy())
    return out


def spring_length(ax: Axle, c: dict[str, np.ndarray], side: str) -> np.ndarray:
    """Spring length (m) at the stations ``c`` of :func:`axle_stations`."""
    on, pre = ax.spring_on, f"{side}_"
    bottom = c[pre + on.a] + on.t * (c[pre + on.b] - c[pre + on.a])
    return np.linalg.norm(c[pre + "spring_chassis"] - bottom, axis=-1)


def bar_arm_angle(c: dict[str, np.ndarray], side: str) -> np.ndarray:
    """Angle (rad) of a bar arm about the bar axis, in the x-z plane from +x toward +z (the same
    expression on both sides: the two arms are mirror images, so heave turns them alike)."""
    d = c[f"{side}_arb_arm_end"] - c[f"{side}_arb_pivot"]
    return np.arctan2(d[:, 2], d[:, 0])


def energy(ax: Axle, c: dict[str, np.ndarray], design: dict[str, np.ndarray]) -> np.ndarray:
    """Elastic energy (J) of the two springs and the bar, zero at ``design`` (one station)."""
    e = np.zeros(len(c["left_" + CENTRE]))
    for side in SIDES:
        e += 0.5 * ax.spring_rate * (spring_length(ax, c, side) - spring_length(ax, design, side)[0]) ** 2
    tw = (bar_arm_angle(c, "left") - bar_arm_angle(c, "right")) - (
        bar_arm_angle(design, "left") - bar_arm_angle(design, "right"))[0]
    return e + 0.5 * ax.arb_stiffness * tw**2
