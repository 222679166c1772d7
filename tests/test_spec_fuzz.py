"""Property: whatever a spec says, the loader builds a model or raises SpecError — nothing else.

Random mutations of the paper examples (keys deleted or renamed, values replaced by other types,
NaN, inf, huge numbers, strings, lists, tables, references renamed to other or unknown names) go
through ``synth.spec.load.model_from_dict``; byte-level mutations of the files go through
``load_spec``. A model that does build must compile and evaluate to finite residuals and Jacobian
at its initial values.
"""

from __future__ import annotations

import copy
import math
import tempfile
import tomllib
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from natsynth.synth.core.constraints import KINDS
from natsynth.synth.core.errors import SpecError
from natsynth.synth.core.problem import Problem
from natsynth.synth.spec.load import model_from_dict, solver_options
from natsynth.synth.spec.options import ANALYSIS_KEYS, SOLVER_KEYS, VALIDATE_KEYS
from natsynth.synth.synthesis import load_spec

EXAMPLES = Path(__file__).parent.parent / "examples"
BASE_NAMES = ("fourbar_path", "wiper_linkage1")
BASES = {n: tomllib.loads((EXAMPLES / f"{n}.toml").read_text(encoding="utf-8")) for n in BASE_NAMES}
TEXTS = {n: (EXAMPLES / f"{n}.toml").read_bytes() for n in BASE_NAMES}
NOWHERE = Path(__file__).parent / "no_such_folder"  # `from` references resolve to nothing


def _names() -> list[str]:
    names = set()
    for doc in BASES.values():
        pps = [str(p) for p in doc["mechanism"]["precision_points"]]
        names.update(pps)
        for sec in ("points", "design"):
            for n in doc.get(sec, {}):
                names.add(n)
                names.update(f"{n}@{p}" for p in pps)
    return sorted(names) + ["Z", "Z@1", "1@9", "@", "", "a@b@c", "self", "kind"]


NAMES = _names()
KEYS = sorted({f for k in KINDS.values() for f in k.fields}
              | {"kind", "weight", "label", "at", "value", "lower", "upper", "fixed", "from",
                 "initial", "prescribed", "dim", "precision_points", "name", "points", "pivot",
                 "point", "range_deg", "steps", "method", "max_iter", "step_fraction",
                 "line_search_points", "segment", "centre", "axis_point", "mechanism", "solver",
                 "constraint", "body", "drive", "output", "wheel", "vectors", "design"})
SPECIAL = [math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, -0.0, -1.0, 1e-300, 1e12, 2**63, -1]

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10, 10), st.integers(),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(SPECIAL),
    st.text(max_size=6), st.sampled_from(NAMES),
    st.sampled_from(sorted(KINDS) + ["gn", "lm", "trf", "crank", "coordinate", "point", "angle", "x"]))
values = st.recursive(
    scalars,
    lambda kids: st.lists(kids, max_size=4)
    | st.dictionaries(st.sampled_from(NAMES + KEYS) | st.text(max_size=4), kids, max_size=3),
    max_leaves=6)


def _paths(node, prefix=()):
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) \
        else ()
    for k, v in items:
        out.append(prefix + (k,))
        out += _paths(v, prefix + (k,))
    return out


def _at(doc, path):
    for k in path:
        doc = doc[k]
    return doc


@st.composite
def mutated_specs(draw):
    doc = copy.deepcopy(BASES[draw(st.sampled_from(BASE_NAMES))])
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _at(doc, path[:-1]), path[-1]
        op = draw(st.sampled_from(["delete", "replace", "replace", "rename_ref", "rename_key",
                                   "insert"]))
        if op == "delete":
            del parent[key]
        elif op == "replace":
            parent[key] = draw(values)
        elif op == "rename_ref":
            v = parent[key]
            if isinstance(v, list) and v:
                v[draw(st.integers(0, len(v) - 1))] = draw(st.sampled_from(NAMES))
            else:
                parent[key] = draw(st.sampled_from(NAMES))
        elif op == "rename_key" and isinstance(parent, dict):
            parent[draw(st.sampled_from(KEYS + NAMES))] = parent.pop(key)
        else:  # insert a sibling
            if isinstance(parent, dict):
                parent[draw(st.sampled_from(KEYS + NAMES))] = draw(values)
            else:
                parent.append(draw(values))
    return doc


def _check_built(model) -> None:
    solver_options(model)
    problem = Problem.from_model(model)
    with np.errstate(divide="raise", over="raise", invalid="raise"):
        r = problem.residual(problem.x0)
        J = problem.jacobian(problem.x0)
    assert np.isfinite(r).all() and np.isfinite(J.data).all()


def _check_error(e: SpecError) -> None:
    assert isinstance(e.field, str) and e.field
    assert isinstance(e.problem, str) and e.problem
    assert "\n" not in str(e)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_specs())
def test_mutated_spec_builds_or_raises_spec_error(doc):
    try:
        model = model_from_dict(doc, base=NOWHERE)
    except SpecError as e:
        _check_error(e)
        return
    _check_built(model)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(BASE_NAMES), st.lists(
    st.tuples(st.sampled_from(["delete", "insert", "flip"]), st.integers(0, 10**6),
              st.sampled_from([b"-", b"nan", b"inf", b"1e300", b'"', b"[", b"]", b"{", b"=",
                               b"\n", b"@1", b"\xff\xfe", b"0", b"x", b"[[constraint]]\n"])),
    min_size=1, max_size=4))
def test_mutated_file_loads_or_raises_spec_error(base, edits):
    data = bytearray(TEXTS[base])
    for op, pos, chunk in edits:
        i = pos % (len(data) + 1)
        if op == "delete":
            del data[i:i + 1 + pos % 16]
        elif op == "insert":
            data[i:i] = chunk
        elif data:
            data[i % len(data)] ^= 0xFF
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "spec.toml"
        path.write_bytes(bytes(data))
        try:
            model = load_spec(path)
        except SpecError as e:
            _check_error(e)
            assert e.file == str(path)
            return
    _check_built(model)


# --- the sections that are not solved: whatever loads, the option readers accept -----------------
SECTION_BASES = {n: tomllib.loads((EXAMPLES / f"{n}.toml").read_text(encoding="utf-8"))
                 for n in ("five_link", "five_link_motion", "wiper_linkage1")}
SECTION_NAMES = ("validate", "analysis", "wheel", "drive", "solver", "output", "body")
SECTION_KEYS = sorted(set(NAMES) | {"steps", "targets", "point", "bound", "quantity", "travel_mm",
                                    "value", "tolerance", "reference", "start", "poses",
                                    "motion_check", "sweep_step", "rod_length_ratio", "goal",
                                    "continuation", "range", "range_deg", "target_deg",
                                    "tolerance_deg", "radius", "side", "camber_deg", "x"})
SECTION_FIELDS = {"validate": VALIDATE_KEYS, "analysis": ANALYSIS_KEYS, "solver": SOLVER_KEYS,
                  "drive": {"kind", "pivot", "point", "axis", "range", "range_deg"},
                  "wheel": {"centre", "axis_point", "side", "radius", "width"}}
section_values = st.recursive(
    scalars | st.sampled_from(["camber_deg", "toe_deg", "kinematic", "analysis", "least_squares",
                               "exact", "left", "right", "z", 2, 5, 1, 200000, 10**9, 1e-9, 1e11, -5, [0, 1e11],
                               [1.0, -1.0]]),
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.sampled_from(SECTION_KEYS), kids, max_size=3),
    max_leaves=6)


@st.composite
def mutated_sections(draw):
    doc = copy.deepcopy(SECTION_BASES[draw(st.sampled_from(sorted(SECTION_BASES)))])
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p[0] in SECTION_NAMES]
        path = draw(st.sampled_from(paths)) if paths else (draw(st.sampled_from(SECTION_NAMES)),)
        parent = _at(doc, path[:-1]) if len(path) > 1 else doc
        key = path[-1]
        op = draw(st.sampled_from(["delete", "replace", "insert"]))
        if op == "delete" and (isinstance(parent, list) or key in parent):
            del parent[key]
        elif op == "replace" or isinstance(parent, list):
            parent[key] = draw(section_values)
        else:  # mostly a key the section knows, so bounds and types are what gets exercised
            known = sorted(SECTION_FIELDS.get(path[0], ())) if isinstance(parent, dict) else []
            parent[draw(st.sampled_from(known or SECTION_KEYS) | st.sampled_from(SECTION_KEYS))] = \
                draw(section_values)
    return doc


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_sections())
def test_mutated_sections_load_or_raise_and_options_are_typed(doc):
    from natsynth.synth.spec.load import analysis_options, solver_goal, validate_options

    try:
        model = model_from_dict(doc, base=NOWHERE)
    except SpecError as e:
        _check_error(e)
        return
    v = validate_options(model)  # must not raise for a model that loaded
    for k in ("position_tol_rel", "angle_tol_deg", "agreement_tol_rel", "agreement_tol_deg", "agreement_tol_mm"):
        assert isinstance(v[k], float) and 0 < v[k] < math.inf
    assert isinstance(v["steps"], int) and (v["steps"] == 0 or 2 <= v["steps"] <= 100_000)
    for t in v["targets"]["point"] + v["targets"]["bound"]:
        assert t["quantity"] in ("camber_deg", "toe_deg", "lateral_mm", "longitudinal_mm", "vertical_mm")
        assert isinstance(t["tolerance"], float) and t["tolerance"] > 0 and math.isfinite(t["value"])
    a = analysis_options(model)
    assert a["reference"] is None or a["reference"] in model.precision_points
    assert a["start"] in ("spec", "kinematic") and a["poses"] in ("unknowns", "analysis")
    assert solver_goal(model) in ("exact", "least_squares")
    opts = solver_options(model)
    assert opts.get("max_iter", 1) <= 100_000 and opts.get("line_search_points", 1) <= 1000
    drive = model.meta.get("drive")
    for k in ("range", "range_deg"):
        if drive and k in drive:
            lo, hi = drive[k]
            assert math.isfinite(lo) and math.isfinite(hi) and lo < hi
    for o in model.meta.get("output", []):
        assert "target_deg" not in o and "tolerance_deg" not in o  # an output curve carries no target
