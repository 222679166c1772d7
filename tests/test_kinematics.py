"""Kinematic analysis: closed-form agreement, limit positions, and no branch jumps."""

import math
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.analysis.kinematics import Analysis, Drive
from natsynth.synth.spec.load import solver_options
from natsynth.synth.synthesis import load_spec, synthesize

EX = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture(scope="module")
def fourbar():
    m = load_spec(EX / "fourbar_path.toml")
    r = synthesize(m, **solver_options(m))
    return m, r, Drive.from_meta(m.meta["drive"])


def _dyad_sign(c):
    a = np.subtract(c["2"], c["1"])
    b = np.subtract(c["B"], c["1"])
    return np.sign(a[0] * b[1] - a[1] * b[0])


def test_wiper_crank_sweep_matches_closed_form():
    m = load_spec(EX / "wiper_linkage1.toml")
    r = synthesize(m, **solver_options(m))
    d = r.design
    drive = Drive.from_meta(m.meta["drive"])
    an = Analysis(m, d, r.coordinates["1"], drive)
    th = np.linspace(0, 2 * math.pi, 73)
    sw = an.sweep(th)
    assert sw.complete
    A, B = np.array([0.0, 0.0]), np.array([36.0, 3.0])
    for t, c in zip(th, sw.coordinates):
        p1 = A + d["LA"] * np.array([math.cos(t), math.sin(t)])
        # rocker tip: circle(p1, L12) ∩ circle(B, L2B), the branch with the tip below B
        dv = B - p1
        dist = np.linalg.norm(dv)
        a = (d["L12"] ** 2 - d["L2B"] ** 2 + dist**2) / (2 * dist)
        h = math.sqrt(d["L12"] ** 2 - a**2)
        base = p1 + a * dv / dist
        perp = np.array([-dv[1], dv[0]]) / dist
        cands = [base + h * perp, base - h * perp]
        p2 = min(cands, key=lambda p: p[1])
        np.testing.assert_allclose(c["1"], p1, atol=1e-9)
        np.testing.assert_allclose(c["2"], p2, atol=1e-9)


def test_sweep_stops_at_the_limit_position_instead_of_jumping(fourbar):
    m, r, drive = fourbar
    an = Analysis(m, r.design, r.coordinates["1"], drive)
    # coarse request straight across the 72.2107° limit: the sweep must stop there
    sw = an.sweep(np.radians([45.0, 60.0, 72.0, 80.0]))
    assert list(sw.ok) == [True, True, True, False]
    assert "limit position" in sw.message
    stop = float(sw.message.split("drive ")[1].split(":")[0])
    assert math.degrees(stop) == pytest.approx(72.2107, abs=1e-3)
    # every accepted configuration stays on the starting branch (the dyad keeps its orientation)
    assert {_dyad_sign(c) for c in sw.coordinates} == {_dyad_sign(r.coordinates["1"])}


def test_a_large_step_near_the_limit_keeps_the_branch(fourbar):
    """One step from 60° to 72.2°, where both branches are close: continuation subdivides
    rather than letting Newton land on the other branch."""
    m, r, drive = fourbar
    an = Analysis(m, r.design, r.coordinates["1"], drive)
    sw = an.sweep(np.radians([60.0, 72.2]))
    assert sw.complete
    assert _dyad_sign(sw.coordinates[-1]) == _dyad_sign(r.coordinates["1"])
    # P5 (72.136°) lies on the *other* branch: the branch-0 configuration there is not P5
    an2 = Analysis(m, r.design, r.coordinates["1"], drive)
    sw2 = an2.sweep(np.array([drive.value(r.coordinates["5"])]))
    assert np.linalg.norm(np.subtract(sw2.coordinates[0]["3"], r.coordinates["5"]["3"])) > 0.1
