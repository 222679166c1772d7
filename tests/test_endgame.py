"""The Cauchy endgame (synth.homotopy.endgame) and the path check (synth.homotopy.pathcheck) on
small systems whose roots, cycle numbers and multiplicities are known in closed form."""

from __future__ import annotations

import numpy as np
from natsynth.synth.homotopy import endgame as eg
from natsynth.synth.homotopy import pathcheck as pc
from natsynth.synth.homotopy import tracker as tr

# the endpoint is the mean of samples each corrected to the tracker's CORR_TOL (1e-8 relative):
# the mean can be no better than that, whatever the trapezoid rule's own error (r^16 ~ 1e-32)
TOL = 1e-8


def _homotopy(f, degrees):
    H, x0 = tr.total_degree(f, degrees, seed=3)
    return (lambda rows, x, t: H(x, t)), x0


def _cube(x):                       # x³: the root 0 of multiplicity 3
    return x**3, (3 * x**2)[:, :, None]


def _square_line(x):                # x², y − x − 1: (0, 1) of multiplicity 2
    one = np.ones(len(x))
    return (np.stack([x[:, 0]**2, x[:, 1] - x[:, 0] - 1], 1),
            np.stack([np.stack([2 * x[:, 0], 0 * one], 1), np.stack([-one, one], 1)], 1))


def _cube_parabola(x):              # x³, y² − 1 − x: (0, ±1), each of multiplicity 3
    one = np.ones(len(x))
    return (np.stack([x[:, 0]**3, x[:, 1]**2 - 1 - x[:, 0]], 1),
            np.stack([np.stack([3 * x[:, 0]**2, 0 * one], 1), np.stack([-one, 2 * x[:, 1]], 1)], 1))


def _line_as_quadric(x):            # x − 1 in a degree-2 slot: one path to 1, one to infinity
    return x - 1, np.ones((len(x), 1, 1), complex)


def test_a_triple_root_has_cycle_three_and_its_three_paths():
    H, x0 = _homotopy(_cube, [3])
    e = eg.cauchy(H, x0)
    # x³ = ε(1 − x³)·γ near t = 1: x ~ ε^(1/3), the three paths one cycle of three
    assert list(e.kind) == ["singular"] * 3 and list(e.cycle) == [3, 3, 3]
    assert np.abs(e.x).max() <= TOL
    assert list(eg.multiplicity(e.x)) == [3, 3, 3]


def test_a_double_root_of_a_two_unknown_system():
    H, x0 = _homotopy(_square_line, [2, 1])
    e = eg.cauchy(H, x0)
    assert list(e.kind) == ["singular"] * 2 and list(e.cycle) == [2, 2]
    assert np.abs(e.x - [0, 1]).max() <= TOL
    assert list(eg.multiplicity(e.x)) == [2, 2]


def test_two_triple_roots_three_paths_each():
    H, x0 = _homotopy(_cube_parabola, [3, 2])
    e = eg.cauchy(H, x0)
    assert set(e.kind) == {"singular"} and set(e.cycle) == {3}
    assert np.abs(e.x[:, 0]).max() <= TOL and np.abs(np.abs(e.x[:, 1]) - 1).max() <= TOL
    assert sorted(np.sign(e.x[:, 1].real)) == [-1, -1, -1, 1, 1, 1]
    assert set(eg.multiplicity(e.x)) == {3}


def test_a_path_to_infinity_and_a_regular_one():
    H, x0 = _homotopy(_line_as_quadric, [2])
    e = eg.cauchy(H, x0)
    # (x − 1)(1 + ε(x + 1)) = 0: x = 1, and x = −1 − 1/ε → ∞
    assert sorted(e.kind) == ["infinity", "regular"]
    reg = e.kind == "regular"
    assert abs(e.x[reg][0, 0] - 1) <= TOL and e.cycle[reg][0] == 1 and e.cond[reg][0] < 10
    assert np.isnan(e.x[~reg]).all()


def _circle_line(x, p):
    """x² + y² = p0, y = p1 x: two regular roots (a parameter system F(x, p) for the check)."""
    X, Y = x[:, 0], x[:, 1]
    f = np.stack([X**2 + Y**2 - p[:, 0], Y - p[:, 1] * X], 1)
    fx = np.stack([np.stack([2 * X, 2 * Y], 1), np.stack([-p[:, 1], np.ones(len(x))], 1)], 1)
    fp = np.zeros((len(x), 2, 2), complex)
    fp[:, 0, 0], fp[:, 1, 1] = -1, -X
    return f, fx, fp


def test_the_path_check_undoes_a_jump():
    # start: p0 = (2, 1) has roots ±(1, 1); a jump is simulated by giving path 1 path 0's
    # endpoint: the check must find the coincidence, re-track both and end them apart, at the
    # closed-form roots ±sqrt(p0 / (1 + p1²)) (1, p1) of the target
    p0, p1 = np.array([2.0, 1.0]), np.array([5.0, 2.0])
    x0 = np.array([[1, 1], [-1, -1]], complex)
    g = tr.random_gamma(4)
    r = tr.track_parameter(_circle_line, x0, p0, p1, gamma=g)
    assert r.ok.all()
    r.x[1] = r.x[0]
    c = pc.check(_circle_line, x0, p0, p1, g, r)
    assert c.complete and list(c.kind) == ["regular", "regular"] and set(c.how) == {"tight 1"}
    want = np.sqrt(5 / 5) * np.array([1, 2])
    got = sorted(c.x.real.tolist())
    assert np.allclose(got, [list(-want), list(want)], atol=1e-12)


def test_the_path_check_leaves_a_clean_route_alone_and_flags_an_unsettled_one():
    p0, p1 = np.array([2.0, 1.0]), np.array([5.0, 2.0])
    x0 = np.array([[1, 1], [-1, -1]], complex)
    g = tr.random_gamma(4)
    r = tr.track_parameter(_circle_line, x0, p0, p1, gamma=g)
    c = pc.check(_circle_line, x0, p0, p1, g, r)
    assert list(c.how) == ["direct", "direct"] and c.complete
    # a fallback that offers nothing leaves a path that cannot be settled unresolved: here a
    # start that is no solution at p0 (Newton fails at once), so no rule can track it
    bad = x0.copy()
    bad[1] = [3, -7]
    rb = tr.track_parameter(_circle_line, bad, p0, p1, gamma=g)
    cb = pc.check(_circle_line, bad, p0, p1, g, rb, fallback=lambda idx: None)
    assert not cb.complete and cb.kind[1] == "unresolved" and cb.kind[0] == "regular"
    assert any("no fallback" in s for s in cb.log)
