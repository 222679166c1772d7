"""The YAML and CSV forms of a hardpoint table (docs/hardpoints.md, "YAML" and "CSV").

Each is read into the document of the TOML form (:func:`synth.suspension.hardpoints.hardpoints_from_dict`
checks and converts that one), after a check of its own layout that names its own fields, so the
three forms load to the same :class:`Hardpoints` and the same model. The writers are the inverse
for the kinematic data (``natsynth tune`` writes its table back in the input's form).

``.yaml`` / ``.yml``: the suspension-explorer layout (its fixtures' ``rods`` with chassis and upright
points and their length, ``wheel_centre``, ``spin_axis``, ``rack_held``, ``strut``), the other facts
under the TOML form's names. PyYAML is imported here only, when such a file is read or written.

``.csv``: :mod:`.formats_csv`.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from ..core.errors import SpecError, one_line
from ..spec.checks import as_table, boolean
from ..spec.files import check_tree
from .schema import (
    AXIS_POINT,
    CENTRE,
    EXTRA,
    RODS,
    TOP,
    Checker,
    check_table,
    num,
    point_ref,
    required_points,
    text,
    unknown_point,
    vec3,
)

#: A rod's ``length`` (file units) may differ from its points' distance by this much: the fixtures
#: print it to double precision (the difference is ~1e-13 mm), and a length that disagrees by more
#: than a nanometre is a different rod, not a rounding.
LENGTH_TOL = 1e-6
YAML_SUFFIXES = (".yaml", ".yml")


# -- YAML -------------------------------------------------------------------------------------------
def _yaml_loader():
    """PyYAML's safe loader, stricter: a key given twice and an alias (``*x``: a document that
    expands without bound) are refused, and ``1e3`` is a number (YAML 1.1 wants ``1.0e3``)."""
    import yaml  # ~30 ms cold (python -X importtime); only when a YAML table is read or written

    class Loader(yaml.SafeLoader):
        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                ev = self.peek_event()
                raise SpecError(f"line {ev.start_mark.line + 1}", "YAML aliases (*name) are not accepted")
            return super().compose_node(parent, index)

        def construct_mapping(self, node, deep=False):
            if not isinstance(node, yaml.MappingNode):  # a tag such as !!set on a scalar
                raise SpecError(f"line {node.start_mark.line + 1}", f"expected a mapping, got {node.tag}")
            seen: dict[Any, int] = {}
            for k, _ in node.value:
                key, line = self.construct_object(k, deep=True), k.start_mark.line + 1
                if not isinstance(key, str):
                    hint = " (YAML 1.1 reads a bare on/off/yes/no as true/false: quote it, \"on\")" \
                        if isinstance(key, bool) else ""
                    raise SpecError(f"line {line}", f"a key is a name, got {key!r}{hint}")
                if key in seen:
                    raise SpecError(f"line {line}", f"key {key!r} given twice (first on line {seen[key]})")
                seen[key] = line
            return super().construct_mapping(node, deep=True)

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"), list("-+0123456789."))
    return yaml, Loader


def parse_yaml(raw: bytes) -> dict[str, Any]:
    """The parsed YAML document (a mapping); SpecError without the file name."""
    try:
        src = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SpecError("file", f"is not UTF-8 (byte {e.start})") from None
    if not src.strip():
        raise SpecError("file", "is empty")
    yaml, Loader = _yaml_loader()
    try:
        doc = yaml.load(src, Loader=Loader)  # noqa: S506 — Loader is a SafeLoader
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "yaml"
        raise SpecError(where, f"YAML syntax error: {getattr(e, 'problem', None) or e}") from None
    except RecursionError:
        raise SpecError("yaml", "nested too deeply") from None
    except (ValueError, TypeError) as e:  # a tagged value PyYAML's safe constructors cannot build
        raise SpecError("yaml", f"a value that is no table, list, text or number: {e}") from None
    check_tree(doc)
    return as_table(doc, "yaml")


def _rod(v: Any, where: str) -> dict[str, Any]:
    d = check_table(v, ROD, where)
    for k in ("chassis_point_name", "chassis_point", "upright_point_name", "upright_point"):
        if k not in d:
            raise SpecError(f"{where}.{k}", "missing")
    return d


def _rods(v: Any, where: str) -> list[dict[str, Any]]:
    if not isinstance(v, list) or not v:
        raise SpecError(where, f"expected a list of rods, got {v!r}")
    return [_rod(r, f"{where}[{i}]") for i, r in enumerate(v)]


def _points_map(v: Any, where: str) -> dict[str, list[float]]:
    return {point_ref(k, f"{where}.{k}"): vec3(p, f"{where}.{k}") for k, p in as_table(v, where).items()}


def _true(v: Any, where: str) -> bool:
    if boolean(v, where) is not True:
        raise SpecError(where, "the only value is true (the track-rod inner point is chassis-fixed in bump)")
    return True


ROD: dict[str, Checker] = {"name": text(200), "chassis_point_name": point_ref, "chassis_point": vec3,
                           "upright_point_name": point_ref, "upright_point": vec3,
                           "length": num(0.0, 1e12, lo_open=True)}
YAML_TOP: dict[str, Checker] = {
    **{k: TOP[k] for k in ("architecture", "units", "side", "mirror", "name", "description", "source",
                           "damper", "vehicle", "mounts")},
    "rods": _rods, "wheel_centre": vec3, "spin_axis": as_table, "tyre": as_table, "rack_held": _true,
    "strut": as_table, "points": _points_map}
YAML_SPIN_AXIS: dict[str, Checker] = {"inboard_point": vec3, "outboard_point": vec3}
YAML_TYRE: dict[str, Checker] = {
    "radius": num(0.0, 1e12, lo_open=True), "size": text(100), "section_width": num(0.0, 1e4, lo_open=True),
    "aspect_ratio": num(0.0, 10.0, lo_open=True), "rim_diameter": num(0.0, 1e3, lo_open=True)}
YAML_STRUT: dict[str, Checker] = {"top_mount_chassis": vec3, "clamp_on_upright": vec3}


def _add(pts: dict[str, list[float]], where_of: dict[str, str], name: str, p: list[float], where: str) -> None:
    if name in pts and pts[name] != p:
        def show(q: list[float]) -> str:
            return "[" + ", ".join(f"{x:.12g}" for x in q) + "]"
        raise SpecError(where, f"{name} is {show(p)} here but {show(pts[name])} at {where_of[name]}")
    pts.setdefault(name, p)
    where_of.setdefault(name, where)


def _check_rods(rods: list[dict[str, Any]], arch: str) -> None:
    """The rods are the architecture's (matched by their two point names), each once, each ``name``
    and ``length`` (when given) the rod's."""
    want = {(c, u): r for r, c, u in RODS[arch]}
    seen: dict[tuple[str, str], int] = {}
    valid = required_points(arch)
    for i, d in enumerate(rods):
        pair = (d["chassis_point_name"], d["upright_point_name"])
        for name, key in zip(pair, ("chassis_point_name", "upright_point_name")):
            if name not in valid:   # a misspelt name: unknown, the nearest valid one suggested
                given = {r[k] for r in rods for k in ("chassis_point_name", "upright_point_name")}
                raise unknown_point(name, arch, f"rods[{i}].{key}", [n for n in valid if n not in given])
        if pair not in want:
            raise SpecError(f"rods[{i}]", f"{pair[0]} -> {pair[1]} is not a rod of a {arch} (its rods: "
                            + ", ".join(f"{c} -> {u}" for _, c, u in RODS[arch]) + ")")
        if pair in seen:
            raise SpecError(f"rods[{i}]", f"the rod {pair[0]} -> {pair[1]} is given twice (rods[{seen[pair]}])")
        seen[pair] = i
        if "name" in d and d["name"] != want[pair]:
            raise SpecError(f"rods[{i}].name", f"the rod {pair[0]} -> {pair[1]} is {want[pair]!r}, got {d['name']!r}")
        if "length" in d:
            dist = float(np.linalg.norm(np.subtract(d["upright_point"], d["chassis_point"])))
            if abs(dist - d["length"]) > LENGTH_TOL * max(1.0, dist):
                raise SpecError(f"rods[{i}].length", f"{d['length']:.12g} but its points are {dist:.12g} apart")
    for r, c, u in RODS[arch]:
        if (c, u) not in seen:
            raise SpecError("rods", f"missing the rod {r} ({c} -> {u})")


def _yaml_tyre(t: dict[str, Any]) -> dict[str, Any]:
    size = {"section_width", "aspect_ratio", "rim_diameter"}
    if size & set(t):
        if not size <= set(t) or {"radius", "size"} & set(t):
            raise SpecError("tyre", "give radius, or size, or all of section_width, aspect_ratio, rim_diameter")
        # the fixtures' aspect ratio is a fraction (0.55), the size's a percentage (55): 0.55 * 100
        # is 55.00000000000001, so 12 digits (the radius is then the size's, bit for bit)
        return {"size": f"{t['section_width']:.12g}/{t['aspect_ratio'] * 100:.12g} R{t['rim_diameter']:.12g}"}
    return t


def doc_from_yaml(doc: dict[str, Any]) -> dict[str, Any]:
    """The TOML form's document of a YAML table (its layout checked first, its fields named)."""
    top = check_table(doc, YAML_TOP, "")
    for k in ("architecture", "rods", "wheel_centre", "spin_axis", "tyre"):
        if k not in top:
            raise SpecError(k, "missing")
    arch = top["architecture"]
    _check_rods(top["rods"], arch)
    pts: dict[str, list[float]] = {}
    where_of: dict[str, str] = {}
    for i, d in enumerate(top["rods"]):
        _add(pts, where_of, d["chassis_point_name"], d["chassis_point"], f"rods[{i}].chassis_point")
        _add(pts, where_of, d["upright_point_name"], d["upright_point"], f"rods[{i}].upright_point")
    strut = check_table(top["strut"], YAML_STRUT, "strut") if "strut" in top else {}
    if (arch == "macpherson") != bool(strut):
        raise SpecError("strut", "required on a macpherson: top_mount_chassis, clamp_on_upright" if arch == "macpherson"
                        else f"a {arch} has no strut (a damper's ends go in points and damper)")
    for k, name in (("top_mount_chassis", "strut_top"), ("clamp_on_upright", "strut_bottom")):
        if arch == "macpherson" and k not in strut:
            raise SpecError(f"strut.{k}", "missing")
        if k in strut:
            _add(pts, where_of, name, strut[k], f"strut.{k}")
    dampers = _ends(top)
    for name, p in top.get("points", {}).items():
        if name in pts or name in (CENTRE, AXIS_POINT):
            raise SpecError(f"points.{name}", "already given by rods, strut or spin_axis: name it once")
        if name not in required_points(arch) and name not in dampers:
            raise unknown_point(name, arch, f"points.{name}")
        pts[name] = p
    ax = check_table(top["spin_axis"], YAML_SPIN_AXIS, "spin_axis")
    if "inboard_point" not in ax:
        raise SpecError("spin_axis.inboard_point", "missing")
    if "outboard_point" in ax and ax["outboard_point"] != top["wheel_centre"]:
        raise SpecError("spin_axis.outboard_point", "is the wheel centre: equal to wheel_centre, or left out")
    out: dict[str, Any] = {k: top[k] for k in ("architecture", "units", "side", "mirror", "name", "description",
                                                "source", "damper", "vehicle", "mounts") if k in top}
    out["hardpoints"] = pts
    out["spin_axis"] = {"inboard": ax["inboard_point"], "outboard": top["wheel_centre"]}
    out["tyre"] = _yaml_tyre(check_table(top["tyre"], YAML_TYRE, "tyre"))
    if top.get("rack_held"):
        out["steering"] = {"rack": "held"}
    return out


def _mm(p: np.ndarray) -> list[float]:
    return [round(float(x) * 1000, 9) for x in p]


def to_yaml(h: Any, header: str = "") -> str:
    """A YAML table (mm) of the :class:`Hardpoints` ``h``: the inverse of reading one."""
    yaml, _ = _yaml_loader()
    P = {n: _mm(p) for n, p in h.points.items()}
    rods = [{"name": r, "chassis_point_name": c, "chassis_point": P[c], "upright_point_name": u,
             "upright_point": P[u], "length": float(np.linalg.norm(np.subtract(P[u], P[c])))} for r, c, u in h.rods]
    doc: dict[str, Any] = {"architecture": h.architecture, "units": "mm", "side": h.side, "name": h.name,
                           "rods": rods, "wheel_centre": P[CENTRE], "spin_axis": {"inboard_point": P[AXIS_POINT]},
                           "tyre": {"radius": h.tyre_radius * 1000}, "rack_held": True}
    on_rods = {n for _, c, u in h.rods for n in (c, u)} | {CENTRE, AXIS_POINT}
    if h.architecture == "macpherson":
        doc["strut"] = {"top_mount_chassis": P["strut_top"], "clamp_on_upright": P["strut_bottom"]}
        on_rods |= set(EXTRA["macpherson"])
    extra = {n: p for n, p in P.items() if n not in on_rods}
    if extra:
        doc["points"] = extra
    if h.damper:
        doc["damper"] = {"top": h.damper[0], "bottom": h.damper[1]}
    if h.mounts:
        doc["mounts"] = {m.name: {"kind": m.kind, "chassis": m.chassis, "body": m.body, "on": m.on} for m in h.mounts}
    if h.vehicle:
        doc["vehicle"] = {k: v * 1000 if k in ("wheelbase", "cg_height") else v for k, v in h.vehicle.items()}
    comments = "".join(f"# {one_line(ln)}\n" for ln in header.split("\n")) if header else ""
    class Dumper(yaml.SafeDumper):   # no &anchors: a shared ball joint is written out at each rod
        def ignore_aliases(self, data):
            return True

    return comments + yaml.dump(doc, Dumper=Dumper, sort_keys=False, allow_unicode=True, default_flow_style=None,
                                width=120)


def _ends(doc: dict[str, Any]) -> set[str]:
    """The point names a table's [damper] and [mounts.*] name (their ends may be any name); a
    malformed section contributes nothing here: the table's own check names its field."""
    ends = {v for v in (doc.get("damper") or {}).values() if isinstance(v, str)} \
        if isinstance(doc.get("damper"), dict) else set()
    mounts = doc.get("mounts")
    for t in (mounts.values() if isinstance(mounts, dict) else ()):
        if isinstance(t, dict):
            ends |= {t[k] for k in ("chassis", "body") if isinstance(t.get(k), str)}
    return ends
