"""Declarative spec files (TOML, read with the standard library's ``tomllib``).

Every problem is raised as :class:`synth.errors.SpecError` naming the file, the field and what is
wrong; see ``README.md`` for a commented example and ``docs/spec.md`` for every field.
"""

from __future__ import annotations

import math

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]
from pathlib import Path
from typing import Any

from .constraints import KINDS
from .errors import SpecError
from .model import Model

SECTIONS = {"mechanism", "points", "vectors", "design", "constraint", "body", "drive",
            "output", "wheel", "solver", "validate", "analysis"}
MECHANISM_KEYS = {"name", "dim", "precision_points", "description", "units"}
ENTITY_KEYS = {"fixed", "initial", "prescribed", "description"}
DESIGN_KEYS = {"value", "lower", "upper", "fixed", "from", "description"}
SOLVER_KEYS = {"method", "max_iter", "step_fraction", "line_search_points", "cost_tol", "ftol",
               "xtol", "gtol", "tau", "continuation", "goal"}
META_SECTIONS = ("body", "drive", "output", "wheel", "validate", "analysis")
CONSTRAINT_COMMON = ("kind", "weight", "label", "at", "tolerance")
INT_SOLVER_KEYS = {"max_iter", "line_search_points"}
MIN_LENGTH = 1e-12


def _table(doc: dict, key: str, where: str) -> dict:
    v = doc.get(key, {})
    if not isinstance(v, dict):
        raise SpecError(where, f"expected a table, got {type(v).__name__}")
    return v


def _keys(d: dict, allowed: set[str], where: str) -> None:
    for k in d:
        if k not in allowed:
            raise SpecError(f"{where}.{k}", f"unknown field; allowed: {', '.join(sorted(allowed))}")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable, non-UTF-8 or malformed file is a SpecError."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise SpecError("file", f"cannot read: {e.strerror}", str(path)) from None
    if not raw.strip():
        raise SpecError("file", "is empty", str(path))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SpecError("file", f"is not UTF-8 (byte {e.start})", str(path)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SpecError("toml", f"syntax error: {e}", str(path)) from None


def load_spec(path: str | Path, _stack: tuple[str, ...] = ()) -> Model:
    """Build a :class:`Model` from a spec file."""
    path = Path(path)
    doc = read_toml(path)
    try:
        return model_from_dict(doc, base=path.parent, stack=_stack + (str(path.resolve()),))
    except SpecError as e:
        raise e.in_file(str(path)) from None


def model_from_dict(doc: dict[str, Any], base: Path = Path("."),
                    stack: tuple[str, ...] = ()) -> Model:
    """Build a :class:`Model` from a parsed spec (raises SpecError without a file name)."""
    for k in doc:
        if k not in SECTIONS:
            raise SpecError(k or "\"\"", f"unknown section; known: {', '.join(sorted(SECTIONS))}")
    if "mechanism" not in doc:
        raise SpecError("mechanism", "missing section")
    mech = _table(doc, "mechanism", "mechanism")
    _keys(mech, MECHANISM_KEYS, "mechanism")
    for k in ("dim", "precision_points"):
        if k not in mech:
            raise SpecError(f"mechanism.{k}", "missing")
    dim = mech["dim"]
    if isinstance(dim, bool) or not isinstance(dim, int):
        raise SpecError("mechanism.dim", f"expected 2 or 3, got {dim!r}")
    pps = mech["precision_points"]
    if not isinstance(pps, list) or not all(isinstance(p, (str, int)) and not isinstance(p, bool)
                                            for p in pps):
        raise SpecError("mechanism.precision_points", f"expected a list of names, got {pps!r}")
    name = mech.get("name", "mechanism")
    if not isinstance(name, str):
        raise SpecError("mechanism.name", f"expected a string, got {name!r}")
    model = Model(dim, [str(p) for p in pps], name=name)

    for section, vector in (("points", False), ("vectors", True)):
        for ename, body in _table(doc, section, section).items():
            where = f"{section}.{ename}"
            if not isinstance(body, dict):
                raise SpecError(where, f"expected a table, got {body!r}")
            _keys(body, ENTITY_KEYS, where)
            add = model.vector if vector else model.point
            add(str(ename), fixed=body.get("fixed"), initial=body.get("initial"),
                prescribed=body.get("prescribed"), where=where)
    if not model.entities:
        raise SpecError("points", "the mechanism has no points")

    for dname, body in _table(doc, "design", "design").items():
        where = f"design.{dname}"
        if not isinstance(body, dict):
            body = {"value": body}
        _keys(body, DESIGN_KEYS, where)
        if "from" in body:
            if "value" in body:
                raise SpecError(where, "give 'value' or 'from', not both")
            value = _value_from(body["from"], str(dname), base, stack, f"{where}.from")
        elif "value" in body:
            value = body["value"]
        else:
            raise SpecError(f"{where}.value", "missing")
        model.design_variable(str(dname), value, lower=body.get("lower"),
                              upper=body.get("upper"), fixed=body.get("fixed", False),
                              where=where)

    cons = doc.get("constraint", [])
    if not isinstance(cons, list):
        raise SpecError("constraint", "expected [[constraint]] entries")
    if not cons:
        raise SpecError("constraint", "the mechanism has no constraints")
    for i, c in enumerate(cons):
        where = f"constraint[{i}]"
        if not isinstance(c, dict):
            raise SpecError(where, "expected a table")
        c = dict(c)
        if "kind" not in c:
            raise SpecError(f"{where}.kind", "missing")
        kind = c.pop("kind")
        if not isinstance(kind, str):
            raise SpecError(f"{where}.kind", f"expected a string, got {kind!r}")
        # Model.add checks these too, but a field named like one of its parameters would clash
        if kind not in KINDS:
            raise SpecError(f"{where}.kind", f"unknown kind {kind!r}; known: {', '.join(KINDS)}")
        for f in c:
            if f not in KINDS[kind].fields and f not in CONSTRAINT_COMMON:
                raise SpecError(f"{where}.{f}", f"unknown field for kind {kind!r}; allowed: "
                                f"{', '.join(KINDS[kind].fields + CONSTRAINT_COMMON[1:])}")
        weight = c.pop("weight", 1.0)
        label = c.pop("label", "")
        if not isinstance(label, str):
            raise SpecError(f"{where}.label", f"expected a string, got {label!r}")
        at = c.pop("at", None)
        model.add(kind, weight=weight, label=label, at=at, tolerance=c.pop("tolerance", None), **c)
    first: dict[str, int] = {}
    for i, d in enumerate(model.constraints):
        if d.label in first:
            raise SpecError(f"constraint[{i}].label", f"label {d.label!r} is already used by "
                            f"constraint[{first[d.label]}]")
        first[d.label] = i
    _check_lengths(model)

    solver = _table(doc, "solver", "solver")
    _keys(solver, SOLVER_KEYS, "solver")
    model.meta["solver"] = dict(solver)
    solver_options(model)  # a bad option fails at load time, not after the model is solved
    for s in META_SECTIONS:
        if s in doc:
            model.meta[s] = doc[s]
    _check_meta(model)
    # bind every constraint now, so a bad reference fails at load time with its field name
    _check_contradictions(model, model.compile())
    return model


def _check_lengths(model: Model) -> None:
    """A length field (``KINDS[kind].lengths``) must be positive: a literal, or a design variable
    whose initial value is positive and whose bounds admit positive values."""
    for i, d in enumerate(model.constraints):
        for f in getattr(KINDS[d.kind], "lengths", ()):
            if f not in d.fields:
                continue
            v, where = d.fields[f], f"constraint[{i}].{f}"
            if isinstance(v, str) and v in model.design:
                dv = model.design[v]
                if dv.upper <= 0:
                    raise SpecError(where, f"design variable {v!r} has upper bound {dv.upper:g}: "
                                    "a length must be positive")
                if dv.value < MIN_LENGTH:
                    raise SpecError(where, f"design variable {v!r} starts at {dv.value:g} "
                                    f"(design.{v}.value): a length must be positive")
            elif isinstance(v, (int, float)) and not isinstance(v, bool) and v < MIN_LENGTH:
                raise SpecError(where, f"a length must be positive (at least {MIN_LENGTH:g}), "
                                f"got {v!r}")


def _check_contradictions(model: Model, problem: Any) -> None:
    """A constraint with only constant arguments is not an equation of the synthesis. With a
    prescribed entity among them it is a target consistency check (reported, not fatal); with
    only fixed points, literals and held design variables a violated one can never hold."""
    layout = problem.layout
    targets = {int(i) for name, e in model.entities.items() if e.kind == "prescribed"
               for i in layout.entity_index[name].ravel()}
    index_of = {d.label: i for i, d in enumerate(model.constraints)}
    z = problem.z(problem.x0)
    for inst in problem.checks:
        if any(targets.intersection(ix.ravel().tolist()) for ix in inst.index):
            continue
        args = [z[ix] for ix in inst.index]
        err = np.abs(inst.kind.compute_error(args))
        scale = 1.0 + max((float(np.abs(a).max()) for a in args if a.size), default=0.0)
        if err.size and not float(err.max()) <= 1e-9 * scale**2:
            i = index_of.get(inst.label)
            raise SpecError(f"constraint[{i}]" if i is not None else inst.label,
                            f"contradictory fixed values in {inst.label!r}: every argument of this "
                            f"{inst.kind.name} is a constant (fixed point, literal or held design "
                            f"variable) and its residual is {float(err.max()):.6g}, not 0")


def _value_from(ref: Any, name: str, base: Path, stack: tuple[str, ...], where: str) -> float:
    """``from = "other.toml"`` takes the synthesised value of the same-named design variable."""
    if isinstance(ref, str):
        ref = {"spec": ref, "variable": name}
    if not isinstance(ref, dict) or not isinstance(ref.get("spec"), str) or not ref["spec"] \
            or not isinstance(ref.get("variable", name), str) or set(ref) - {"spec", "variable"}:
        raise SpecError(where, "expected a spec path or {spec = ..., variable = ...}")
    path = (base / str(ref["spec"])).resolve()
    if str(path) in stack:
        raise SpecError(where, f"circular reference to {path.name}")
    if not path.exists():
        raise SpecError(where, f"spec {ref['spec']!r} not found")
    from .solve import synthesize  # deferred: spec loading must not depend on solvers otherwise

    try:
        other = load_spec(path, stack)
    except SpecError as e:  # keep this file's field, say where inside the other spec it failed
        raise SpecError(where, f"in {ref['spec']}: {e.field}: {e.problem}") from None
    var = str(ref.get("variable", name))
    if var not in other.design:
        raise SpecError(where, f"{ref['spec']} has no design variable {var!r}")
    res = synthesize(other, **solver_options(other))
    if not res.accepted:
        raise SpecError(where, f"synthesis of {ref['spec']} did not converge: {res.message}")
    return res.design[var]


def solver_options(model: Model) -> dict[str, Any]:
    """The ``[solver]`` section as keyword arguments of :func:`synth.solve.solve`."""
    opts = dict(model.meta.get("solver", {}))
    opts.pop("continuation", None)
    for k, v in opts.items():
        if k == "goal":
            if v not in ("exact", "least_squares"):
                raise SpecError("solver.goal", f"expected \"exact\" or \"least_squares\", got {v!r}")
        elif k == "method":
            if v not in ("gn", "lm", "trf", "motion"):
                raise SpecError("solver.method", f"expected gn, lm, trf or motion, got {v!r}")
        elif k in INT_SOLVER_KEYS:
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 10**9:
                raise SpecError(f"solver.{k}", f"expected a positive whole number, got {v!r}")
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v < 0:
            raise SpecError(f"solver.{k}", f"expected a non-negative number, got {v!r}")
    return opts


def _names(v: Any, where: str, model: Model, points_only: bool = True) -> list[str]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v:
        raise SpecError(where, f"expected point names, got {v!r}")
    for n in v:
        if not isinstance(n, str) or n not in model.entities:
            raise SpecError(where, f"unknown point {n!r}")
        if points_only and model.entities[n].vector:
            raise SpecError(where, f"{n!r} is a vector, expected a point")
    return v


def _name(v: Any, where: str, model: Model) -> str:
    """One point name (not a list)."""
    if not isinstance(v, str):
        raise SpecError(where, f"expected one point name, got {v!r}")
    return _names(v, where, model)[0]


def _number(d: dict, key: str, where: str, positive: bool = False) -> None:
    if key not in d:
        return
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or abs(v) > 1e12 or (positive and v <= 0):
        raise SpecError(where, f"expected a finite{' positive' if positive else ''} number, "
                        f"got {v!r}")


def _check_meta(model: Model) -> None:
    meta = model.meta
    bodies = meta.get("body", [])
    if not isinstance(bodies, list):
        raise SpecError("body", "expected [[body]] entries")
    seen = set()
    for i, b in enumerate(bodies):
        where = f"body[{i}]"
        if not isinstance(b, dict) or "name" not in b or "points" not in b:
            raise SpecError(where, "needs 'name' and 'points'")
        _keys(b, {"name", "points", "vectors", "description"}, where)
        if not isinstance(b["name"], str) or not b["name"]:
            raise SpecError(f"{where}.name", f"expected a name, got {b['name']!r}")
        if b["name"] in seen:
            raise SpecError(f"{where}.name", f"body {b['name']!r} is declared twice")
        seen.add(b["name"])
        pts = _names(b["points"], f"{where}.points", model)
        if len(pts) < 2:
            raise SpecError(f"{where}.points", "a body needs at least two points")
        if len(set(pts)) != len(pts):
            raise SpecError(f"{where}.points", "names a point twice")
        if "vectors" in b:
            for n in _names(b["vectors"], f"{where}.vectors", model, points_only=False):
                if not model.entities[n].vector:
                    raise SpecError(f"{where}.vectors", f"{n!r} is a point, expected a vector")
    drive = meta.get("drive")
    if drive is not None:
        if not isinstance(drive, dict):
            raise SpecError("drive", "expected a table")
        kind = drive.get("kind")
        if kind == "crank":
            _keys(drive, {"kind", "pivot", "point", "range_deg", "steps"}, "drive")
            for k in ("pivot", "point"):
                if k not in drive:
                    raise SpecError(f"drive.{k}", "missing")
                _name(drive[k], f"drive.{k}", model)
            if model.dim != 2:
                raise SpecError("drive.kind", "a crank drive needs a planar mechanism")
            if model.entities[drive["pivot"]].kind != "fixed":
                raise SpecError("drive.pivot", f"{drive['pivot']!r} must be a fixed point")
            if model.entities[drive["point"]].kind == "fixed":
                raise SpecError("drive.point", f"{drive['point']!r} is a fixed point: it cannot "
                                "be driven")
        elif kind == "coordinate":
            _keys(drive, {"kind", "point", "axis", "range", "steps"}, "drive")
            if "point" not in drive:
                raise SpecError("drive.point", "missing")
            _name(drive["point"], "drive.point", model)
            if model.entities[drive["point"]].kind == "fixed":
                raise SpecError("drive.point", f"{drive['point']!r} is a fixed point: it cannot "
                                "be driven")
            if drive.get("axis") not in ("x", "y", "z")[:model.dim]:
                raise SpecError("drive.axis", f"expected an axis, got {drive.get('axis')!r}")
        else:
            raise SpecError("drive.kind", f"expected 'crank' or 'coordinate', got {kind!r}")
        for k in ("range_deg", "range"):
            if k in drive:
                r = drive[k]
                if (not isinstance(r, list) or len(r) != 2
                        or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                   and math.isfinite(x) for x in r) or r[0] >= r[1]):
                    raise SpecError(f"drive.{k}", f"expected [low, high] with low < high, got {r!r}")
        steps = drive.get("steps", 1)
        if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= 10**6:
            raise SpecError("drive.steps", f"expected a positive whole number, got {steps!r}")
    outputs = meta.get("output", [])
    if not isinstance(outputs, list):
        raise SpecError("output", "expected [[output]] entries")
    names: set[str] = set()
    for i, o in enumerate(outputs):
        where = f"output[{i}]"
        if not isinstance(o, dict) or "name" not in o or "kind" not in o:
            raise SpecError(where, "needs 'name' and 'kind'")
        if not isinstance(o["name"], str) or not o["name"]:
            raise SpecError(f"{where}.name", f"expected a name, got {o['name']!r}")
        if o["name"] in names:
            raise SpecError(f"{where}.name", f"output {o['name']!r} is declared twice")
        names.add(o["name"])
        if o["kind"] == "point":
            _keys(o, {"name", "kind", "point"}, where)
            _name(o.get("point"), f"{where}.point", model)
        elif o["kind"] == "angle":
            _keys(o, {"name", "kind", "segment", "target_deg", "tolerance_deg"}, where)
            seg = _names(o.get("segment"), f"{where}.segment", model)
            if len(seg) != 2:
                raise SpecError(f"{where}.segment", "expected [from, to]")
            if seg[0] == seg[1]:
                raise SpecError(f"{where}.segment", f"segment {seg!r} has zero length")
            _number(o, "tolerance_deg", f"{where}.tolerance_deg", positive=True)
        else:
            raise SpecError(f"{where}.kind", f"expected 'point' or 'angle', got {o['kind']!r}")
    wheel = meta.get("wheel")
    if wheel is not None:
        if not isinstance(wheel, dict):
            raise SpecError("wheel", "expected a table")
        _keys(wheel, {"centre", "axis_point", "side", "radius", "width", "targets"}, "wheel")
        for k in ("centre", "axis_point"):
            if k not in wheel:
                raise SpecError(f"wheel.{k}", "missing")
            _name(wheel[k], f"wheel.{k}", model)
        if wheel["centre"] == wheel["axis_point"]:
            raise SpecError("wheel.axis_point", "is the wheel centre: the axis has zero length")
        if wheel.get("side", "left") not in ("left", "right"):
            raise SpecError("wheel.side", f"expected 'left' or 'right', got {wheel['side']!r}")
        for k in ("radius", "width"):
            _number(wheel, k, f"wheel.{k}", positive=True)
