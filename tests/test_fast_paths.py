"""Round-2 fast paths equal the plain computations they replace (no timing: see benchmarks/).

normal step (floor added in place) vs the floored system built afresh, square-LU Newton step vs SVD least
squares, the vectorised unknown layout vs the per-point loop, structure caches vs a fresh
problem, and the dense exact ``trf`` against Gauss-Newton on every example.
"""

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth import load_spec, solve
from natsynth.synth.analysis.kinematics import _newton_step
from natsynth.synth.core.model import AXES
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers.common import normal_step
from natsynth.synth.spec.load import solver_options

EXAMPLES = Path(__file__).parent.parent / "examples"
RNG = np.random.default_rng(7)


def _lu_step(J, r, damping=0.0, floor=1e-12):
    A = J.T @ J
    d = np.diag(A).copy()
    scale = d.max() if d.max() > 0 else 1.0
    A = A + np.diag(damping * np.maximum(d, floor * scale) + floor * scale)
    return np.linalg.solve(A, -(J.T @ r))


@pytest.mark.parametrize("shape,rank", [((30, 26), 26), ((57, 64), 57), ((15, 11), 9)])
@pytest.mark.parametrize("damping", [0.0, 1e-3])
def test_normal_step_with_in_place_floor_is_the_reference_step(shape, rank, damping):
    m, n = shape
    J = RNG.normal(size=(m, rank)) @ RNG.normal(size=(rank, n))  # rank-deficient when rank < n
    r = RNG.normal(size=m)
    dx, g = normal_step(J, r, damping=damping)
    ref = _lu_step(J, r, damping)
    assert np.allclose(g, J.T @ r, rtol=1e-14, atol=1e-14)
    if rank == n:  # regular: the same step
        assert np.allclose(dx, ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
    # rank-deficient: the floor (1e-12) leaves the null-space part at rounding level, but the
    # part that changes the residual, J·Δx, is the same
    assert np.allclose(J @ dx, J @ ref, rtol=1e-6, atol=1e-8 * np.abs(J @ ref).max())


def test_square_newton_step_is_least_squares_when_regular_and_falls_back_when_singular():
    J = RNG.normal(size=(12, 12)) + 5 * np.eye(12)
    r = RNG.normal(size=12)
    assert np.allclose(_newton_step(J, r, 1e-12), np.linalg.lstsq(J, -r, rcond=1e-12)[0], atol=1e-13)
    S = J.copy()
    S[:, 3] = S[:, 4]  # exactly singular: LU must not be trusted, truncated SVD is the answer
    assert np.allclose(_newton_step(S, r, 1e-12), np.linalg.lstsq(S, -r, rcond=1e-12)[0], atol=1e-10)
    R = np.vstack([J, J[:2]])  # redundant rows: least squares
    rr = np.concatenate([r, r[:2]])
    assert np.allclose(_newton_step(R, rr, 1e-12), np.linalg.lstsq(R, -rr, rcond=1e-12)[0], atol=1e-13)


@pytest.mark.parametrize("name", ["fourbar_path.toml", "five_link.toml", "wiper_linkage2.toml"])
def test_layout_matches_the_per_point_loop(name):
    model = load_spec(EXAMPLES / name)
    lay = Problem.from_model(model).layout
    moving = [e for e in model.entities.values() if e.kind == "moving"]
    names, x0 = [], []
    for p in model.precision_points:
        for e in moving:
            for k in range(model.dim):
                assert lay.entity_index[e.name][lay.pp_index[p], k] == len(x0)
                names.append(f"{e.name}.{list(AXES)[k]}@{p}")
                x0.append(float(e.initial[p][k]))
    assert lay.x_names[:lay.n_q] == names
    assert np.array_equal(lay.x0[:lay.n_q], np.array(x0))


def test_repeated_solve_of_one_compiled_problem_is_identical():
    model = load_spec(EXAMPLES / "wiper_linkage1.toml")
    opts = {k: v for k, v in solver_options(model).items() if k != "method"}
    problem = Problem.from_model(model)
    a, b = solve(problem, **opts), solve(problem, **opts)  # second solve uses the cached structure
    c = solve(Problem.from_model(model), **opts)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.x, c.x)
    assert a.assessment.warnings == b.assessment.warnings == c.assessment.warnings


@pytest.mark.parametrize("name", ["fourbar_path.toml", "fourbar_guidance.toml", "wiper_linkage1.toml",
                                  "wiper_linkage2.toml", "five_link.toml"])
def test_trf_converges_where_gn_does_with_the_same_design(name):
    model = load_spec(EXAMPLES / name)
    opts = {k: v for k, v in solver_options(model).items() if k != "method"}
    problem = Problem.from_model(model)
    gn, trf = solve(problem, method="gn", **opts), solve(problem, method="trf", **opts)
    assert gn.solved and trf.solved, (trf.stop_reason, trf.message, trf.objective_final)
    if problem.m >= problem.nx:  # a unique solution: the same design (lengths as |L|)
        for k in gn.design:
            assert abs(abs(trf.design[k]) - abs(gn.design[k])) <= 1e-8, k
