"""Declarative spec files (TOML, read with the standard library's ``tomllib``).

Every problem is raised as :class:`synth.core.errors.SpecError` naming the file, the field and what is
wrong; see ``README.md`` for a commented example and ``docs/spec.md`` for every field. Files are
read by :mod:`synth.spec.files` (regular files only, size and nesting capped); the sections that are
not solved are checked by :mod:`synth.spec.sections`, whose typed option readers are re-exported
here.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.constraints import KINDS
from ..core.errors import SpecError
from ..core.model import Model, check_name
from ..core.problem import Problem
from .files import check_tree, read_toml, safe_resolve
from .joints import expand_joints
from .options import (
    analysis_options,
    solver_continuation,
    solver_goal,
    solver_options,
    validate_options,
)
from .sections import check_sections
from .units import to_si

SECTIONS = {"mechanism", "points", "vectors", "design", "constraint", "body", "drive", "joint",
            "output", "wheel", "solver", "validate", "analysis"}
MECHANISM_KEYS = {"name", "dim", "precision_points", "description", "units"}
ENTITY_KEYS = {"fixed", "initial", "prescribed", "description"}
DESIGN_KEYS = {"value", "lower", "upper", "fixed", "from", "description", "value_deg", "lower_deg", "upper_deg"}
META_SECTIONS = ("body", "drive", "output", "wheel", "validate", "analysis")
CONSTRAINT_COMMON = ("kind", "weight", "label", "at", "tolerance")
MIN_LENGTH = 1e-12
#: Longest chain of ``from`` references (spec A takes a value from B, B from C, ...).
MAX_FROM_DEPTH = 32

__all__ = ["load_spec", "model_from_dict", "read_toml", "solver_options", "solver_goal",
           "solver_continuation", "validate_options", "analysis_options", "MAX_FROM_DEPTH"]


#: what ``from`` needs from the caller: the design of a referenced spec's model (and the spec's
#: name as written, for messages), or a SpecError saying why there is none. The loader solves
#: nothing itself: :func:`synth.synthesis.load_spec` passes synthesis' own.
StageSolver = Callable[[Model, str], dict[str, float]]


@dataclass
class _Load:
    """One top-level load: every spec reached through ``from`` is loaded and synthesised once,
    keyed by its resolved path (a fan-out of references costs one synthesis per file)."""

    solve_stage: StageSolver | None = None
    solved: dict[str, tuple[Model, dict[str, float]]] = field(default_factory=dict)


def _table(doc: dict, key: str, where: str) -> dict:
    v = doc.get(key, {})
    if not isinstance(v, dict):
        raise SpecError(where, f"expected a table, got {type(v).__name__}")
    return v


def _keys(d: dict, allowed: set[str], where: str) -> None:
    for k in d:
        if k not in allowed:
            raise SpecError(f"{where}.{k}", f"unknown field; allowed: {', '.join(sorted(allowed))}")


def load_spec(path: str | Path, _stack: tuple[str, ...] = (), _load: _Load | None = None, *,
              solve_stage: StageSolver | None = None) -> Model:
    """Build a :class:`Model` from a spec file (every section checked, nothing solved). A design
    variable ``from = "other.toml"`` takes the value ``solve_stage(other model)`` gives (the
    caller that synthesises passes it: :func:`synth.synthesis.load_spec`); without one such a
    spec is refused in one line."""
    if _load is None:
        _load = _Load(solve_stage)
    if not isinstance(path, (str, os.PathLike)):
        raise SpecError("file", f"expected a spec file path, got {path!r}")
    path = Path(path)
    try:
        doc = read_toml(path)
        return model_from_dict(doc, base=path.parent, stack=_stack + (str(safe_resolve(path)),),
                               _load=_load)
    except SpecError as e:
        raise (e if e.file else e.in_file(str(path))) from None
    except (RecursionError, OverflowError, MemoryError) as e:  # the last line of defence
        what = {RecursionError: "nested too deeply", OverflowError: "a number is too large"}
        raise SpecError("file", f"cannot be loaded: {what.get(type(e), 'out of memory')}",
                        str(path)) from None


def model_from_dict(doc: dict[str, Any], base: Path = Path("."),
                    stack: tuple[str, ...] = (), _load: _Load | None = None, *,
                    solve_stage: StageSolver | None = None) -> Model:
    """Build a :class:`Model` from a parsed spec (raises SpecError without a file name)."""
    load = _load if _load is not None else _Load(solve_stage)
    if not isinstance(doc, dict):
        raise SpecError("toml", "expected a table of sections")
    check_tree(doc)
    for k in doc:
        if k not in SECTIONS:
            raise SpecError(k or "\"\"", f"unknown section; known: {', '.join(sorted(SECTIONS))}")
    dim, pps, name, mech = _mechanism(doc)
    # [[joint]] pairs become the constraints they imply, before units: those convert like the rest
    doc, joints = expand_joints(doc)
    powers: dict[str, int] = {}
    doc = to_si(doc, powers)  # SI inside: a spec in mm is solved as the same spec in m (synth.spec.units)
    model = Model(dim, [str(p) for p in pps], name=name)
    if "units" in mech:
        # the numbers of the model are in metres once a unit is stated: meta["units"] labels them
        # (every report reads it), meta["spec_units"] keeps what the spec was written in
        model.meta["units"] = "m"
        model.meta["spec_units"] = mech["units"]
        # the length power of each design variable: outputs show the design in the spec's unit
        model.meta["design_length_power"] = powers
    _entities(model, doc)
    _design(model, doc, base, stack, load)
    _constraints(model, doc)
    model.meta["solver"] = dict(_table(doc, "solver", "solver"))
    for s in META_SECTIONS:
        if s in doc:
            model.meta[s] = doc[s]
    if joints:
        model.meta["joint"] = [d.as_meta() for d in joints]
    check_sections(model)  # every section fails at load time, not after the model is solved
    # bind every constraint now, so a bad reference fails at load time with its field name
    _check_contradictions(model, Problem.from_model(model))
    return model


def _mechanism(doc: dict[str, Any]) -> tuple[int, list, str, dict[str, Any]]:
    """``[mechanism]``: dim, precision points, name (and the table, for its units)."""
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
    for k in ("units", "description"):
        if k in mech and not isinstance(mech[k], str):
            raise SpecError(f"mechanism.{k}", f"expected a string, got {mech[k]!r}")
    check_name(name, "mechanism.name", "mechanism name")
    if "units" in mech:
        check_name(mech["units"], "mechanism.units", "unit")
    return dim, pps, name, mech


def _entities(model: Model, doc: dict[str, Any]) -> None:
    """``[points.*]`` and ``[vectors.*]``."""
    for section, vector in (("points", False), ("vectors", True)):
        for ename, body in _table(doc, section, section).items():
            where = f"{section}.{ename}"
            if not isinstance(body, dict):
                raise SpecError(where, f"expected a table, got {body!r}")
            _keys(body, ENTITY_KEYS, where)
            _description(body, where)
            add = model.vector if vector else model.point
            add(str(ename), fixed=body.get("fixed"), initial=body.get("initial"),
                prescribed=body.get("prescribed"), where=where)
    if not model.entities:
        raise SpecError("points", "the mechanism has no points")


def _design(model: Model, doc: dict[str, Any], base: Path, stack: tuple[str, ...], load: _Load) -> None:
    """``[design.*]``: each variable's value (or the value a ``from`` stage gives), bounds, fixed."""
    for dname, body in _table(doc, "design", "design").items():
        where = f"design.{dname}"
        if not isinstance(body, dict):
            body = {"value": body}
        _keys(body, DESIGN_KEYS, where)
        _description(body, where)
        body = _degrees(body, where)
        check_name(dname, where)
        if "from" in body:
            if "value" in body:
                raise SpecError(where, "give 'value' or 'from', not both")
            value = _value_from(body["from"], str(dname), base, stack, f"{where}.from", load)
        elif "value" in body:
            value = body["value"]
        else:
            raise SpecError(f"{where}.value", "missing")
        model.design_variable(str(dname), value, lower=body.get("lower"),
                              upper=body.get("upper"), fixed=body.get("fixed", False),
                              where=where)


def _constraints(model: Model, doc: dict[str, Any]) -> None:
    """``[[constraint]]``: each entry's kind and fields, labels unique, lengths positive."""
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
        label = c.pop("label", None)
        if label is not None:
            check_name(label, f"{where}.label", "label")
        label = label or ""
        at = c.pop("at", None)
        model.add(kind, weight=weight, label=label, at=at, tolerance=c.pop("tolerance", None), **c)
    first: dict[str, int] = {}
    for i, d in enumerate(model.constraints):
        if d.label in first:
            raise SpecError(f"constraint[{i}].label", f"label {d.label!r} is already used by "
                            f"constraint[{first[d.label]}]")
        first[d.label] = i
    _check_lengths(model)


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


def _degrees(body: dict, where: str) -> dict:
    """An angle design variable may be written in degrees (``value_deg``, ``lower_deg``,
    ``upper_deg``); inside it is in rad like every angle."""
    out = dict(body)
    for k in ("value", "lower", "upper"):
        if f"{k}_deg" in out:
            if k in out:
                raise SpecError(f"{where}.{k}_deg", f"give '{k}' (rad) or '{k}_deg', not both")
            v = out.pop(f"{k}_deg")
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > 1e12:
                raise SpecError(f"{where}.{k}_deg", f"expected a finite number of degrees, got {v!r}")
            out[k] = math.radians(v)
    return out


def _description(body: dict, where: str) -> None:
    if "description" in body and not isinstance(body["description"], str):
        raise SpecError(f"{where}.description", f"expected a string, got {body['description']!r}")


def _value_from(ref: Any, name: str, base: Path, stack: tuple[str, ...], where: str,
                load: _Load) -> float:
    """``from = "other.toml"`` takes the synthesised value of the same-named design variable.
    Each referenced spec is loaded and synthesised once per top-level load (``load``)."""
    if isinstance(ref, str):
        ref = {"spec": ref, "variable": name}
    if not isinstance(ref, dict) or not isinstance(ref.get("spec"), str) or not ref["spec"] \
            or not isinstance(ref.get("variable", name), str) or set(ref) - {"spec", "variable"}:
        raise SpecError(where, "expected a spec path or {spec = ..., variable = ...}")
    spec = ref["spec"]
    path = safe_resolve(base / spec)
    key = str(path)
    if key in stack:
        raise SpecError(where, f"circular reference to {path.name}")
    if key not in load.solved:
        try:
            os.stat(path)
        except FileNotFoundError:
            raise SpecError(where, f"spec {spec!r} not found") from None
        except (OSError, ValueError):
            pass  # a loop, a permission problem, a NUL, ...: the reader says which, in one line
        if len(stack) >= MAX_FROM_DEPTH:
            raise SpecError(where, f"'from' references nest deeper than {MAX_FROM_DEPTH} specs")
        if load.solve_stage is None:
            raise SpecError(where, f"takes a value from {spec}, which needs a synthesis: load this spec "
                            f"with natsynth.synth.load_spec (or pass solve_stage)")
        try:
            other = load_spec(path, stack, load)
        except SpecError as e:  # keep this file's field, say where inside the other spec it failed
            if e.field.endswith(".from") and e.problem.startswith("in "):
                raise SpecError(where, f"in {spec} → {e.problem[3:]}") from None  # a chain: one line
            raise SpecError(where, f"in {spec}: {e.field}: {e.problem}") from None
        try:
            load.solved[key] = (other, load.solve_stage(other, spec))
        except SpecError as e:  # the stage's own failure, under this file's field
            raise SpecError(where, e.problem) from None
    other, design = load.solved[key]
    var = str(ref.get("variable", name))
    if var not in other.design:
        raise SpecError(where, f"{spec} has no design variable {var!r}")
    return design[var]
