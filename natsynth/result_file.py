"""Reading a ``result.json`` for ``natsynth export``: every field checked before it is used.

A result file may be hand-edited, truncated, from an unsolved run or from an older natsynth, so
nothing in it is trusted: the spec path, the design, the coordinates of every precision point
and the outcome are checked, each failure one line naming the file and the field (exit 2). A
well-formed file whose outcome is ``not_solved`` is a verdict, not a malformed input: exit 1
unless the caller allows it.

Outcome schema (``synth`` writes it): ``"solved": bool``, ``"goal": "exact" | "least_squares"``,
``"outcome": "solved" | "least_squares_minimum" | "not_solved"``, ``"stop_reason": str``.
A perturbed result (``result.perturbed.json``: a ``"perturbation": {variable: change}`` object)
is exported whatever its outcome, since a perturbed design is off the synthesis on purpose, and
the export says it is perturbed.

Backward compatibility: a file of the older schema (a boolean ``"converged"`` and no
``"outcome"``) is accepted as solved only when ``converged`` is true *and* ``objective.final`` is
a finite number, and the export says it is a legacy file; ``converged: false`` is not solved.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from natsynth.base import files
from natsynth.errors import CLIError

#: Largest result file read: a 5,000-precision-point result is ~2 MB.
MAX_RESULT_BYTES = 16 * 2**20
OUTCOMES = ("solved", "least_squares_minimum", "not_solved")
EXPORTABLE = ("solved", "least_squares_minimum")
GOALS = ("exact", "least_squares")


@dataclass
class LoadedResult:
    """A checked result file: the model of its spec and the values to export."""

    model: Any
    design: dict[str, float]
    coordinates: dict[str, dict[str, list[float]]]
    outcome: str
    spec: Path
    notes: list[str] = field(default_factory=list)
    perturbation: dict[str, float] | None = None


def check_regular_file(path: str | os.PathLike, max_bytes: int, what: str) -> None:
    """CLIError (exit 2) unless ``path`` is a readable regular file of at most ``max_bytes``
    (:mod:`natsynth.base.files`, the one reader: a FIFO would block forever and ``/dev/zero`` would be
    read until memory runs out)."""
    try:
        files.check_regular_file(path, max_bytes)
    except files.FileRefused as e:
        raise CLIError(f"{what}: {e}") from None


def _read_json(path: str) -> Any:
    try:
        text = files.read_text(path, MAX_RESULT_BYTES, bom=True)
    except files.FileRefused as e:
        raise CLIError(f"{path}: {e}") from None
    if not text.strip():
        raise CLIError(f"{path}: empty file (not a natsynth result)")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise CLIError(f"{path}: not valid JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
    except (ValueError, RecursionError) as e:   # a 5,000-digit integer, 100,000-deep nesting
        raise CLIError(f"{path}: not a usable JSON document: {str(e).splitlines()[0][:120]}") from None


def _number(path: str, where: str, v: Any) -> float:
    """A finite float from a JSON number (bools, strings and nulls are refused)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise CLIError(f"{path}: {where}: expected a number, got {_show(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise CLIError(f"{path}: {where}: number too large") from None
    if not math.isfinite(x):
        raise CLIError(f"{path}: {where}: {x} is not finite")
    return x


def _show(v: Any) -> str:
    s = json.dumps(v, allow_nan=True) if isinstance(v, (str, int, float, bool, type(None))) else type(v).__name__
    return s if len(s) <= 40 else s[:37] + "..."


def _outcome(path: str, d: dict) -> tuple[str, list[str]]:
    """(outcome, notes) of the file, or CLIError (exit 2) when the outcome fields are malformed."""
    notes: list[str] = []
    if "solved" in d and not isinstance(d["solved"], bool):
        raise CLIError(f"{path}: solved: expected true or false, got {_show(d['solved'])}")
    if "goal" in d and d["goal"] not in GOALS:
        raise CLIError(f"{path}: goal: expected one of {', '.join(GOALS)}, got {_show(d['goal'])}")
    if "stop_reason" in d and not isinstance(d["stop_reason"], str):
        raise CLIError(f"{path}: stop_reason: expected a string, got {_show(d['stop_reason'])}")
    if "outcome" in d:
        out = d["outcome"]
        if out not in OUTCOMES:
            raise CLIError(f"{path}: outcome: expected one of {', '.join(OUTCOMES)}, got {_show(out)}")
        if "solved" in d and d["solved"] != (out == "solved"):
            raise CLIError(f"{path}: solved: {str(d['solved']).lower()} contradicts outcome {out!r}")
        if out == "least_squares_minimum" and d.get("goal", "least_squares") != "least_squares":
            raise CLIError(f"{path}: outcome: least_squares_minimum but goal is {d['goal']!r}")
        return out, notes
    if "solved" in d or "goal" in d:
        raise CLIError(f"{path}: outcome: missing (the file has 'solved'/'goal' but no outcome)")
    if "converged" not in d:
        raise CLIError(f"{path}: outcome: missing (not a natsynth result file?)")
    conv = d["converged"]
    if not isinstance(conv, bool):
        raise CLIError(f"{path}: converged: expected true or false, got {_show(conv)}")
    if not conv:
        return "not_solved", notes
    # the old flag also counted stationary / small-step stops, so it is believed only with a finite cost
    obj = d.get("objective")
    final = obj.get("final") if isinstance(obj, dict) else None
    if isinstance(final, bool) or not isinstance(final, (int, float)) or not math.isfinite(float(final)):
        raise CLIError(f"{path}: objective.final: missing or not finite in a legacy result "
                       "(converged: true, no outcome); re-run natsynth synthesize")
    notes.append(f"legacy result file (converged: true, no outcome; objective.final {float(final):.3g}): "
                 "taken as solved; re-run natsynth synthesize for the solved/outcome verdict")
    return "solved", notes


def _spec_path(path: str, d: dict) -> Path:
    sp = d.get("spec")
    if not isinstance(sp, str) or not sp.strip():
        raise CLIError(f"{path}: spec: expected the path of the spec file, got {_show(sp)}")
    if "\x00" in sp:
        raise CLIError(f"{path}: spec: the path contains a NUL character")
    p = Path(sp)
    if not p.is_absolute() and not p.exists():
        p = Path(path).resolve().parent / p      # relative to the result file, as a last resort
    check_regular_file(p, MAX_RESULT_BYTES, f"{path}: spec: {sp!r}")
    return p


def _design(path: str, d: dict, model) -> dict[str, float]:
    des = d.get("design")
    if not isinstance(des, dict):
        raise CLIError(f"{path}: design: expected an object of design variables, got {_show(des)}")
    want = list(model.design)
    unknown = [k for k in des if k not in model.design]
    if unknown:
        raise CLIError(f"{path}: design.{unknown[0]}: not a design variable of the spec "
                       f"(it has {', '.join(want) or 'none'})")
    missing = [k for k in want if k not in des]
    if missing:
        raise CLIError(f"{path}: design.{missing[0]}: missing (every design variable of the spec is needed)")
    return {k: _number(path, f"design.{k}", des[k]) for k in want}


def _coordinates(path: str, d: dict, model) -> dict[str, dict[str, list[float]]]:
    co = d.get("coordinates")
    if not isinstance(co, dict):
        raise CLIError(f"{path}: coordinates: expected an object per precision point, got {_show(co)}")
    pps = [str(p) for p in model.precision_points]
    extra = [k for k in co if k not in pps]
    if extra:
        raise CLIError(f"{path}: coordinates.{extra[0]}: not a precision point of the spec ({', '.join(pps)})")
    out: dict[str, dict[str, list[float]]] = {}
    for pp in pps:
        if pp not in co:
            raise CLIError(f"{path}: coordinates.{pp}: missing precision point")
        ents = co[pp]
        if not isinstance(ents, dict):
            raise CLIError(f"{path}: coordinates.{pp}: expected an object of entities, got {_show(ents)}")
        unknown = [k for k in ents if k not in model.entities]
        if unknown:
            raise CLIError(f"{path}: coordinates.{pp}.{unknown[0]}: not an entity of the spec")
        pose: dict[str, list[float]] = {}
        for name in model.entities:
            where = f"coordinates.{pp}.{name}"
            if name not in ents:
                raise CLIError(f"{path}: {where}: missing")
            v = ents[name]
            if not isinstance(v, list) or len(v) != model.dim:
                got = f"{len(v)} values" if isinstance(v, list) else _show(v)
                raise CLIError(f"{path}: {where}: expected {model.dim} coordinates, got {got}")
            pose[name] = [_number(path, f"{where}[{i}]", x) for i, x in enumerate(v)]
        out[pp] = pose
    return out


def _perturbation(path: str, d: dict, model) -> dict[str, float] | None:
    if "perturbation" not in d:
        return None
    pt = d["perturbation"]
    if not isinstance(pt, dict) or not pt:
        raise CLIError(f"{path}: perturbation: expected an object NAME: change, got {_show(pt)}")
    for k in pt:
        if k not in model.design:
            raise CLIError(f"{path}: perturbation.{k}: not a design variable of the spec")
    return {k: _number(path, f"perturbation.{k}", v) for k, v in pt.items()}


def load_result_file(path: str, allow_unsolved: bool = False) -> LoadedResult:
    """The checked content of a result JSON (see the module docstring).

    Raises
    ------
    CLIError
        Exit 2 for a malformed file (one line naming the field); exit 1 for a well-formed result
        that is not solved, unless ``allow_unsolved`` (then a WARNING note instead).
    """
    from natsynth.synth.core.errors import SpecError
    from natsynth.synth.spec.units import result_to_si
    from natsynth.synth.synthesis import load_spec

    d = _read_json(path)
    if not isinstance(d, dict):
        raise CLIError(f"{path}: expected a JSON object (a natsynth result), got {type(d).__name__}")
    outcome, notes = _outcome(path, d)
    spec = _spec_path(path, d)
    model = load_spec(spec)
    try:  # a spec in mm stores its design and coordinates in mm ("units"): SI again, as solved
        d = result_to_si(model, d)
    except SpecError as e:
        raise CLIError(f"{path}: {e}") from None
    design = _design(path, d, model)
    coords = _coordinates(path, d, model)
    pert = _perturbation(path, d, model)
    if outcome == "least_squares_minimum":
        notes.append("a least-squares compromise (outcome least_squares_minimum, goal least_squares): "
                     "the equations hold only in the least-squares sense")
    if outcome not in EXPORTABLE and pert is not None:
        # a perturbed design is off the synthesis on purpose (a sensitivity study): its equations are
        # not expected to hold, so "not solved" is no reason to refuse; the export says what it is
        notes.append(f"outcome {outcome}: expected of a perturbed design")
    elif outcome not in EXPORTABLE:
        why = d.get("stop_reason") or ("converged: false" if "outcome" not in d else "no stop_reason recorded")
        if not allow_unsolved:
            raise CLIError(f"{path}: outcome: {outcome} ({why}): refusing to export a design whose equations "
                           "do not hold (--allow-unsolved exports it anyway)", 1)
        notes.append(f"WARNING: exporting an UNSOLVED design (outcome {outcome}, {why}); "
                     "the MJCF is not the synthesised mechanism (--allow-unsolved)")
    return LoadedResult(model, design, coords, outcome, spec, notes, pert)
