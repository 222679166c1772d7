"""Drive values as the run's lines show them: a precision point's (natsynth.checks.precision) in
the model's length unit, and zero when it is zero to rounding of the sweep's span; MuJoCo's branch
jumps (natsynth.checks.sweep_health) in the drive's unit, or "none"."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from natsynth.checks.precision import drive_text
from natsynth.checks.sweep_health import jumps_text


@pytest.mark.parametrize(("v", "unit", "text"), [
    (1.16411e-27, "m", "drive 0 m"),          # the five-link's solved equilibrium pose
    (-0.1, "m", "drive -0.1 m"),
    (1.9e-13, "m", "drive 0 m"),              # within 1e-12 x the 0.2 m span (2e-13)
    (2.5e-13, "m", "drive 2.5e-13 m"),        # beyond it: shown as it is
    (1e-9, "", "drive 1e-09 length units"),   # a unitless spec says so
])
def test_the_drive_is_shown_in_its_unit_and_zero_to_rounding(v, unit, text):
    assert drive_text(SimpleNamespace(unit=unit), v, -0.1, 0.1) == text


@pytest.mark.parametrize(("rotary", "unit", "at", "text"), [
    (False, "m", [], "none"),
    (True, "", [math.pi / 2, math.pi], "at drive 90, 180 deg"),
    (False, "mm", [float(i) for i in range(12)], "at drive 0, 1, 2, 3, 4, 5, 6, 7, 8, 9 mm (12 in all)"),
])
def test_branch_jumps_are_named_by_their_drive_in_its_unit(rotary, unit, at, text):
    ctx = SimpleNamespace(unit=unit, drive=SimpleNamespace(rotary=rotary))
    assert jumps_text(ctx, at) == text
