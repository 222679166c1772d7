"""Paper Example 3 (§4.3): the five-link rear suspension."""

from pathlib import Path

import pytest

from synth.spec import load_spec

EXAMPLES = Path(__file__).parent.parent / "examples"


@pytest.fixture(scope="module")
def paper_model():
    return load_spec(EXAMPLES / "five_link.toml")


def test_paper_counts_and_initial_objective(paper_model):
    """57 equations, 64 unknowns, ΦᵀΦ ≈ 1.807 (paper prints 1.8064) from Tables 7-10."""
    p = paper_model.compile()
    assert (p.m, p.nx) == (57, 64)
    assert p.cost(p.x0) == pytest.approx(1.8072, abs=5e-4)
    # the wheel-axis length has no unknowns with 11/12 imposed: a target check, not an equation
    assert [c.label for c in p.checks] == ["wheel_axis_11_12"]
    assert max(r.max_abs for r in p.report(p.x0) if r.label == "wheel_axis_11_12") < 1e-12
