"""angle2d's measure with its temporaries reused, and of its arguments gathered its own way (the
verdict's gathering per target group, kept on its plan): the numbers of the formula as it was written, to
the bit (the same operations in the same order; an in-place ufunc rounds as the out-of-place one)."""

import numpy as np
import pytest
from natsynth.synth.core.constraints.angle2d import Angle2D


def _written(p, o, L, psi):
    """The measure as written before (the reference): arctan2, wrap, degrees, norm − |L|."""
    d = p - o
    off = np.arctan2(d[:, 1], d[:, 0]) - psi[:, 0]
    off = (off + np.pi) % (2 * np.pi) - np.pi
    radius = np.abs(L[:, 0])
    return np.degrees(off), np.linalg.norm(d, axis=1) - radius, radius


@pytest.mark.parametrize("R", [1, 5, 32, 33, 400])  # the Python floats' rows and numpy's
def test_angle2d_measure_is_the_written_formula_to_the_bit(R):
    rng = np.random.default_rng(7 + R)
    p, o = rng.standard_normal((R, 2)) * 3, rng.standard_normal((R, 2))
    L = rng.standard_normal((R, 1)) * 2  # negative lengths too (|L| is the radius)
    psi = rng.uniform(-9, 9, (R, 1))  # beyond ±π: the wrap is exercised
    special = [np.pi, -np.pi, 0.0, 3 * np.pi, np.nan][:R]
    psi[:len(special), 0] = special
    o[:min(R, 2)] = p[:min(R, 2)]  # d = 0: arctan2(0, 0)
    if R > 3:
        p[3, 0] = np.inf
    kind = Angle2D(2)
    with np.errstate(invalid="ignore"):
        want = _written(p, o, L, psi)
        z = np.concatenate([p, o, L, psi], axis=1).ravel()  # the rows side by side
        ix = np.arange(z.size).reshape(R, 6)
        index = [ix[:, 0:2].copy(), ix[:, 2:4].copy(), ix[:, 4:5].copy(), ix[:, 5:6].copy()]
        got = (kind.measure([p, o, L, psi]), kind.measure_gathered(z, kind.measure_index(index)))
    for m in got:
        assert m["unit"] == "deg"
        for v, ref in zip((m["off"], m["radius_off"], m["radius"]), want):
            assert np.asarray(v, float).tobytes() == ref.tobytes()
    assert type(got[1]["off"]) is list
    assert (np.abs(want[0][np.isfinite(want[0])]) <= 180).all()


def test_the_plan_gathers_only_what_the_kind_measures_gathered():
    """The verdict's plan keeps angle2d's own gathering of its target arguments (point, origin,
    and length and ψ side by side: what the four per-argument indices select) and nothing for
    every other kind."""
    from pathlib import Path

    from natsynth.synth import load_spec
    from natsynth.synth.core.problem import Problem
    from natsynth.synth.solvers.outcome import _plan

    root = Path(__file__).resolve().parent.parent
    seen = set()
    for name in ("wiper_linkage1.toml", "fourbar_path.toml"):
        p = Problem.from_model(load_spec(root / "examples" / name))
        z = p.z(p.x0)
        for kind, index, _, _, gathered in _plan(p).target_groups:
            seen.add(kind.name)
            if kind.name == "angle2d":
                a, b, lp = gathered
                assert np.array_equal(z[a], z[index[0]]) and np.array_equal(z[b], z[index[1]])
                assert np.array_equal(z[lp], np.concatenate([z[index[2]], z[index[3]]], axis=1))
            else:
                assert gathered is None
    assert "angle2d" in seen and len(seen) > 1
