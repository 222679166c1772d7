"""Schemas of the two suspension input formats: hardpoint tables and tune tasks (docs/hardpoints.md).

Checked like a spec (:mod:`synth.spec.checks`): every table lists the keys it reads, and any other
key is an error naming it (a typo such as ``bound = 1`` for ``bound_mm`` used to be ignored and the
20 mm default applied); every value has a type and a range; contradictions (two ways of giving the
spin axis or the tyre at once, a damper from a point to itself, one coordinate of a point moved
twice) are refused. Each failure is a :class:`SpecError` naming the field; the loaders add the file.

A schema is a mapping key -> checker ``f(value, where) -> checked value``; :func:`check_table`
applies one to a table. The loaders (:func:`synth.suspension.hardpoints.hardpoints_from_dict`,
:func:`synth.suspension.tuning.load_task`) then do what needs the whole document (required
names per architecture, the spin axis outboard of its inboard point).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from typing import Any

from ..core.errors import SpecError
from ..core.model import MAX_NAME, check_name
from ..spec.checks import as_table, boolean, choice, number

Checker = Callable[[Any, str], Any]

ARCHITECTURES = ("double_wishbone", "macpherson", "multilink")
UNITS = {"mm": 1e-3, "m": 1.0}
#: Longest free text (description, source) in a hardpoint file.
MAX_TEXT = 10_000
#: Largest |coordinate| of a hardpoint, in the file's unit: well past any vehicle in mm (a
#: geometry this far off is caught by the assembly checks, not here).
MAX_COORD = 1e7
#: Tyre radius, wheelbase and CG height limits, metres (a bicycle's tyre to a mining truck's).
MAX_RADIUS_M = 5.0
MAX_VEHICLE_M = 100.0
#: Wheel travel a tune target may span, mm from design (as natsynth analyze's --travel).
MAX_TRAVEL_MM = 1000.0
#: Stations of one tune target's sweep.
MAX_TARGET_STEPS = 1001
#: A tune variable's move bound, mm (default 20 mm).
MAX_BOUND_MM = 1000.0
DEFAULT_BOUND_MM = 20.0
#: A tune target's travel and stations when the file gives none.
DEFAULT_TRAVEL_MM = (-80.0, 80.0)
DEFAULT_TARGET_STEPS = 17


def check_table(d: Any, schema: Mapping[str, Checker], where: str) -> dict[str, Any]:
    """The checked values of table ``d`` (only the keys present): unknown keys refused, each
    value through its checker."""
    d = as_table(d, where or "toml")
    for k in d:
        if k not in schema:
            raise SpecError(f"{where}.{k}" if where else k, f"unknown field; allowed: {', '.join(sorted(schema))}")
    return {k: schema[k](v, f"{where}.{k}" if where else k) for k, v in d.items()}


def text(limit: int = MAX_TEXT) -> Checker:
    def check(v: Any, where: str) -> str:
        if not isinstance(v, str):
            raise SpecError(where, f"expected text, got {v!r}")
        if len(v) > limit:
            raise SpecError(where, f"is {len(v)} characters long; at most {limit}")
        return v
    return check


def label(v: Any, where: str) -> str:
    """A display name (``name``): any non-empty text of at most MAX_NAME characters; it is never
    an identifier (the model's name is made from it), and every writer escapes it."""
    if not isinstance(v, str) or not v:
        raise SpecError(where, f"expected a non-empty name, got {v!r}")
    return text(MAX_NAME)(v, where)


def one_of(*options: str) -> Checker:
    return lambda v, where: choice(v, where, options)


def num(lo: float, hi: float, lo_open: bool = False, integer: bool = False) -> Checker:
    return lambda v, where: number(v, where, lo=lo, hi=hi, lo_open=lo_open, integer=integer)


def vec3(v: Any, where: str) -> list[float]:
    """[x, y, z], each a finite number within ±MAX_COORD."""
    if not isinstance(v, list) or len(v) != 3:
        raise SpecError(where, f"expected [x, y, z] numbers, got {v!r}")
    return [number(x, f"{where}[{i}]", lo=-MAX_COORD, hi=MAX_COORD) for i, x in enumerate(v)]


def point_ref(v: Any, where: str) -> str:
    return check_name(v, where, "hardpoint name")


# -- hardpoint tables -------------------------------------------------------------------------------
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
CENTRE, AXIS_POINT = "wheel_centre", "axle_inboard"
#: an offset strut's second axis point on the upright, derived (never written in a table): the point
#: of the strut axis strut_bottom -> strut_top nearest the lower ball joint (synth.suspension.hardpoints)
STRUT_FOOT = "strut_axis_foot"


def required_points(architecture: str) -> list[str]:
    """Hardpoint names an architecture needs (besides the spin axis)."""
    names = []
    for _, c, u in RODS[architecture]:
        names += [n for n in (c, u) if n not in names]
    return names + EXTRA.get(architecture, [])


def unknown_point(name: str, architecture: str, where: str, prefer: list[str] | None = None) -> SpecError:
    """The error of a hardpoint name the architecture has not (and no [damper] or mount end): unknown, with
    the nearest valid name (difflib; the names still missing first, since a misspelt point is one of
    them, and the one missing name when there is only one)."""
    import difflib  # stdlib; only on this error

    valid = required_points(architecture)
    prefer = prefer or []
    near = (difflib.get_close_matches(name, prefer, n=1) or (prefer if len(prefer) == 1 else [])
            or difflib.get_close_matches(name, valid, n=1))
    hint = f"did you mean {near[0]!r}?" if near else f"a {architecture} has {', '.join(valid)}"
    return SpecError(where, f"unknown hardpoint name {name!r}: {hint} (or make it a [damper] or [mounts.*] end)")


TOP: dict[str, Checker] = {
    "architecture": one_of(*ARCHITECTURES), "units": one_of(*UNITS), "side": one_of("left", "right"),
    "mirror": boolean, "name": label, "description": text(), "source": text(),
    "hardpoints": as_table, "spin_axis": as_table, "tyre": as_table, "steering": as_table,
    "damper": as_table, "vehicle": as_table, "mounts": as_table}
SPIN_AXIS: dict[str, Checker] = {"inboard": vec3, "outboard": vec3, "centre": vec3, "direction": vec3}
TYRE: dict[str, Checker] = {"radius": num(0.0, 1e12, lo_open=True), "size": text(100)}
STEERING: dict[str, Checker] = {"rack": one_of("held")}
DAMPER: dict[str, Checker] = {"top": point_ref, "bottom": point_ref}
VEHICLE: dict[str, Checker] = {
    "axle": one_of("front", "rear"), "wheelbase": num(0.0, 1e12, lo_open=True),
    "cg_height": num(0.0, 1e12, lo_open=True), "brake_front_fraction": num(0.0, 1.0),
    "drive_rear_fraction": num(0.0, 1.0), "brakes": one_of("outboard", "inboard"),
    "drive": one_of("none", "inboard", "outboard")}
#: one ``[mounts.<name>]`` table (synth.suspension.mounts): every key required
MOUNT: dict[str, Checker] = {"kind": one_of("spring", "damper", "arb_drop_link"), "chassis": point_ref,
                             "body": point_ref, "on": point_ref}


def check_sections(doc: Any) -> dict[str, dict[str, Any]]:
    """Every section of a hardpoint document checked on its own: ``{"": top-level keys,
    "spin_axis": ..., "tyre": ..., ...}`` (sections absent from the file are empty)."""
    top = check_table(doc, TOP, "")
    out = {"": top}
    for key, schema in (("spin_axis", SPIN_AXIS), ("tyre", TYRE), ("steering", STEERING),
                        ("damper", DAMPER), ("vehicle", VEHICLE)):
        out[key] = check_table(top[key], schema, key) if key in top else {}
    out["mounts"] = _mounts(top.get("mounts", {}), "damper" in top)
    ax = out["spin_axis"]
    if {"inboard", "outboard"} & set(ax) and {"centre", "direction"} & set(ax):
        raise SpecError("spin_axis", "give inboard + outboard, or centre + direction, not both")
    if {"radius", "size"} <= set(out["tyre"]):
        raise SpecError("tyre", "give radius or size, not both")
    dm = out["damper"]
    if "damper" in top and set(dm) != {"top", "bottom"}:
        raise SpecError("damper", "expected top = NAME, bottom = NAME (hardpoint names)")
    if dm and dm["top"] == dm["bottom"]:
        raise SpecError("damper.bottom", f"the damper runs from {dm['top']!r} to itself")
    return out


def _mounts(tables: Any, with_damper: bool) -> dict[str, dict[str, str]]:
    """The checked ``[mounts.<name>]`` tables (every key present; ``damper`` not also a [damper])."""
    out = {}
    for name, t in as_table(tables, "mounts").items():
        check_name(name, f"mounts.{name}", "mount name")
        if not re.fullmatch(r"[a-z][a-z0-9_]*", name):   # it names columns (and the CSV form's facts)
            raise SpecError(f"mounts.{name}", "a mount name is lowercase letters, digits and _, starting with a letter")
        got = check_table(t, MOUNT, f"mounts.{name}")
        for k in MOUNT:
            if k not in got:
                raise SpecError(f"mounts.{name}.{k}", "missing (a mount needs kind, chassis, body, on)")
        if name == "damper" and with_damper:
            raise SpecError("mounts.damper", "the [damper] table is the mount named damper: give one of the two")
        out[name] = got
    return out


# -- tune tasks -------------------------------------------------------------------------------------
def axes(v: Any, where: str) -> str:
    if not isinstance(v, str) or not v or set(v) - set("xyz"):
        raise SpecError(where, f"expected letters of xyz (e.g. \"xz\"), got {v!r}")
    if len(set(v)) != len(v):
        raise SpecError(where, f"names an axis twice: {v!r}")
    return v


def travel(v: Any, where: str) -> list[float]:
    if not isinstance(v, list) or len(v) != 2:
        raise SpecError(where, f"expected [from, to] (mm from design), got {v!r}")
    # either order is a span (tune sweeps each target's travel as written); equal ends are a point
    return [number(x, f"{where}[{i}]", lo=-MAX_TRAVEL_MM, hi=MAX_TRAVEL_MM) for i, x in enumerate(v)]


def path_text(v: Any, where: str) -> str:
    if not isinstance(v, str) or not v.strip() or "\x00" in v:
        raise SpecError(where, f"expected the path of a hardpoint file, got {v!r}")
    return v


def _later(v: Any, where: str) -> Any:
    """An array of tables checked entry by entry afterwards (:func:`entries`)."""
    return v


TASK: dict[str, Checker] = {"hardpoints": path_text, "variable": _later, "target": _later,
                            "minimum_change": as_table, "name": label, "description": text()}
VARIABLE: dict[str, Checker] = {"point": point_ref, "axes": axes,
                                "bound_mm": num(0.0, MAX_BOUND_MM, lo_open=True)}
TARGET: dict[str, Checker] = {
    "metric": text(100), "travel_mm": travel, "steps": num(1, MAX_TARGET_STEPS, integer=True),
    "value": num(-1e12, 1e12), "tolerance": num(0.0, 1e12), "weight": num(0.0, 1e12, lo_open=True)}
MINIMUM_CHANGE: dict[str, Checker] = {"weight": num(0.0, 1e12)}


def entries(v: Any, where: str, schema: Mapping[str, Checker], required: tuple[str, ...]) -> list[dict]:
    """An array of tables (``[[variable]]``, ``[[target]]``), each checked, at least one."""
    if not isinstance(v, list) or not v:
        raise SpecError(where, f"expected one or more [[{where}]] tables")
    out = []
    for i, e in enumerate(v):
        got = check_table(e, schema, f"{where}[{i}]")
        for k in required:
            if k not in got:
                raise SpecError(f"{where}[{i}].{k}", "missing")
        if "travel_mm" in schema:
            _check_stations(got, f"{where}[{i}]")
        out.append(got)
    return out


def _check_stations(t: dict[str, Any], where: str) -> None:
    """A target over a span has two stations or more; one at a point has one (a span of one station
    would ignore its far end, a point of many would repeat one station)."""
    lo, hi = t.get("travel_mm", DEFAULT_TRAVEL_MM)
    steps = t.get("steps", DEFAULT_TARGET_STEPS)
    if lo == hi and steps != 1:
        raise SpecError(f"{where}.steps", f"travel_mm = [{lo:g}, {hi:g}] is one point: steps = 1, got {steps}")
    if lo != hi and steps < 2:
        raise SpecError(f"{where}.steps", f"travel_mm = [{lo:g}, {hi:g}] is a span: steps ≥ 2, got {steps}")


def check_task(doc: Any) -> dict[str, Any]:
    """A tune task's keys, types and ranges (the points and metrics are checked against the
    hardpoint file by the loader): ``{"hardpoints", "variable", "target", "change_weight"}``."""
    top = check_table(doc, TASK, "")
    if "hardpoints" not in top:
        raise SpecError("hardpoints", "missing: the hardpoint file to start from")
    variables = entries(top.get("variable"), "variable", VARIABLE, ("point",))
    targets = entries(top.get("target"), "target", TARGET, ("metric",))
    change = check_table(top.get("minimum_change", {}), MINIMUM_CHANGE, "minimum_change")
    return {"hardpoints": top["hardpoints"], "variable": variables, "target": targets,
            "change_weight": change.get("weight", 0.0)}


def anti_plan(veh: Mapping[str, Any]) -> list[tuple[str, float, str]]:
    """The anti-geometry columns of a ``[vehicle]`` table: (column, the axle's share of the brake or
    drive force, "contact" | "centre": the side-view line to the SVIC starts at the contact patch
    (torque reacted at the upright: outboard brakes, hub motors) or the wheel centre (torque reacted
    at the chassis: inboard brakes, a chassis-mounted differential)). Front axle: anti-dive
    (braking), anti-lift (drive); rear: anti-lift (braking), anti-squat (drive). Defaults:
    ``brakes = "outboard"``, ``drive = "inboard"`` (the columns before these keys existed)."""
    if not {"wheelbase", "cg_height"} <= set(veh):
        return []
    front, out = veh.get("axle", "front") == "front", []
    if "brake_front_fraction" in veh:
        f, through = veh["brake_front_fraction"], "centre" if veh.get("brakes") == "inboard" else "contact"
        out.append(("anti_dive_pct", f, through) if front else ("anti_lift_brake_pct", 1 - f, through))
    if "drive_rear_fraction" in veh and veh.get("drive", "inboard") != "none":
        f, through = veh["drive_rear_fraction"], "contact" if veh.get("drive") == "outboard" else "centre"
        out.append(("anti_lift_drive_pct", 1 - f, through) if front else ("anti_squat_pct", f, through))
    return out


def available_metrics(h: Any) -> list[str]:
    """The metric columns :func:`synth.suspension.metrics.solver_curves` gives for the corner ``h`` (a
    :class:`synth.suspension.hardpoints.Hardpoints`): the tune targets it can take. A test keeps this equal to
    the columns solver_curves returns."""
    out = ["travel_mm", "camber_deg", "camber_yz_deg", "toe_deg", "steer_deg", "caster_deg", "kpi_deg",
           "scrub_radius_mm", "trail_mm", "kingpin_offset_wc_mm", "caster_offset_wc_mm", "wheel_centre_x_mm",
           "wheel_centre_y_mm", "wheel_centre_z_mm",
           "contact_x_mm", "contact_y_mm", "contact_z_mm", "half_track_change_mm", "fvic_y_mm", "fvic_z_mm",
           "svic_x_mm", "svic_z_mm", "roll_centre_z_mm", "bump_steer_deg_per_m", "camber_gain_deg_per_m"]
    out += ["fvsa_length_mm", "fvsa_angle_deg", "svsa_length_mm", "svsa_angle_deg"]
    out += [col for col, _, _ in anti_plan(h.vehicle)]
    if h.damper is not None:
        out += ["damper_length_mm", "motion_ratio"]
    for m in getattr(h, "mounts", ()):
        out += [f"{m.name}_length_mm", f"{m.name}_motion_ratio"]
    return out
