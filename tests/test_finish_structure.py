"""The finish's structure of a problem, computed by array calls, is the per-row one it replaced.

``front._squared_only`` (the design variables ``_canonical_signs`` may flip: read only as a
squared length) and ``outcome.instance_roles`` (a row naming several precision points is a
target) once looped in Python over every row of every instance (0.36 s at 10,000 precision
points). The references below are those loops; the answers must be equal exactly, order included
(they are index lists and labels: no tolerance).
"""

from __future__ import annotations

import math
from pathlib import Path

import _reference_assess as ref
import numpy as np
import pytest
from natsynth.synth import load_spec
from natsynth.synth.core.constraints import Distance
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers import front
from natsynth.synth.solvers.outcome import _diagonal, instance_roles

ROOT = Path(__file__).resolve().parents[1]
SPECS = ["examples/fourbar_path.toml", "examples/five_link.toml", "examples/wiper_linkage2.toml",
         "examples/fourbar_function_ls.toml", "examples/fourbar_path_check.toml",
         "examples/rssr_function.toml", "examples/five_link_motion.toml"]


def _squared_only_reference(problem) -> list[int]:
    """The per-row loop (main 40c7db3): every row's indices into a set, one design variable at a time."""
    uses: dict[int, bool] = {}
    for inst in problem.instances + problem.checks:
        for a, ix in enumerate(inst.index):
            for i in sorted(set(ix[ix < problem.nx].tolist())):
                if i >= problem.layout.n_q:
                    ok = isinstance(inst.kind, Distance) and a == 2
                    uses[int(i)] = uses.get(int(i), True) and ok
    return [i for i, only_sq in uses.items() if only_sq]


def _problems():
    for rel in SPECS:
        spec = load_spec(ROOT / rel)
        model = getattr(spec, "model", spec)
        if hasattr(model, "constraints"):
            yield rel, Problem.from_model(model)
    from benchmarks import fivelink

    N = 30
    model = fivelink.scaled_model(N, fivelink.travel_poses(np.linspace(-0.1, 0.1, N)))
    for k in list(model.design):
        model.add("anchor", design=k, weight=1e-3 * math.sqrt(N), at=[model.precision_points[0]])
    yield "five-link N=30", Problem.from_model(model)


@pytest.fixture(scope="module")
def problems():
    out = list(_problems())
    assert len(out) >= 4, [name for name, _ in out]
    return out


def test_squared_only_is_the_per_row_loop(problems):
    flips = 0
    for name, p in problems:
        expected = _squared_only_reference(p)
        assert list(front._squared_only(p)) == expected, name
        flips += len(expected)
    assert flips  # some example has a length read only squared (the test can fail)


def test_squared_only_is_found_once_per_set_up(monkeypatch):
    """A problem compiled from a kept set-up (synth.core.reuse), or an explore start's problem,
    takes the squared-only variables its set-up already found; a fresh compile finds its own."""
    from natsynth.synth.core.reuse import compile_model

    from natsynth.explore.work import base_problem, start_problem

    model = load_spec(ROOT / "examples/fourbar_path.toml")
    first = compile_model(model)
    expected = _squared_only_reference(first)
    assert expected and list(front._squared_only(first)) == expected
    base = base_problem(model)
    start = start_problem(base, model.copy())
    assert list(front._squared_only(start)) == expected
    found = front._squared_only_of

    def refuse(*a):
        raise AssertionError("found again")

    monkeypatch.setattr(front, "_squared_only_of", refuse)
    again, start2 = compile_model(model.copy()), start_problem(base, model.copy())
    assert again.by_structure is first.by_structure and start2.by_structure is start.by_structure
    assert list(front._squared_only(again)) == list(front._squared_only(start2)) == expected
    fresh = Problem.from_model(model)
    with pytest.raises(AssertionError, match="found again"):
        front._squared_only(fresh)
    monkeypatch.setattr(front, "_squared_only_of", found)
    assert list(front._squared_only(fresh)) == expected


def test_instance_roles_are_the_per_row_loop(problems):
    for name, p in problems:
        got = [(i.label, role, pw.tolist(), tol) for i, role, pw, tol in instance_roles(p)]
        want = [(i.label, role, pw.tolist(), tol) for i, role, pw, tol in ref.instance_roles(p)]
        assert got == want, name


def test_a_row_of_several_points_is_a_target_whatever_its_place():
    from types import SimpleNamespace

    class Kind:
        hard, role = True, "hard"

        @staticmethod
        def row_powers():
            return np.zeros(1)

    for rows in (["a", "b", "c&d"], ["a&b"], ["a", "b"]):
        p = SimpleNamespace(model=SimpleNamespace(constraints=[]),
                            instances=[SimpleNamespace(kind=Kind, label="x", rows=rows)])
        role = instance_roles(p)[0][1]
        assert role == ("target" if any("&" in r for r in rows) else "hard"), rows


def test_bounding_box_is_numpys_over_axis_0():
    rng = np.random.default_rng(3)
    for shape in [(1, 2), (7, 3), (1000, 2), (5, 1)]:
        a = rng.normal(size=shape) * 10.0 ** rng.integers(-3, 3, size=shape[1])
        d = float(np.linalg.norm(a.max(axis=0) - a.min(axis=0)))
        # max and min are exact: the same vector, the same norm (1 when degenerate: one point)
        assert _diagonal(a) == (d if d > 0 else 1.0), shape
    assert _diagonal(np.zeros((0, 0))) == 1.0 and _diagonal(np.ones((4, 3))) == 1.0
