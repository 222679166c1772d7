"""What the exporter accepts: a design, a pose and the export metadata, checked before any use.

A spec file has been checked by ``synth.spec.load`` already, but ``export_mjcf`` is also called with
hand-built :class:`~synth.core.model.Model` objects and with hand-edited result files. Every check here
turns what would be a KeyError, a numpy error or a NaN in the file into one :class:`ExportError`
line naming the entity or field.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from natsynth.synth.core.model import Model

from .errors import ExportError
from .text import quote

AXES = ("x", "y", "z")


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ExportError(f"{what}: expected a number, got {type(value).__name__} {quote(value, 40)}")
    v = float(value)
    if not math.isfinite(v):
        raise ExportError(f"{what}: must be finite, got {v!r}")
    return v


def full_design(model: Model, design: dict[str, Any]) -> dict[str, float]:
    """Every design variable's value (length unit, rad, ...): ``design`` for the free variables, which
    it must all give; a held (``fixed``) variable it leaves out takes the model's value."""
    if not isinstance(design, dict):
        raise ExportError(f"design: expected a mapping of design variables to numbers, got "
                          f"{type(design).__name__}")
    unknown = [k for k in design if k not in model.design]
    if unknown:
        raise ExportError(f"design variable {quote(unknown[0])} is not in mechanism {quote(model.name)} "
                          f"(a result of another spec?)")
    missing = [k for k, v in model.design.items() if not v.fixed and k not in design]
    if missing:
        raise ExportError(f"design variable {quote(missing[0])} has no value"
                          + (f" (nor {len(missing) - 1} more)" if len(missing) > 1 else ""))
    out = {k: _number(v.value, f"design variable {quote(k)} (model value)") for k, v in model.design.items()
           if k not in design}
    out.update({k: _number(v, f"design variable {quote(k)}") for k, v in design.items()})
    return out


def point_coords(model: Model, design: dict[str, float], pose: dict[str, Any]) -> dict[str, np.ndarray]:
    """World coordinates (3,) of every point; fixed points from the pose, else from their values."""
    if not isinstance(pose, dict):
        raise ExportError(f"pose: expected a mapping of point names to coordinates, got {type(pose).__name__}")
    out: dict[str, np.ndarray] = {}
    for name, e in model.entities.items():
        if e.vector:
            continue
        given = pose.get(name)
        if given is not None:
            c = _coords(given, model.dim, f"point {quote(name)}")
        elif e.kind == "fixed":
            c = _coords([design[v] if isinstance(v, str) and v in design else v for v in e.value], model.dim,
                        f"fixed point {quote(name)}")
        else:
            raise ExportError(f"the pose has no coordinates for point {quote(name)}")
        out[name] = np.concatenate([c, np.zeros(3 - model.dim)])
    return out


COORD_LIMIT = 1e12  # |coordinate| accepted (the spec loader's bound): beyond it L² of the inertias overflows


def _coords(value: Any, dim: int, what: str) -> np.ndarray:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or len(value) != dim:
        raise ExportError(f"{what}: expected {dim} finite coordinates, got {quote(value, 60)}")
    c = np.array([_number(v, f"{what} coordinate {i}") for i, v in enumerate(value)])
    if np.abs(c).max(initial=0.0) > COORD_LIMIT:
        raise ExportError(f"{what}: coordinates {c.tolist()} are out of range (|x| > {COORD_LIMIT:g})")
    return c


def check_options(drive_range: Any, pose_correction: Any) -> tuple[tuple[float, float] | None, float | None]:
    """The numeric keyword arguments of ``export_mjcf``: finite, and a correction that is not negative."""
    if pose_correction is not None and _number(pose_correction, "pose_correction") < 0:
        raise ExportError(f"pose_correction: must not be negative, got {pose_correction!r}")
    correction = None if pose_correction is None else float(pose_correction)
    if drive_range is None:
        return None, correction
    if not isinstance(drive_range, (list, tuple, np.ndarray)) or len(drive_range) != 2:
        raise ExportError(f"drive_range: expected (low, high), got {quote(drive_range, 60)}")
    return (_number(drive_range[0], "drive_range low"), _number(drive_range[1], "drive_range high")), correction


def check_pose_entities(model: Model, pose: dict[str, Any]) -> None:
    """Assembly needs every moving entity (points and vectors) in the pose, finite."""
    for name, e in model.entities.items():
        if e.kind == "fixed":
            continue
        if name not in pose:
            raise ExportError(f"the pose has no coordinates for {'vector' if e.vector else 'point'} "
                              f"{quote(name)}")
        if e.vector:
            _coords(pose[name], model.dim, f"vector {quote(name)}")


def check_body_extent(model: Model, coords: dict[str, np.ndarray], min_length: float) -> None:
    """A ``[[body]]`` whose points all lie at one place in the pose has no length: no capsule to draw,
    no axis or lever for a joint to act on. Named as one line rather than a file MuJoCo refuses."""
    for b in model.meta.get("body", []) if isinstance(model.meta, dict) else []:
        pts = [p for p in b.get("points", []) if p in coords]
        if len(pts) < 2:
            continue
        at = np.array([coords[p] for p in pts], float)
        span = np.linalg.norm(at[:, None, :] - at[None, :, :], axis=-1)
        if span.max() <= min_length:
            i, j = np.unravel_index(int(np.argmax(span)), span.shape) if span.max() > 0 else (0, 1)
            names = " and ".join(quote(pts[k]) for k in sorted({int(i), int(j)}))
            more = f" (all {len(pts)} of its points)" if len(pts) > 2 else ""
            raise ExportError(f"[[body]] {quote(b.get('name', '?'))}: points {names}{more} coincide in the pose "
                              f"({span.max():.3g} apart), so the body has no length for MuJoCo to hold: "
                              "place them apart, or make it one point")


def check_meta(model: Model) -> None:
    """The export metadata (``model.meta``: body, drive, output, wheel) refers to points that exist and
    has the shape the writer reads."""
    if not model.entities:
        raise ExportError(f"mechanism {quote(model.name)} has no points: nothing to export")
    points = {n for n, e in model.entities.items() if not e.vector}
    if not points:
        raise ExportError(f"mechanism {quote(model.name)} has only vectors, no points: nothing to export")
    meta = model.meta if isinstance(model.meta, dict) else {}

    def point(v: Any, where: str) -> None:
        if not isinstance(v, str) or v not in points:
            raise ExportError(f"{where}: {quote(v)} is not a point of the mechanism")

    bodies = meta.get("body", [])
    if not isinstance(bodies, list):
        raise ExportError("body: expected a list of [[body]] tables")
    seen: set[str] = set()
    for i, b in enumerate(bodies):
        if not isinstance(b, dict) or not isinstance(b.get("name"), str) or not b["name"] \
                or not isinstance(b.get("points"), list):
            raise ExportError(f"body[{i}]: needs a 'name' and a list of 'points'")
        if b["name"] in seen:
            raise ExportError(f"body[{i}].name: body {quote(b['name'])} is declared twice")
        seen.add(b["name"])
        for p in b["points"]:
            if not isinstance(p, str) or p not in model.entities:
                raise ExportError(f"body {quote(b['name'])}.points: {quote(p)} is not an entity of the mechanism")
        if not all(isinstance(v, str) and v in model.entities for v in b.get("vectors", [])):
            raise ExportError(f"body {quote(b['name'])}.vectors: names an unknown entity")
    drive = meta.get("drive")
    if drive is not None:
        if not isinstance(drive, dict) or drive.get("kind") not in ("crank", "coordinate", "revolute", "prismatic"):
            raise ExportError(f"drive.kind: expected 'crank', 'coordinate', 'revolute' or 'prismatic', got "
                              f"{quote(drive.get('kind') if isinstance(drive, dict) else drive)}")
        point(drive.get("point"), "drive.point")
        if drive["kind"] in ("crank", "revolute", "prismatic"):
            point(drive.get("pivot"), "drive.pivot")
            if drive["kind"] != "crank" and not any(j.get("name") == drive.get("joint") for j in meta.get("joint", [])):
                raise ExportError(f"drive.joint: {quote(drive.get('joint'))} is not a declared joint")
        elif drive.get("axis") not in AXES[:model.dim]:
            raise ExportError(f"drive.axis: expected one of {', '.join(AXES[:model.dim])}, "
                              f"got {quote(drive.get('axis'))}")
        for key in ("range_deg", "range"):
            r = drive.get(key)
            if r is not None and (not isinstance(r, (list, tuple)) or len(r) != 2):
                raise ExportError(f"drive.{key}: expected [low, high], got {quote(r, 40)}")
            if r is not None:
                for x in r:
                    _number(x, f"drive.{key}")
    outputs = meta.get("output", [])
    if not isinstance(outputs, list):
        raise ExportError("output: expected a list of [[output]] tables")
    for i, o in enumerate(outputs):
        if not isinstance(o, dict) or not isinstance(o.get("name"), str) or o.get("kind") not in ("point", "angle"):
            raise ExportError(f"output[{i}]: needs a 'name' and a kind 'point' or 'angle'")
        if o["kind"] == "point":
            point(o.get("point"), f"output {quote(o['name'])}.point")
        else:
            seg = o.get("segment")
            if not isinstance(seg, (list, tuple)) or len(seg) != 2:
                raise ExportError(f"output {quote(o['name'])}.segment: expected [from, to]")
            for p in seg:
                point(p, f"output {quote(o['name'])}.segment")
    wheel = meta.get("wheel")
    if wheel is not None:
        if not isinstance(wheel, dict):
            raise ExportError("wheel: expected a table")
        point(wheel.get("centre"), "wheel.centre")
        point(wheel.get("axis_point"), "wheel.axis_point")
        for key in ("radius", "width"):
            if key in wheel and _number(wheel[key], f"wheel.{key}") <= 0:
                raise ExportError(f"wheel.{key}: must be positive, got {wheel[key]!r}")
        if not isinstance(wheel.get("side", "left"), str):
            raise ExportError(f"wheel.side: expected 'left' or 'right', got {quote(wheel['side'])}")
