"""A precision point's drive value as the run's lines show it (natsynth.checks.precision): in the
model's length unit, and zero when it is zero to rounding of the sweep's span."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from natsynth.checks.precision import drive_text


@pytest.mark.parametrize(("v", "unit", "text"), [
    (1.16411e-27, "m", "drive 0 m"),          # the five-link's solved equilibrium pose
    (-0.1, "m", "drive -0.1 m"),
    (1.9e-13, "m", "drive 0 m"),              # within 1e-12 x the 0.2 m span (2e-13)
    (2.5e-13, "m", "drive 2.5e-13 m"),        # beyond it: shown as it is
    (1e-9, "", "drive 1e-09 length units"),   # a unitless spec says so
])
def test_the_drive_is_shown_in_its_unit_and_zero_to_rounding(v, unit, text):
    assert drive_text(SimpleNamespace(unit=unit), v, -0.1, 0.1) == text
