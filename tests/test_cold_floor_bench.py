"""benchmarks/cold_floor.py's heads are the lean path's work and nothing else: the compiled call
alone and the least Python around it return the design that ``synthesize`` returns, to the bit
(the same compiled call on the same arrays), and the least Python's flags are the verdict's on a
solved example. Nothing is timed here. Skipped when numba is absent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth import load_spec
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers import compiled
from natsynth.synth.spec.load import solver_options

from benchmarks import cold_floor

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module", autouse=True)
def kernels():
    pytest.importorskip("numba")
    assert compiled.ready(wait=True), compiled.load_error()


@pytest.mark.parametrize("spec", [f for _, f in cold_floor.CASES])
def test_the_heads_solve_what_synthesize_solves(spec):
    model = load_spec(ROOT / "examples" / spec)
    p = Problem.from_model(model)
    opts = {k: v for k, v in solver_options(model).items() if k != "method"}
    top = cold_floor.heads(p, opts)
    assert list(top) == list(cold_floor.HEADS)
    full, least, alone = (top[h]() for h in cold_floor.HEADS)
    assert full.kernel == least.kernel == "compiled" and full.solved
    np.testing.assert_array_equal(least.x, full.x)
    np.testing.assert_array_equal(alone[5], full.x)             # (it, code, val, fc, xs, x, ...)
    assert least.iterations == full.iterations == alone[0]
    assert least.solved and least.cost_history == full.cost_history
    assert least.assessment.hard_ok == full.assessment.hard_ok


def test_the_table_names_the_reference_and_every_head():
    med = {"synthesize": 4e-4, "least Python": 3e-4, "compiled call alone": 2e-4, "scipy lm analytic dense": 6e-4}
    data = {"cases": [{"case": "wiper", "cold_median_s": med, "best_scipy": "scipy lm analytic dense",
                       "ratio_vs_best_scipy": {h: 6e-4 / med[h] for h in cold_floor.HEADS},
                       "load_before": [0.5], "load_after": [0.7]}]}
    row = cold_floor.table(data).splitlines()[-1]
    assert row == "| wiper | lm analytic dense 0.600 | 0.400, ×1.50 | 0.300, ×2.00 | 0.200, ×3.00 | 0.5–0.7 |"
