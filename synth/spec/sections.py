"""Schemas of the spec sections that synthesis itself does not solve: ``[drive]``, ``[[body]]``,
``[[output]]``, ``[wheel]``, and (through :mod:`synth.spec.options`) ``[solver]``, ``[validate]``,
``[analysis]``.

Each is checked when the spec loads (:func:`check_sections`), before anything is solved, so a typo
or an out-of-range count is one line and exit status 2 instead of a traceback after minutes of
work. Every key, type, default and bound is listed in ``docs/spec.md``.
"""

from __future__ import annotations

from typing import Any

from ..core.errors import SpecError
from ..core.model import Model, check_name
from .checks import as_table, check_keys, model_size, number, pair, point_name, point_names
from .options import analysis_options, check_solver, solver_continuation, validate_options

#: The name of the drive's curve beside the points' paths in a sweep (natsynth.figures): no point
#: and no angle output of a spec with a [drive] may take it.
DRIVE_CURVE = "drive"
#: Crank drive range ends, degrees (ten turns each way).
MAX_CRANK_DEG = 3600.0
#: Coordinate drive range ends: at most this many times the mechanism's size.
MAX_RANGE_SIZES = 1000.0


# -- [drive], [[body]], [[output]], [wheel] -------------------------------------------------------
def _check_bodies(model: Model) -> None:
    bodies = model.meta.get("body", [])
    if not isinstance(bodies, list):
        raise SpecError("body", "expected [[body]] entries")
    seen = set()
    # the child of a sliding pair may be one point (a slider block carrying a pin)
    from .joints import JOINTS

    blocks = {j["child"] for j in model.meta.get("joint", []) if JOINTS[j["kind"]].one_point_child}
    for i, b in enumerate(bodies):
        where = f"body[{i}]"
        if not isinstance(b, dict) or "name" not in b or "points" not in b:
            raise SpecError(where, "needs 'name' and 'points'")
        check_keys(b, {"name", "points", "vectors", "description"}, where)
        check_name(b["name"], f"{where}.name", "body name")
        if b["name"] in seen:
            raise SpecError(f"{where}.name", f"body {b['name']!r} is declared twice")
        seen.add(b["name"])
        pts = point_names(b["points"], f"{where}.points", model)
        if len(pts) < (1 if b["name"] in blocks else 2):
            raise SpecError(f"{where}.points", "a body needs at least two points")
        if b["name"] == "ground":
            raise SpecError(f"{where}.name", "'ground' names the fixed frame (of [[joint]] bodies); pick "
                            "another body name")
        if len(set(pts)) != len(pts):
            raise SpecError(f"{where}.points", "names a point twice")
        if "vectors" in b:
            for n in point_names(b["vectors"], f"{where}.vectors", model, points_only=False):
                if not model.entities[n].vector:
                    raise SpecError(f"{where}.vectors", f"{n!r} is a point, expected a vector")


def _check_drive(model: Model) -> None:
    drive = model.meta.get("drive")
    if drive is None:
        return
    as_table(drive, "drive")
    kind = drive.get("kind")
    if kind in ("revolute", "prismatic"):  # resolved from [drive] kind = "joint" (synth.spec.joints)
        if kind == "revolute":
            check_keys(drive, {"kind", "joint", "pivot", "point", "vector", "reference", "range_deg"}, "drive")
            if "range_deg" in drive:
                pair(drive["range_deg"], "drive.range_deg", -MAX_CRANK_DEG, MAX_CRANK_DEG)
        else:
            check_keys(drive, {"kind", "joint", "pivot", "point", "vector", "range"}, "drive")
            if "range" in drive:
                lim = MAX_RANGE_SIZES * model_size(model)
                pair(drive["range"], "drive.range", -lim, lim)
        if "joint" not in drive:
            raise SpecError("drive.kind", f"a {kind} drive is written [drive] kind = \"joint\", joint = NAME")
    elif kind == "crank":
        check_keys(drive, {"kind", "pivot", "point", "range_deg", "joint"}, "drive")
        for k in ("pivot", "point"):
            if k not in drive:
                raise SpecError(f"drive.{k}", "missing")
            point_name(drive[k], f"drive.{k}", model)
        if model.dim != 2:
            raise SpecError("drive.kind", "a crank drive needs a planar mechanism; in space declare a revolute "
                            "[[joint]] (with a reference) and drive it: [drive] kind = \"joint\", joint = NAME")
        if model.entities[drive["pivot"]].kind != "fixed":
            raise SpecError("drive.pivot", f"{drive['pivot']!r} must be a fixed point")
        if drive["pivot"] == drive["point"]:
            raise SpecError("drive.point", "is the pivot: the crank has zero length")
        if "range_deg" in drive:
            pair(drive["range_deg"], "drive.range_deg", -MAX_CRANK_DEG, MAX_CRANK_DEG)
    elif kind == "coordinate":
        check_keys(drive, {"kind", "point", "axis", "range"}, "drive")
        if "point" not in drive:
            raise SpecError("drive.point", "missing")
        point_name(drive["point"], "drive.point", model)
        if drive.get("axis") not in ("x", "y", "z")[:model.dim]:
            raise SpecError("drive.axis", f"expected an axis, got {drive.get('axis')!r}")
        if "range" in drive:
            lim = MAX_RANGE_SIZES * model_size(model)
            try:
                pair(drive["range"], "drive.range", -lim, lim)
            except SpecError as e:
                raise SpecError(e.field, f"{e.problem} (the bound is {MAX_RANGE_SIZES:g} × the "
                                f"mechanism size {lim / MAX_RANGE_SIZES:g})") from None
    else:
        raise SpecError("drive.kind", f"expected 'crank', 'coordinate' or 'joint', got {kind!r}")
    if model.entities[drive["point"]].kind == "fixed":
        raise SpecError("drive.point", f"{drive['point']!r} is a fixed point: it cannot be driven")


def _check_outputs(model: Model) -> None:
    outputs = model.meta.get("output", [])
    if not isinstance(outputs, list):
        raise SpecError("output", "expected [[output]] entries")
    names: set[str] = set()
    for i, o in enumerate(outputs):
        where = f"output[{i}]"
        if not isinstance(o, dict) or "name" not in o or "kind" not in o:
            raise SpecError(where, "needs 'name' and 'kind'")
        check_name(o["name"], f"{where}.name", "output name")
        if o.get("kind") == "angle" and (o["name"] == DRIVE_CURVE or o["name"] in model.entities):
            # natsynth run keeps the drive, every point's path and every angle in one table of
            # curves by name: an angle named like the drive or a point would overwrite it
            raise SpecError(f"{where}.name", f"{o['name']!r} names "
                            + ("the drive's curve" if o["name"] == DRIVE_CURVE else "a point")
                            + "; an angle output needs a name of its own")
        if o["name"] in names:
            raise SpecError(f"{where}.name", f"output {o['name']!r} is declared twice")
        names.add(o["name"])
        if o["kind"] == "point":
            check_keys(o, {"name", "kind", "point"}, where)
            point_name(o.get("point"), f"{where}.point", model)
        elif o["kind"] == "angle":
            for k in ("target_deg", "tolerance_deg"):
                # an output curve has no input value at which a target could be measured: the
                # requirement per precision point is an angle2d row, which the run checks
                if k in o:
                    raise SpecError(f"{where}.{k}", "an [[output]] is a curve with no input value to be "
                                    "checked at: prescribe the output per precision point with an angle2d "
                                    "constraint (angle_deg = {pp = ...}, tolerance = ...)")
            check_keys(o, {"name", "kind", "segment", "joint"}, where)
            if "joint" in o:
                _joint_output(model, o, where)
                continue
            seg = point_names(o.get("segment"), f"{where}.segment", model)
            if len(seg) != 2:
                raise SpecError(f"{where}.segment", "expected [from, to]")
            if seg[0] == seg[1]:
                raise SpecError(f"{where}.segment", f"segment {seg!r} has zero length")
        else:
            raise SpecError(f"{where}.kind", f"expected 'point' or 'angle', got {o['kind']!r}")


def _joint_output(model: Model, o: dict, where: str) -> None:
    """``[[output]] kind = "angle", joint = NAME``: a revolute's angle, resolved here into the
    segment pivot → arm and, in space, the fixed axis and reference it is measured about (what the
    exporter writes and validate measures from MuJoCo's sites)."""
    j = next((j for j in model.meta.get("joint", []) if j["name"] == o["joint"]), None)
    if j is None or j["kind"] != "revolute":
        raise SpecError(f"{where}.joint", f"expected the name of a revolute [[joint]], got {o['joint']!r}")
    seg = [j["point"], j["arms"][0]]
    if o.setdefault("segment", seg) != seg:  # (a model checked again keeps its resolved segment)
        raise SpecError(f"{where}.joint", "give 'segment' or 'joint', not both")
    if model.dim == 3:
        if j.get("reference") is None:
            raise SpecError(f"{where}.joint", f"joint {j['name']!r} has no 'reference' to measure its angle from")
        for k, v in (("axis", j["axis"]), ("reference", j["reference"])):
            e = model.entities[v]
            if e.kind != "fixed" or not all(isinstance(x, (int, float)) for x in e.value):
                raise SpecError(f"{where}.joint", f"joint {j['name']!r}'s {k} {v!r} moves (or is designed): an "
                                "output angle is measured about a fixed axis from a fixed reference")
            u = [float(x) for x in e.value]
            n = sum(x * x for x in u) ** 0.5
            o[k] = [x / n for x in u]


def _check_wheel(model: Model) -> None:
    wheel = model.meta.get("wheel")
    if wheel is None:
        return
    as_table(wheel, "wheel")
    check_keys(wheel, {"centre", "axis_point", "side", "radius", "width"}, "wheel")
    if model.dim != 3:
        raise SpecError("wheel", "a wheel needs a spatial mechanism (dim = 3)")
    for k in ("centre", "axis_point"):
        if k not in wheel:
            raise SpecError(f"wheel.{k}", "missing")
        point_name(wheel[k], f"wheel.{k}", model)
    if wheel["centre"] == wheel["axis_point"]:
        raise SpecError("wheel.axis_point", "is the wheel centre: the axis has zero length")
    if wheel.get("side", "left") not in ("left", "right"):
        raise SpecError("wheel.side", f"expected 'left' or 'right', got {wheel['side']!r}")
    for k in ("radius", "width"):
        if k in wheel:
            number(wheel[k], f"wheel.{k}", lo=0.0, lo_open=True)


def _check_motion_strategy(model: Model, analysis: dict[str, Any]) -> None:
    """The motion strategy sweeps the wheel travel: its switches need a coordinate drive and a wheel."""
    switches = [("analysis.start", analysis["start"] == "kinematic"),
                ("analysis.motion_check", analysis["motion_check"]),
                ("analysis.poses", analysis["poses"] == "analysis"),
                ("solver.continuation", solver_continuation(model))]
    for where, on in switches:
        if on:
            if (model.meta.get("drive") or {}).get("kind") != "coordinate":
                raise SpecError(where, "switches on the motion strategy, which needs a 'coordinate' "
                                "[drive] (the wheel-centre height)")
            if "wheel" not in model.meta:
                raise SpecError(where, "switches on the motion strategy, which needs a [wheel] "
                                "(centre, axis_point)")


def check_sections(model: Model) -> None:
    """Check every non-solving section of ``model.meta``; raises SpecError (no file name)."""
    check_solver(model)
    _check_bodies(model)
    if "drive" in model.meta and DRIVE_CURVE in model.entities:
        kind = "vectors" if model.entities[DRIVE_CURVE].vector else "points"
        raise SpecError(f"{kind}.{DRIVE_CURVE}", f"{DRIVE_CURVE!r} names the drive's curve of the sweep (its "
                        f"{DRIVE_CURVE}_deg / {DRIVE_CURVE}_mm column); pick another point name")
    _check_drive(model)
    _check_outputs(model)
    _check_wheel(model)
    validate_options(model)
    _check_motion_strategy(model, analysis_options(model))
