"""Constraint kinds declare themselves (issue 24): no constraint-kind name is compared outside
``synth/core/constraints/``, and adding a kind is one file.

(a) An AST scan of synth/, mjcf_export/ and natsynth/ (validate/ never sees kinds) for a
constraint-kind name (a key of KINDS) in a comparison (``==``, ``!=``, ``in``, ``not in``,
also inside a tuple / list / set compared) or as a key of a dict literal that is a table by kind.
Callers read what a kind declares (its role, ``relates``, ``length_between`` ...) or test
``isinstance`` where they mean that very kind; building a constraint by name (``m.add("distance",
...)``) is the spec's language and no comparison.

Some words of the kind vocabulary are also words of others; those comparisons stay, and the scan
skips them by the expression compared (:data:`OTHER_VOCABULARIES`, each with its reason). A dict
literal with at most one kind name among its keys is a record (``{"off": ..., "unit": ...}``),
not a table by kind.

(b) A throwaway kind defined in a temporary module is registered by being defined, its length
powers and tolerance unit are read by units, its role by the verdict's row roles, and the exporter
represents it by what it declares, with no list edited anywhere.
"""

from __future__ import annotations

import ast
import importlib.util
import sys
import textwrap
from pathlib import Path

import pytest
from natsynth.mjcf_export.export import _representation
from natsynth.mjcf_export.kinds import INTRINSIC, RIGID, representation
from natsynth.synth import Model
from natsynth.synth.core.constraints import KINDS, ConstraintKind
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers.outcome import instance_roles
from natsynth.synth.spec.units import Scaler, converted_last, to_si

ROOT = Path(__file__).resolve().parent.parent
SCANNED = ("synth", "mjcf_export", "natsynth")
OWN = ROOT / "synth" / "core" / "constraints"

_OUTPUT = "an [[output]]'s kind (point, angle): what a run measures, not a constraint"
_DRIVE = "a [drive]'s kind (crank, coordinate, revolute, prismatic, joint): the input, not a constraint"
_TARGET = "a measurable target's kind (position, angle, slide: ConstraintKind.target)"
#: expression compared with a kind-vocabulary word -> why it is another vocabulary; an entry
#: "path::expr" holds only in that file (a bare name means different things in different files)
OTHER_VOCABULARIES = {
    'o["kind"]': _OUTPUT,
    'o.get("kind")': _OUTPUT,
    'drive["kind"]': _DRIVE,
    'drive.get("kind")': _DRIVE,
    'd.get("kind")': _DRIVE,
    'meta.get("kind")': _DRIVE,
    'meta.get("drive", {}).get("kind")': _DRIVE,
    '(model.meta.get("drive") or {}).get("kind")': _DRIVE,
    "synth/spec/sections.py::kind": _DRIVE,
    'target["kind"]': _TARGET,
    't["kind"]': _TARGET,
    "t.kind": _TARGET,
    "natsynth/targets.py::self.kind": _TARGET,
    "synth/spec/joints/__init__.py::var": "a [[joint]] pair's variable (angle, slide, none)",
    "natsynth/explore/work.py::h": "a key of a circuit hit (validate.circuit.locate: its distance)",
}


def _strings(node: ast.AST):
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        yield node.value
    elif isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        for e in node.elts:
            yield from _strings(e)


def _other_vocabulary(path: str, expr: ast.AST) -> bool:
    src = ast.unparse(expr).replace("'", '"')
    return src in OTHER_VOCABULARIES or f"{path}::{src}" in OTHER_VOCABULARIES


def kind_name_uses(root: Path = ROOT, names: set[str] | None = None) -> list[str]:
    """Every comparison with a constraint-kind name, and every dict literal keyed by two or more,
    outside ``synth/core/constraints/`` ("path:line: name: source")."""
    names = set(KINDS) if names is None else names
    out = []
    for folder in SCANNED:
        for p in sorted((root / folder).rglob("*.py")):
            if p.is_relative_to(root / "synth" / "core" / "constraints"):
                continue
            path, text = p.relative_to(root).as_posix(), p.read_text()
            for node in ast.walk(ast.parse(text, path)):
                hits: list[str] = []
                if isinstance(node, ast.Compare):
                    sides = [node.left, *node.comparators]
                    for i, side in enumerate(sides):
                        found = [s for s in _strings(side) if s in names]
                        others = sides[:i] + sides[i + 1:]
                        if found and not all(_other_vocabulary(path, o) for o in others):
                            hits += found
                elif isinstance(node, ast.Dict):
                    keys = [s for k in node.keys if k is not None
                            for s in (_strings(k.elts[0]) if isinstance(k, ast.Tuple) and k.elts else _strings(k))
                            if s in names]
                    if len(keys) >= 2:
                        hits += keys
                out += [f"{path}:{node.lineno}: {h}: {ast.get_source_segment(text, node)}" for h in hits]
    return out


# -- (a) ---------------------------------------------------------------------------------------
def test_no_kind_name_is_compared_outside_the_kinds():
    assert kind_name_uses() == []


def test_the_scan_finds_what_it_must(tmp_path):
    """The scan is no vacuous pass: each shape the issue lists is found, the other vocabularies
    are not."""
    src = tmp_path / "synth" / "x.py"
    src.parent.mkdir()
    src.write_text(textwrap.dedent('''
        a = c.kind == "distance"
        b = inst.kind.name != "anchor"
        d = kind in ("cross2d", "collinear")
        t = {"dot": 1, "angle": 0}
        r = {("unit", "vector"): "vector", ("lincomb", "origin"): "point"}
        ok1 = o["kind"] == "angle"
        ok2 = drive.get("kind") == "coordinate"
        ok3 = {"off": 1.0, "unit": "deg"}
    '''))
    found = [h.split(": ")[1] for h in kind_name_uses(tmp_path)]
    assert sorted(found) == sorted(["distance", "anchor", "cross2d", "collinear", "dot", "angle",
                                    "unit", "lincomb"])


# -- (b) ---------------------------------------------------------------------------------------
PROBE = '''
import numpy as np
from natsynth.synth.core.constraints.base import ConstraintKind


class Gap(ConstraintKind):
    """|p - q|^2 - g^2 of two points: a rod to the exporter only if it said so (it does not)."""
    name = "probe_gap"
    fields = ("points", "gap")
    required = ("points", "gap")
    lengths = ("gap",)
    field_powers = {"points": None, "gap": 1}
    tolerance_power = 1
    length_power = 2

    def arg_sizes(self):
        return [self.dim, self.dim, 1]

    def n_eq(self):
        return 1

    def compute_error(self, args):
        p, q, g = args
        d = p - q
        return (np.einsum("ri,ri->r", d, d) - g[:, 0] ** 2)[:, None]

    def compute_jacobian(self, args):
        p, q, g = args
        d = 2.0 * (p - q)
        return [d[:, None, :], -d[:, None, :], (-2.0 * g)[:, None, :]]

    @classmethod
    def build(cls, fields, ctx):
        p, q = ctx.points("points", 2)
        return cls(ctx.dim), [p, q, ctx.scalar("gap")]


class Norm(ConstraintKind):
    """|u|^2 - 1 of a vector, in any frame."""
    name = "probe_norm"
    relates = "itself"
    fields = ("vector",)
    required = ("vector",)
    entity_roles = {"vector": "vector"}
    field_powers = {"vector": None}

    def arg_sizes(self):
        return [self.dim]

    def n_eq(self):
        return 1

    def compute_error(self, args):
        return (np.einsum("ri,ri->r", args[0], args[0]) - 1.0)[:, None]

    def compute_jacobian(self, args):
        return [2.0 * args[0][:, None, :]]

    @classmethod
    def build(cls, fields, ctx):
        return cls(ctx.dim), [ctx.entity("vector")]
'''


@pytest.fixture
def probe(tmp_path):
    """The throwaway kinds, defined in a module of their own; unregistered afterwards."""
    path = tmp_path / "probe_kinds.py"
    path.write_text(PROBE)
    spec = importlib.util.spec_from_file_location("probe_kinds", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["probe_kinds"] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop("probe_kinds", None)
        for name in ("probe_gap", "probe_norm"):
            KINDS.pop(name, None)


def _two_bodies(kind: str = "probe_gap") -> Model:
    m = Model(2, ["1"])
    m.point("A", fixed=[0.0, 0.0])
    m.point("B", initial=[1.0, 0.0])
    m.point("C", initial=[1.0, 1.0])
    m.add("distance", points=["A", "B"], length=1.0, label="AB")
    m.add("distance", points=["B", "C"], length=1.0, label="BC")
    m.add(kind, points=["A", "C"], gap=2.0**0.5, label="probe")
    return m


def test_a_kind_registers_by_being_defined(probe):
    assert KINDS["probe_gap"] is probe.Gap and KINDS["probe_norm"] is probe.Norm
    m = _two_bodies()
    p = Problem.from_model(m)
    inst = next(i for i in p.instances if i.label == "probe")
    assert inst.kind.row_powers().tolist() == [2]
    # its role, as the verdict reads it: a geometric kind's rows are hard
    assert [r for i, r, _, _ in instance_roles(p) if i.label == "probe"] == ["hard"]


def test_units_read_its_powers(probe):
    sc = Scaler(1e-3, design=(), vectors=())
    c = {"points": ["A", "C"], "gap": 1500.0}
    tol = sc.constraint("probe_gap", c, "constraint[0]", tolerance=2.0)
    assert c == {"points": ["A", "C"], "gap": 1.5} and tol == pytest.approx(2e-3)
    assert not converted_last("probe_gap")
    doc = {"mechanism": {"units": "mm"}, "constraint": [{"kind": "probe_gap", "points": ["A", "C"], "gap": 10.0}]}
    assert to_si(doc)["constraint"][0]["gap"] == pytest.approx(0.01)


def test_the_exporter_represents_it_by_what_it_declares(probe):
    assert representation(probe.Gap, {}) == RIGID and representation(probe.Norm, {}) == INTRINSIC
    m = _two_bodies()
    # two rods A-B and B-C: a gap between A and C is on no one body, so MuJoCo would not hold it
    bodies = [("AB", ["A", "B"]), ("BC", ["B", "C"])]
    _, lost, _ = _representation(m, bodies)
    assert lost == ["probe"]
    _, lost, _ = _representation(m, [("ABC", ["A", "B", "C"])])  # one body: held by rigidity
    assert lost == []


def test_a_kind_must_say_its_powers_and_its_name_once(probe):
    with pytest.raises(TypeError, match="field_powers"):
        type("NoPowers", (ConstraintKind,), {"name": "probe_bad", "fields": ("x",)})
    with pytest.raises(TypeError, match="already"):
        type("Again", (ConstraintKind,), {"name": "probe_gap"})
    assert "probe_bad" not in KINDS and KINDS["probe_gap"] is probe.Gap
