"""What a result keeps of its iterates (synth/solvers/history.py; issue 28's memory line).

Below the budget (every example and test problem) ``history`` is the plain list of every iterate
it always was, the same arrays to the bit as ``keep_history="full"``; beyond it (here: the budget
lowered to a few iterates' bytes, so small problems cross it) the result keeps ΦᵀΦ and the design
variables of every iterate and the first and last iterates in full — each equal to the bit to the
full history's — says so (``history_kept``, ``to_dict``), and a dropped iterate raises an error
naming the budget and the option. The partial path's ΦᵀΦ is computed one iterate at a time
(scaling._history_by_row) instead of one batched evaluation: equal to the bit too, since row t
of the batched residual is ``residual(x_t)`` (synth/core/batch.py).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth import load_spec, solve, synthesize
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers import history

ROOT = Path(__file__).resolve().parents[1]
SPECS = ["fourbar_path.toml", "wiper_linkage1.toml", "five_link.toml"]


def _five_link(N: int) -> Problem:
    """The benchmark's scaled five-link (benchmarks/run.py group_scaling), block-arrow at N ≥ 14."""
    import sys

    if str(ROOT) not in sys.path:
        sys.path.append(str(ROOT))
    from benchmarks import fivelink

    model = fivelink.scaled_model(N, fivelink.travel_poses(np.linspace(-0.1, 0.1, N)))
    for k in list(model.design):
        model.add("anchor", design=k, weight=1e-3 * math.sqrt(N), at=[model.precision_points[0]])
    return Problem.from_model(model)


def _same_ends(part, full, problem) -> None:
    assert len(part) == len(full)
    assert np.array_equal(part[0], full[0]) and np.array_equal(part[-1], full[-1])
    assert part.design == [problem.design_values(x) for x in full]


@pytest.mark.parametrize("name", SPECS)
def test_small_history_is_every_iterate_unchanged(name):
    model = load_spec(ROOT / "examples" / name)
    a, b = synthesize(model), synthesize(model, keep_history="full")
    assert type(a.history) is list and a.history_kept == "full" == a.to_dict()["history_kept"]
    assert len(a.history) * len(a.x) * 8 < history.BUDGET
    assert len(a.history) == len(b.history) and all(np.array_equal(u, v) for u, v in zip(a.history, b.history))
    assert a.cost_history == b.cost_history


@pytest.mark.parametrize("name", SPECS)
def test_beyond_the_budget_the_ends_and_the_design_of_each(name, monkeypatch):
    model = load_spec(ROOT / "examples" / name)
    full = synthesize(model)
    problem = Problem.from_model(model)
    monkeypatch.setattr(history, "BUDGET", 2 * problem.nx * 8)  # two iterates' bytes
    part = synthesize(model)
    assert part.history_kept == "ends" == part.to_dict()["history_kept"]
    _same_ends(part.history, full.history, problem)
    assert part.cost_history == full.cost_history  # to the bit (see the module docstring)
    assert np.array_equal(part.x, full.x) and part.design == full.design
    again = synthesize(model, keep_history="full")  # the option keeps them all at any size
    assert type(again.history) is list and again.history_kept == "full"
    assert all(np.array_equal(u, v) for u, v in zip(again.history, full.history))


def test_a_dropped_iterate_names_the_budget_and_the_option(monkeypatch):
    model = load_spec(ROOT / "examples" / "fourbar_path.toml")
    monkeypatch.setattr(history, "BUDGET", 0)
    h = synthesize(model).history
    assert len(h) >= 3 and h[-1] is h[len(h) - 1]
    with pytest.raises(history.IterateDropped, match=r'BUDGET.*keep_history="full"'):
        h[1]
    with pytest.raises(history.IterateDropped):
        list(h)
    with pytest.raises(IndexError):
        h[len(h)]
    assert "first and last" in repr(h)


def test_keep_history_is_checked():
    model = load_spec(ROOT / "examples" / "fourbar_path.toml")
    with pytest.raises(ValueError, match="keep_history must be one of 'auto', 'full'"):
        synthesize(model, keep_history="some")
    with pytest.raises(ValueError, match="keep_history"):
        solve(Problem.from_model(model), keep_history=True)


def test_block_arrow_solve_beyond_the_budget(monkeypatch):
    """The front's solve (the scaling benchmark's call) on a block-arrow problem: the same ends,
    designs and ΦᵀΦ as its full history, and the switch at the budget itself."""
    p = _five_link(20)
    full = solve(p, method="gn")
    n = len(full.history)
    monkeypatch.setattr(history, "BUDGET", n * p.nx * 8)  # exactly the full history: kept
    assert solve(p, method="gn").history_kept == "full"
    monkeypatch.setattr(history, "BUDGET", n * p.nx * 8 - 1)
    part = solve(p, method="gn")
    assert part.history_kept == "ends"
    _same_ends(part.history, full.history, p)
    assert part.cost_history == full.cost_history


@pytest.mark.slow  # ~5 s (both kernels on four problems); the numpy side is in the default set above
def test_numpy_and_kernel_keep_the_same(monkeypatch):
    pytest.importorskip("numba")
    from natsynth.synth.solvers import compiled

    if not compiled.ready(wait=True):
        pytest.skip("the compiled kernels did not load")
    monkeypatch.setattr(history, "BUDGET", 0)
    out = {}
    for k in ("numpy", "compiled"):
        monkeypatch.setenv("NATSYNTH_KERNEL", k)
        for name in SPECS:
            out[k, name] = synthesize(load_spec(ROOT / "examples" / name))
        out[k, "block"] = solve(_five_link(20), method="gn")
    for name in [*SPECS, "block"]:
        a, b = out["numpy", name], out["compiled", name]
        assert a.history_kept == b.history_kept == "ends"
        assert len(a.history) == len(b.history)
        # the kernel's iterates are numpy's to 1e-12 relative (tests/test_kernel.py's tolerance)
        for u, v in ((a.history[0], b.history[0]), (a.history[-1], b.history[-1])):
            np.testing.assert_allclose(v, u, rtol=1e-12, atol=1e-12 * np.abs(u).max())
        assert [d.keys() for d in a.history.design] == [d.keys() for d in b.history.design]
    assert os.environ["NATSYNTH_KERNEL"] == "compiled"


def test_fig9_beyond_the_budget_draws_the_kept_iterates(monkeypatch):
    """Paper Fig. 9 (natsynth.figures._evolution) reads iterates: beyond the budget it draws the
    first and last (the ones kept), the same curves as from the full history, and never raises."""
    from natsynth.synth.core.drive import Drive

    from natsynth.figures import _evolution

    model = load_spec(ROOT / "examples" / "fourbar_path.toml")
    problem, drive = Problem.from_model(model), Drive.from_meta(model.meta["drive"])
    point = next(n for n, e in model.entities.items() if e.kind == "prescribed" and not e.vector)
    full = _evolution(model, synthesize(model), drive, point, problem)
    monkeypatch.setattr(history, "BUDGET", 0)
    part = _evolution(model, synthesize(model), drive, point, problem)
    assert len(full) == 4 and len(part) == 2
    for (la, ca), (lb, cb) in zip(part, (full[0], full[-1])):
        assert la == lb and np.array_equal(ca, cb)
