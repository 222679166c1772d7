"""Every constraint kind's analytic Jacobian against central finite differences, on random
planar and spatial configurations."""

import numpy as np
import pytest
from natsynth.synth.core.constraints import KINDS
from natsynth.synth.core.problem import Problem

RNG = np.random.default_rng(7)


def _cases():
    # (kind name, constructor kwargs, dims) -- every registered kind must appear here
    return [
        ("distance", {}, (2, 3)),
        ("dot", {}, (2, 3)),
        ("angle", {}, (2, 3)),
        ("unit", {}, (2, 3)),
        ("cross2d", {}, (2,)),
        ("collinear", {}, (3,)),
        ("collinear", {"rows": (0, 2)}, (3,)),
        ("triple", {}, (3,)),
        ("lincomb", {"n_basis": 3}, (2, 3)),
        ("local2d", {}, (2,)),
        ("coordinate", {"axis": 1}, (2, 3)),
        ("position", {"components": (0, 1)}, (2, 3)),
        ("angle2d", {}, (2,)),
        ("anchor", {"size": 3}, (2, 3)),
        ("linedet", {}, (3,)),
        ("linedet", {"side": "max"}, (3,)),
        ("linedet", {"side": "min"}, (3,)),
        ("point_on_line", {}, (2, 3)),
        ("point_on_plane", {}, (3,)),
        ("point_on_circle", {}, (3,)),
        ("joint_angle", {}, (3,)),
        ("joint_slide", {}, (2, 3)),
    ]


CASES = [(k, kw, d) for k, kw, dims in _cases() for d in dims]


def test_every_kind_is_covered():
    assert {k for k, _, _ in _cases()} == set(KINDS)


@pytest.mark.parametrize("name,kwargs,dim", CASES, ids=[f"{c[0]}-{c[2]}d" for c in CASES])
def test_jacobian_matches_finite_differences(name, kwargs, dim):
    kind = KINDS[name](dim, **kwargs)
    R = 4
    args = [RNG.normal(size=(R, s)) + (1.5 if s == 1 else 0.0) for s in kind.arg_sizes()]
    err = kind.compute_error(args)
    assert err.shape == (R, kind.n_eq())
    jac = kind.compute_jacobian(args)
    assert len(jac) == len(args)
    h = 1e-6
    for a, (arg, J) in enumerate(zip(args, jac)):
        J = np.broadcast_to(J, (R, kind.n_eq(), arg.shape[1]))
        for j in range(arg.shape[1]):
            plus = [x.copy() for x in args]
            minus = [x.copy() for x in args]
            plus[a][:, j] += h
            minus[a][:, j] -= h
            fd = (kind.compute_error(plus) - kind.compute_error(minus)) / (2 * h)
            np.testing.assert_allclose(J[:, :, j], fd, rtol=1e-6, atol=1e-7,
                                       err_msg=f"{name} arg {a} entry {j}")


def test_problem_jacobian_matches_finite_differences():
    """The assembled sparse Jacobian (scatter, weights, constant columns dropped)."""
    from pathlib import Path

    from natsynth.synth.synthesis import load_spec

    # the joint example too: its rows come from [[joint]] pairs (point_on_circle, joint_angle)
    for spec in ("fourbar_path.toml", "wiper_linkage1.toml", "rssr_function.toml", "slider_crank_inclined.toml"):
        p = Problem.from_model(load_spec(Path(__file__).parent.parent / "examples" / spec))
        x = p.x0 + RNG.normal(scale=0.1, size=p.nx)
        J = p.jacobian(x).toarray()
        fd = np.empty_like(J)
        for j in range(p.nx):
            e = np.zeros(p.nx)
            e[j] = 1e-6
            fd[:, j] = (p.residual(x + e) - p.residual(x - e)) / 2e-6
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-6)
