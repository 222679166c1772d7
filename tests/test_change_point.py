"""Four-bars a hair from the Grashof change point (s + l = p + q): the solver's circuit trace
against the closed form (tests/fourbar_closed_form.py, nothing of natsynth).

There two circuits pass within 2√δ of each other (a pinched figure eight). A pseudo-arclength
step longer than that gap used to land on the other lobe with a tangent that looked continuous:
a non-Grashof linkage 1e-5 from the change point was traced as a full turn, and a Grashof one
with precision points on both circuits as one circuit (no circuit defect). The step rule of
synth.analysis.circuits (h ≤ σ_min(Φ_y) / ‖∂Φ_y/∂y‖) keeps each step within its own lobe.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.analysis.branches import branch_report
from natsynth.synth.analysis.kinematics import Drive
from natsynth.synth.synthesis import load_spec

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fourbar_closed_form import classify  # noqa: E402

SPEC = Path(__file__).resolve().parent.parent / "examples" / "fourbar_path.toml"
A, B = np.array([0.0, 0.0]), np.array([10.0, 0.0])  # Example 1's pivots: ground 10
L13, L23 = 4.0, 5.0


def _circle_meet(p, r, q, s, side):
    d = float(np.linalg.norm(q - p))
    e = (q - p) / d
    x = (d * d + r * r - s * s) / (2 * d)
    return p + x * e + side * math.sqrt(r * r - x * x) * np.array([-e[1], e[0]])


def _case(eps: float, angles_deg: list[float], modes: list[int]):
    """Input 3, coupler 8, output 5 − eps, ground 10 (s + l − p − q = eps: > 0 non-Grashof), the
    coupler point 3 of Example 1's structure; a precision point per input angle, in assembly
    mode ``modes[i]``."""
    a, b, c = 3.0, 8.0, 5.0 - eps
    x = (L13**2 - L23**2 + b * b) / (2 * b)
    design = {"L1A": a, "L12": b, "L2B": c, "L13": L13, "L23": L23, "W": b * math.sqrt(L13**2 - x * x)}
    coords = {}
    for i, (th, mode) in enumerate(zip(np.radians(angles_deg), modes)):
        p1 = A + a * np.array([math.cos(th), math.sin(th)])
        p2 = _circle_meet(p1, b, B, c, mode)
        p3 = _circle_meet(p1, L13, p2, L23, 1)  # (2 − 1) × (3 − 1) = W > 0
        assert abs((p2 - p1)[0] * (p3 - p1)[1] - (p2 - p1)[1] * (p3 - p1)[0] - design["W"]) < 1e-9
        coords[str(i + 1)] = {"A": A.tolist(), "B": B.tolist(), "1": p1.tolist(), "2": p2.tolist(), "3": p3.tolist()}
    m = load_spec(SPEC).with_design(design)
    m.precision_points = list(coords)
    rep = branch_report(m, design, coords, Drive.from_meta(m.meta["drive"]))
    ref = classify([{k: np.asarray(v) for k, v in coords[p].items()} for p in coords], "A", "1", "2", "B")
    return rep, ref


def _agree(rep, ref):
    assert rep["full_rotation"] == ref["full_turn"]
    got = sorted(lm["drive_deg"] % 360.0 for lm in rep["limit_positions"])
    np.testing.assert_allclose(got, ref["ref_limits_deg"], atol=1e-6)  # limit refined to ~1e-12 rad
    assert rep["defects"] == ref["defects"]


@pytest.mark.parametrize("eps", [1e-5, -1e-5])
def test_one_circuit_near_the_change_point(eps):
    """Both sides of the change point, precision points on one assembly mode."""
    _agree(*_case(eps, [10, 40, 80, 120, 150], [1] * 5))


def test_points_on_both_circuits_near_the_change_point_are_a_circuit_defect():
    rep, ref = _case(-1e-5, [10, 40, 80, 120, 150], [1, 1, 1, -1, -1])
    assert ref["defects"] == ["circuit"]
    _agree(rep, ref)
    assert rep["circuits_found"] == 2


@pytest.mark.slow
@pytest.mark.parametrize("eps", [1e-2, 1e-3, 1e-4, 1e-6, 1e-7, -1e-3, -1e-7])
def test_near_the_change_point_at_every_distance(eps):
    _agree(*_case(eps, [10, 40, 80, 120, 150], [1] * 5))
    if eps < 0:
        _agree(*_case(eps, [10, 40, 80, 120, 150], [1, 1, 1, -1, -1]))
