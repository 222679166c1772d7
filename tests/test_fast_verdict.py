"""The vectorised verdict (synth/solvers/verdict.py, issue 28 item 5) is the per-instance one.

The reference is the implementation it replaced, kept in tests/_reference_assess.py (per
instance, in Python, no structure cached): on every bundled synthesis example, at the result, at
the result perturbed by 1e-12 and 1e-9 relative, at the start (a failing verdict: rows off, the
worst row named), with both goals, the whole Assessment (``to_dict``, compared by ``repr`` so that
every float is compared to its last bit and every key in its order) and the constraint report
are identical; so is the result that ``synthesize`` returns (its assessment, constraints, checks
and objective). A least-squares example and a failing one (the guarded four-bar: trf, not
solved) are in the default set; every example runs in the slow set.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import _reference_assess as ref
import numpy as np
import pytest
from natsynth.synth import load_spec, synthesize
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers.outcome import assess, design_warnings, mechanism_size
from natsynth.synth.solvers.result import rank_report

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted(p.relative_to(ROOT).as_posix() for p in [*ROOT.glob("examples/*.toml"),
                                                            *ROOT.glob("examples/textbook/*.toml")])
#: default set: Example 1, a wiper stage, the paper five-link, a least-squares minimum, a failing
#: trf run, a spec with soft anchor rows, one with a target check, the motion strategy
FAST = ["examples/fourbar_path.toml", "examples/wiper_linkage2.toml", "examples/five_link.toml",
        "examples/fourbar_function_ls.toml", "examples/fourbar_path_guarded.toml",
        "examples/fourbar_path_free_pivots.toml", "examples/fourbar_path_check.toml",
        "examples/five_link_motion.toml"]


def _points(p: Problem, x: np.ndarray) -> list[np.ndarray]:
    """The result, perturbed by 1e-12 and 1e-9 relative (alternating signs, so no row keeps its
    residual), and the start."""
    s = np.where(np.arange(x.size) % 2, 1.0, -1.0)
    return [x, x * (1 + 1e-12 * s), x * (1 + 1e-9 * s), p.x0]


def _compare(path: str) -> None:
    model = load_spec(ROOT / path)
    p = Problem.from_model(model)
    r = synthesize(p)
    tol = r.assessment.tol
    # the result itself: its verdict, report and objective as the reference computes them
    q = Problem.from_model(model)  # a fresh problem: no structure kept from the solve
    want = ref.assess(q, r.x, r.stop_reason, r.goal, tol, r.rank)
    assert repr(r.assessment.to_dict()) == repr(ref.reference_to_dict(want))
    report = ref.reference_report(q, r.x)
    n = len(q.instances)
    assert repr(r.constraints) == repr(report[:n]) and repr(r.checks) == repr(report[n:])
    assert r.objective_final == q.cost(r.x)
    for x in _points(p, r.x):
        for goal in ("exact", "least_squares"):
            for stop in (r.stop_reason, "stationary"):
                a = assess(p, x, stop, goal, tol, r.rank)
                b = ref.assess(q, x, stop, goal, tol, r.rank)
                assert repr(a.to_dict()) == repr(ref.reference_to_dict(b)), (path, goal, stop)
                assert (a.acceptable, a.targets_met) == (b.acceptable, b.targets_met)
        assert repr(p.report_dicts(x)) == repr(ref.reference_report(q, x))
        assert mechanism_size(p, x) == ref.mechanism_size(q, x)
        size = mechanism_size(p, x)
        assert design_warnings(p, x, size, r.rank) == ref.design_warnings(q, x, size, r.rank)
        if p.nx <= 300:  # the dense rank report (the block one is tests/test_performance_paths.py's)
            k = rank_report(p, x)
            assert (k.n_equations, k.n_unknowns, k.rank, k.undetermined_design) == ref.reference_rank(q, x)


@pytest.mark.parametrize("path", FAST)
def test_fast_verdict_equals_reference(path):
    _compare(path)


@pytest.mark.slow
@pytest.mark.parametrize("path", [e for e in EXAMPLES if e not in FAST])
def test_fast_verdict_equals_reference_every_example(path):
    _compare(path)


def test_the_reference_can_tell_a_difference():
    """The comparison is not vacuous: a verdict at another tolerance, or a report at another
    point, differs from the reference's."""
    model = load_spec(ROOT / "examples/fourbar_path.toml")
    p = Problem.from_model(model)
    x = p.x0
    a = assess(p, x, "max_iter", "exact", 1e-8).to_dict()
    assert repr(a) != repr(ref.assess(p, x, "max_iter", "exact", 1e-7).to_dict())
    assert repr(p.report_dicts(x)) != repr(ref.reference_report(p, x * (1 + 1e-15)))
    assert a["worst_hard"] is not None and not a["solved"]


def test_structure_is_kept_per_problem():
    """The plan is built once per compiled problem and reused, and a new problem of the same
    structure (the set-up reuse of synth.core.reuse) builds its own."""
    from natsynth.synth.core.reuse import compile_model

    model = load_spec(ROOT / "examples/wiper_linkage1.toml")
    p = compile_model(model)
    assess(p, p.x0, "solved")
    plan = p._verdict_plan
    assess(p, p.x0, "solved")
    assert p._verdict_plan is plan
    p2 = compile_model(model)
    assert getattr(p2, "_verdict_plan", None) is None


class _Dense:
    """A problem-like object with a given dense J (for the rank branches no example reaches)."""

    def __init__(self, J: np.ndarray, design: dict[str, int]) -> None:
        self.J, (self.m, self.nx) = J, J.shape
        self.layout = SimpleNamespace(design_index=design)

    def jacobian_dense(self, x):
        return self.J

    def jacobian(self, x):
        return SimpleNamespace(toarray=lambda: self.J)


@pytest.mark.parametrize("shape, rank", [((8, 5), 4), ((4, 6), 3), ((4, 6), 4), ((6, 6), 5)])
def test_rank_branches_equal_reference(shape, rank):
    """Rank deficient with more equations than unknowns, with fewer (both not of full row rank:
    the full SVD's null space) and of full row rank (R of the QR of Jᵀ): the same rank and the
    same undetermined design variables as the reference."""
    rng = np.random.default_rng(7)
    m, n = shape
    J = rng.standard_normal((m, rank)) @ rng.standard_normal((rank, n))
    J[:, 1] = 0.0  # an unknown no equation sees: undetermined in every case
    design = {"a": 1, "b": n - 1, "c": n - 2}
    k = rank_report(_Dense(J, design), np.zeros(n))
    want = ref.reference_rank(_Dense(J, design), np.zeros(n))
    assert (k.n_equations, k.n_unknowns, k.rank, k.undetermined_design) == want
    assert "a" in k.undetermined_design


def test_design_variables_at_their_bounds_as_reference():
    """A design variable at its lower bound, one at its upper, the rest unbounded: the same
    warnings as the reference, and again after the bounds of the problem change."""
    model = load_spec(ROOT / "examples/fourbar_path.toml")
    r = synthesize(model)
    free = [n for n, v in model.design.items() if not v.fixed]
    model.design[free[0]].lower = r.design[free[0]]
    model.design[free[-1]].upper = r.design[free[-1]]
    p, q = Problem.from_model(model), Problem.from_model(model)
    a = assess(p, r.x, "solved").warnings
    assert a == ref.assess(q, r.x, "solved").warnings
    assert sum("is at its lower bound" in w for w in a) == 1 and sum("upper bound" in w for w in a) == 1
    p.lower = np.full_like(p.lower, -np.inf)
    q.lower = p.lower
    assert assess(p, r.x, "solved").warnings == ref.assess(q, r.x, "solved").warnings
    assert sum("bound" in w for w in assess(p, r.x, "solved").warnings) == 1
