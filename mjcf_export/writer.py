"""The MJCF writer: a :class:`~mjcf_export.topology.Plan` plus the assembled coordinates as XML text.

Every user name reaches the file through :func:`mjcf_export.names.escape` (object names) or
:func:`mjcf_export.text.escape_text` (``<custom>`` text fields) and every comment through
:func:`mjcf_export.text.comment`; attribute values are serialized by ``xml.etree``, which escapes
``& < > "`` and line breaks. The result is well-formed XML whatever the spec's names contain.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import Any

import numpy as np
from natsynth.synth.core.model import Model

from .errors import ExportError
from .names import Registry, derived, escape
from .text import NOT_XML, comment, escape_text
from .topology import Node, Plan

FORMAT = "natsynth-mjcf 1"

# Quasi-static settings measured in shared/docs/mujoco-notes.md (mujoco 4.0.1): stiff equalities
# (timeconst 1e-4 with refsafe off) and a Newton solver to 1e-12 settle a closed loop in a few steps.
INTEGRATORS: dict[str, dict[str, str]] = {
    "discrete": {"timestep": "0.01", "solref": "0.0001 1"},
    "implicitfast": {"timestep": "0.001", "solref": "0.002 1"},
}
SOLIMP = "0.99 0.9999 0.001 0.5 2"
DAMPING_RATE = 50.0   # 1/s: joint damping = rate × (body mass or mass·L²); ~50 in the notes
ARMATURE_RATIO = 1e-3  # armature as a fraction of the body inertia scale: keeps M well conditioned

RGBA = {
    "link": "0.30 0.50 0.80 1",
    "pin": "0.85 0.85 0.85 1",
    "ground": "0.45 0.45 0.45 1",
    "rod": "0.85 0.45 0.20 1",
    "wheel": "0.15 0.15 0.15 0.6",
    "point": "0.90 0.20 0.20 1",
    "slider": "0.35 0.65 0.35 1",
}


TINY = 1e-14  # |x| below this is written as 0 (see _f)
#: MuJoCo (4.2, measured) refuses a geom whose ``fromto`` ends are closer than 1e-7 model units
#: ("fromto points too close in geom"); a shorter edge of a body gets no capsule
MIN_FROMTO = 1e-7


def _f(x: float) -> str:
    """Shortest text that reads back as the same double (repr), without a trailing ``.0``.

    Magnitudes below :data:`TINY` become ``0``: MuJoCo 4.0.1's XML writer drops values within
    ~1e-15 of their default (measured for site ``pos`` and joint ``ref``), so a re-saved file would
    otherwise differ from ours (e.g. a crank ``ref`` of 1e-26 rad written back as 0).
    """
    x = float(x)
    if abs(x) < TINY:
        return "0"  # also turns -0.0 into 0
    s = repr(x)
    return s[:-2] if s.endswith(".0") else s


def _v(xs: Sequence[float] | np.ndarray) -> str:
    return " ".join(_f(x) for x in xs)


def _comment(text: str) -> ET.Comment:
    """A comment holding ``text`` safely (see :func:`mjcf_export.text.comment`), padded by spaces."""
    return ET.Comment(f" {comment(text)} ")


def _sub(parent: ET.Element, tag: str, **attrs: Any) -> ET.Element:
    """A child element; ``None`` attributes are left out, the rest turned into text."""
    el = ET.SubElement(parent, tag)
    for k, v in attrs.items():
        if v is None:
            continue
        k = k.rstrip("_")  # class_ → class
        el.set(k, v if isinstance(v, str) else (_v(v) if np.ndim(v) else _f(v)))
    return el


class Writer:
    """Turns a :class:`Plan` into an element tree; one method per MJCF section."""

    def __init__(self, model: Model, coords: dict[str, np.ndarray], fixed: set[str], pl: Plan,
                 integrator: str, drive_range: tuple[float, float] | None,
                 assembly: tuple[float | None, float | None], lost: list[str],
                 provenance: dict[str, str | None] | None = None, design_note: str | None = None) -> None:
        self.model, self.coords, self.fixed, self.plan = model, coords, fixed, pl
        self.provenance, self.design_note = provenance, design_note
        self.lost = lost
        self.integrator, self.drive_range = integrator, drive_range
        self.correction, self.residual = assembly
        self.points = [n for n, e in model.entities.items() if not e.vector]
        allc = np.array(list(coords.values()))
        lo, hi = allc.min(axis=0), allc.max(axis=0)
        self.center = (lo + hi) / 2
        # the length scale sizes the visuals and the inertias: mechanisms come in m, mm or
        # the paper's unitless numbers
        self.L = float(np.linalg.norm(hi - lo)) or 1.0
        self.r = 0.012 * self.L
        self.names = Registry()
        self.names.claim("body", "world", exact=True)
        self.names.claim("joint", "drive", exact=True)
        self.names.claim("equality", "drive", exact=True)
        try:
            self.site = {p: self.names.claim("site", escape(p), exact=True) for p in self.points}
        except ValueError as e:
            raise ExportError(f"{e}: two point names differ only in escaped characters") from None
        self.body_name = {n: self.names.claim("body", escape(n.name)) for n in pl.nodes}
        self.loop_site = {(p, n): self.names.claim("site", derived(p, n.name)) for p, n in pl.loops}
        self.tendon_name = {r[0]: self.names.claim("tendon", escape(r[0])) for r in pl.rods}
        #: the two sites of each loop-closing revolute's axis connect: (joint, "parent" | "child") -> name
        self.axis_site = {(j, side): self.names.claim("site", derived(j, "axis", side))
                          for j, _, _, _ in pl.axis_loops for side in ("parent", "child")}

    # -- document ------------------------------------------------------------------------------
    def xml(self) -> str:
        m = self.model
        root = ET.Element("mujoco", model=escape(m.name))
        root.append(_comment(f"{m.name}: written by natsynth mjcf_export ({FORMAT}); names and "
                             f"<custom> entries: docs/mjcf_conventions.md"))
        for note in self.plan.notes:  # how the export read the spec, where it was not literal
            root.append(_comment(note))
        _sub(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
        opt = INTEGRATORS[self.integrator]
        o = _sub(root, "option", timestep=opt["timestep"], integrator=self.integrator, solver="Newton",
                 iterations="50", tolerance="1e-12", gravity="0 0 0")
        _sub(o, "flag", contact="disable", refsafe="disable")
        _sub(root, "statistic", center=self.center, extent=self.L / 2)
        self._defaults(root)
        self._custom(root)
        wb = _sub(root, "worldbody")
        self._world(wb)
        for node in self.plan.roots:
            self._body(wb, node)
        if self.plan.rods:
            t = _sub(root, "tendon")
            for name, a, b in self.plan.rods:
                sp = _sub(t, "spatial", name=self.tendon_name[name], class_="rod")
                _sub(sp, "site", site=self.site[a])
                _sub(sp, "site", site=self.site[b])
        self._equality(root)
        ET.indent(root, space="  ")
        xml = ET.tostring(root, encoding="unicode", xml_declaration=False) + "\n"
        bad = NOT_XML.search(xml)
        if bad:  # every user string is escaped above, so this is a bug: still, never write a broken file
            raise ExportError(f"internal error: character U+{ord(bad.group()):04X} that XML cannot hold "
                              f"reached the MJCF text at offset {bad.start()}")
        return xml

    def _defaults(self, root: ET.Element) -> None:
        r, L = self.r, self.L
        inertia = L * L  # unit mass: rotational damping/armature scale with mass·L²
        d = _sub(root, "default")
        _sub(d, "geom", contype="0", conaffinity="0", group="1")
        _sub(d, "site", type="sphere", size=0.6 * r, rgba=RGBA["point"], group="2")
        _sub(d, "equality", solref=INTEGRATORS[self.integrator]["solref"], solimp=SOLIMP)
        for kind, scale in (("hinge", inertia), ("ball", inertia), ("slide", 1.0)):
            _sub(_sub(d, "default", class_=kind), "joint", type=kind,
                 axis="0 0 1" if kind == "hinge" else None,
                 damping=DAMPING_RATE * scale, armature=ARMATURE_RATIO * scale)
        _sub(_sub(d, "default", class_="link"), "geom", type="capsule", size=r, rgba=RGBA["link"])
        _sub(_sub(d, "default", class_="pin"), "geom", type="sphere", size=1.6 * r, rgba=RGBA["pin"])
        _sub(_sub(d, "default", class_="ground"), "geom", type="sphere", size=2.2 * r, rgba=RGBA["ground"])
        _sub(_sub(d, "default", class_="wheel"), "geom", type="cylinder", rgba=RGBA["wheel"])
        _sub(_sub(d, "default", class_="slider"), "geom", type="box", size=[2.5 * r, 1.5 * r, 1.5 * r],
             rgba=RGBA["slider"])
        _sub(_sub(d, "default", class_="rod"), "tendon", width=0.8 * r, rgba=RGBA["rod"])

    # -- metadata ------------------------------------------------------------------------------
    def _custom(self, root: ET.Element) -> None:
        meta = self.model.meta
        c = _sub(root, "custom")
        _sub(c, "text", name="natsynth:format", data=FORMAT)
        _sub(c, "text", name="natsynth:mechanism", data=escape_text(self.model.name))
        _sub(c, "numeric", name="natsynth:dim", data=str(self.model.dim))
        if self.provenance is not None:
            # JSON, so a reader gets the same dict as result.json's "provenance" (escape_text keeps
            # it reversible; ElementTree quotes the double quotes)
            _sub(c, "text", name="natsynth:provenance",
                 data=escape_text(json.dumps(self.provenance, separators=(",", ":"))))
        if self.design_note is not None:
            _sub(c, "text", name="natsynth:design_note", data=escape_text(self.design_note))
        # the unit of every length in this file (validate reads it and never assumes metres);
        # a unitless spec states none
        unit = str(meta.get("units", "") or "")
        if unit:
            _sub(c, "text", name="natsynth:length_unit", data=escape_text(unit))
        if meta.get("spec_units"):
            _sub(c, "text", name="natsynth:spec_unit", data=escape_text(str(meta["spec_units"])))
        tup = _sub(c, "tuple", name="natsynth:points")
        for p in self.points:
            _sub(tup, "element", objtype="site", objname=self.site[p], prm="1" if p in self.fixed else "0")
        drive = meta.get("drive")
        if drive is not None:
            words = f"coordinate {drive['axis']}" if drive["kind"] == "coordinate" else drive["kind"]
            _sub(c, "text", name="natsynth:drive", data=words)
            tup = _sub(c, "tuple", name="natsynth:drive")
            _sub(tup, "element", objtype="joint", objname="drive")
            _sub(tup, "element", objtype="equality", objname="drive")
            _sub(tup, "element", objtype="site", objname=self.site[drive["point"]])
            if drive["kind"] != "coordinate":
                _sub(tup, "element", objtype="site", objname=self.site[drive["pivot"]])
            if self.drive_range is not None:
                _sub(c, "numeric", name="natsynth:drive_range", data=_v(self.drive_range))
        if self.lost:
            _sub(c, "text", name="natsynth:unrepresented", data=" ".join(escape(x) for x in self.lost))
        if self.correction is not None:  # given by the caller that assembled the pose
            _sub(c, "numeric", name="natsynth:pose_correction", data=_f(self.correction))
        if self.residual is not None:  # the exporter's own check (mjcf_export.pose)
            _sub(c, "numeric", name="natsynth:pose_residual", data=repr(float(self.residual)))
        wheel = meta.get("wheel")
        if wheel is not None:
            radius, width = self._wheel_size(wheel)
            _sub(c, "text", name="natsynth:wheel", data=escape_text(str(wheel.get("side", "left"))))
            tup = _sub(c, "tuple", name="natsynth:wheel")
            _sub(tup, "element", objtype="site", objname=self.site[wheel["centre"]])
            _sub(tup, "element", objtype="site", objname=self.site[wheel["axis_point"]])
            _sub(c, "numeric", name="natsynth:wheel", data=_v([radius, width]))
        for out in meta.get("output", []):
            name = f"natsynth:output:{escape_text(out['name'])}"
            _sub(c, "text", name=name, data=escape_text(out["kind"]))
            tup = _sub(c, "tuple", name=name)
            for p in ([out["point"]] if out["kind"] == "point" else out["segment"]):
                _sub(tup, "element", objtype="site", objname=self.site[p])
            if "axis" in out:  # a spatial revolute's angle: about this axis, from this reference
                _sub(c, "numeric", name=name, data=_v([*out["axis"], *out["reference"]]))

    def _wheel_size(self, wheel: dict[str, Any]) -> tuple[float, float]:
        radius = float(wheel.get("radius", 0.25 * self.L))
        return radius, float(wheel.get("width", 0.3 * radius))

    # -- bodies --------------------------------------------------------------------------------
    def _links(self, parent: ET.Element, pts: list[str], origin: np.ndarray) -> None:
        """Capsules: every edge of a body of up to three points, else a minimum spanning tree
        (readable for the seven-point knuckle, and n−1 geoms instead of n(n−1)/2)."""
        xyz = [self.coords[p] - origin for p in pts]
        n = len(pts)
        if n <= 3:
            edges = [(i, j) for i in range(n) for j in range(i + 1, n)]
        else:  # Prim: O(n²) time, O(n) memory (the edge scan it replaces was O(n³))
            at = np.array(xyz)
            near = np.linalg.norm(at - at[0], axis=1)  # distance of each point to the tree
            link = np.zeros(n, dtype=int)               # the tree point it is that close to
            out = np.zeros(n, dtype=bool)
            out[1:] = True
            edges = []
            for _ in range(n - 1):
                j = int(np.flatnonzero(out)[np.argmin(near[out])])
                edges.append((int(link[j]), j))
                out[j] = False
                d = np.linalg.norm(at - at[j], axis=1)
                closer = out & (d < near)
                near[closer], link[closer] = d[closer], j
        for i, j in edges:
            # two points of a body at (nearly) one place: nothing to draw, and MuJoCo refuses the capsule
            if np.linalg.norm(xyz[i] - xyz[j]) > max(1e-9 * self.L, 2 * MIN_FROMTO):
                _sub(parent, "geom", class_="link", fromto=np.concatenate([xyz[i], xyz[j]]))

    def _world(self, wb: ET.Element) -> None:
        c, L = self.center, self.L
        _sub(wb, "light", name="key", directional="true", pos=c + np.array([0.5, -0.5, 2.0]) * L,
             dir=[-0.25, 0.25, -1.0])
        if self.model.dim == 2:
            _sub(wb, "camera", name="overview", pos=c + np.array([0, 0, 1.6 * L]), xyaxes="1 0 0 0 1 0")
        else:
            d = np.array([1.0, -1.0, 0.8]) / np.linalg.norm([1.0, -1.0, 0.8])
            x = np.cross([0, 0, 1.0], d)
            x /= np.linalg.norm(x)
            _sub(wb, "camera", name="overview", pos=c + 1.5 * L * d,
                 xyaxes=np.concatenate([x, np.cross(d, x)]))
        for _, pts in self.plan.ground_bodies:
            self._links(wb, pts, np.zeros(3))
        for p in self.points:
            if p in self.fixed:
                _sub(wb, "geom", class_="ground", pos=self.coords[p])
                _sub(wb, "site", name=self.site[p], pos=self.coords[p])
        for j, parent, _, pos in self.plan.axis_loops:
            if parent is None:
                _sub(wb, "site", name=self.axis_site[(j, "parent")], pos=pos)
        wheel = self.model.meta.get("wheel")
        if wheel is not None and self.plan.canonical.get(wheel["centre"]) is None:
            self._wheel(wb, np.zeros(3))

    def _wheel(self, parent: ET.Element, origin: np.ndarray) -> None:
        wheel = self.model.meta["wheel"]
        radius, width = self._wheel_size(wheel)
        ctr, ax = self.coords[wheel["centre"]], self.coords[wheel["axis_point"]]
        a = (ctr - ax) / np.linalg.norm(ctr - ax)  # spin axis, outboard
        _sub(parent, "geom", name=self.names.claim("geom", "wheel"), class_="wheel", size=[radius],
             fromto=np.concatenate([ctr - origin - a * width / 2, ctr - origin + a * width / 2]))

    def _body(self, parent_el: ET.Element, node: Node) -> None:
        parent_origin = node.parent.origin if node.parent is not None else np.zeros(3)
        bname = self.body_name[node]
        el = _sub(parent_el, "body", name=bname, pos=node.origin - parent_origin)
        el.append(_comment(f"attached: {node.attached}"))
        # a loop-closing pair's proxy holds no point: its inertia sits at its origin
        xyz = np.array([self.coords[p] for p in node.points]) if node.points else node.origin[None, :]
        ext = float(np.linalg.norm(xyz.max(axis=0) - xyz.min(axis=0)))
        rg = max(0.5 * ext, 0.05 * self.L)  # radius of gyration; a floor keeps tiny links compiling
        _sub(el, "inertial", pos=xyz.mean(axis=0) - node.origin, mass="1", diaginertia=[rg * rg] * 3)
        for j in node.joints:
            name = "drive" if j.role == "drive" else self.names.claim("joint", derived(node.name, j.role))
            # hinges about z (every planar joint) take the class axis
            z = j.axis is None or (j.kind == "hinge" and np.array_equal(j.axis, [0.0, 0.0, 1.0]))
            _sub(el, "joint", name=name, class_=j.kind, axis=None if z else j.axis,
                 ref=_f(j.ref) if _f(j.ref) != "0" else None)
        self._links(el, node.points, node.origin)
        offset = {p: self.coords[p] - node.origin for p in node.points}
        offset = {p: (o if np.any(o) else None) for p, o in offset.items()}  # no pos: the origin
        for p in node.points:
            _sub(el, "geom", class_="pin", pos=offset[p])
        if node.slider:
            _sub(el, "geom", class_="slider")
        for p in node.points:
            if self.plan.canonical[p] is node:
                _sub(el, "site", name=self.site[p], pos=offset[p])
            elif (p, node) in self.loop_site:
                _sub(el, "site", name=self.loop_site[(p, node)], pos=offset[p])
        for j, parent, child, pos in self.plan.axis_loops:
            for side, holder in (("parent", parent), ("child", child)):
                if holder is node:
                    _sub(el, "site", name=self.axis_site[(j, side)], pos=pos - node.origin)
        wheel = self.model.meta.get("wheel")
        if wheel is not None and self.plan.canonical.get(wheel["centre"]) is node:
            self._wheel(el, node.origin)
        for child in node.children:
            self._body(el, child)

    # -- equalities ----------------------------------------------------------------------------
    def _equality(self, root: ET.Element) -> None:
        eq = _sub(root, "equality")
        if self.model.meta.get("drive") is not None:
            _sub(eq, "joint", name="drive", joint1="drive", polycoef="0 0 0 0 0")
        for j, _, _, _ in self.plan.axis_loops:
            _sub(eq, "connect", name=self.names.claim("equality", derived("axis", j)),
                 site1=self.axis_site[(j, "child")], site2=self.axis_site[(j, "parent")])
        for p, node in self.plan.loops:
            _sub(eq, "connect", name=self.names.claim("equality", derived("loop", p, node.name)),
                 site1=self.loop_site[(p, node)], site2=self.site[p])
        for parts, body1, body2 in self.plan.welds:  # relpose from qpos0, the assembled pose
            _sub(eq, "weld", name=self.names.claim("equality", derived(*parts)),
                 body1=self.body_name[body1], body2=self.body_name[body2], anchor=body1.origin - body2.origin)
        for name, _, _ in self.plan.rods:
            # polycoef 0: hold the tendon at its length in this (assembled) file, i.e. the design length
            _sub(eq, "tendon", name=self.names.claim("equality", derived("rod", name)),
                 tendon1=self.tendon_name[name], polycoef="0 0 0 0 0")
