"""The solver-MuJoCo agreement of velocity columns (natsynth.analyze.agreement, IC_NOTE): instant
centres after their 1 m lever and the *_deg_per_m gradients are compared as the position or angle
difference that would produce them over the difference stations, so MuJoCo's settling noise
(~1e-10 deg in the angles) passes wherever the machine puts its last bits, and a real error in a
rate still fails."""

from __future__ import annotations

import numpy as np
import pytest

from natsynth.analyze import agreement
from natsynth.axle_mujoco import agreement as axle_agreement

HALF = np.full(3, 1e-3)  # ± 1 mm difference stations (synth.suspension.metrics.DELTA)


def _cols(**kw):
    base = {"camber_deg": [0.0, 0.1, 0.2], "camber_gain_deg_per_m": [-20.0] * 3,
            "fvic_y_mm": [2900.0] * 3, "fvic_z_mm": [300.0] * 3, "wheel_centre_y_mm": [750.0] * 3,
            "wheel_centre_z_mm": [300.0] * 3, "roll_centre_z_mm": [60.0] * 3}
    base.update(kw)
    return {k: np.asarray(v, float) for k, v in base.items()}


def test_an_angle_noise_of_2e_10_deg_differenced_over_2_mm_passes_1e_6():
    # a 2e-10 deg camber difference at the ± 1 mm stations: gradient off by 1e-7 deg/m, the
    # centre 2.15 m from the wheel centre off by 2.15^2 x 2e-10 deg/(2 mm) in rad ≈ 8.1e-6 mm
    dom = np.radians(2e-10) / 2e-3
    lever = 2150.0
    sol = _cols()
    mj = _cols(camber_gain_deg_per_m=[-20.0 + 1e-7] * 3, fvic_y_mm=[2900.0 + lever**2 / 1e3 * dom] * 3)
    raw = agreement(sol, mj)
    assert raw["fvic_y_mm"] > 1e-6            # the difference as it stood: read as a disagreement
    got = agreement(sol, mj, HALF)
    assert got["fvic_y_mm"] == pytest.approx(1e3 * dom * 1e-3, rel=1e-6) and got["fvic_y_mm"] < 1e-6
    assert got["camber_gain_deg_per_m"] == pytest.approx(1e-10, rel=1e-5)


def test_a_real_rate_error_still_fails_and_positions_are_as_they_are():
    sol = _cols()
    mj = _cols(camber_gain_deg_per_m=[-20.01] * 3, camber_deg=[0.0, 0.1, 0.2 + 2e-6])
    got = agreement(sol, mj, HALF)
    assert got["camber_gain_deg_per_m"] == pytest.approx(1e-5, rel=1e-6) and got["camber_gain_deg_per_m"] > 1e-6
    assert got["camber_deg"] == pytest.approx(2e-6, rel=1e-6)   # a position column: its own difference


def test_the_axle_takes_the_same_rule_on_each_sides_columns():
    sol = {f"{s}_{k}": v for s in ("left", "right") for k, v in _cols().items()}
    mj = {**sol, "left_camber_gain_deg_per_m": sol["left_camber_gain_deg_per_m"] + 1e-3}
    assert axle_agreement(sol, mj, 1e-3)["left_camber_gain_deg_per_m"] == pytest.approx(1e-6, rel=1e-6)
    assert axle_agreement(sol, mj)["left_camber_gain_deg_per_m"] == pytest.approx(1e-3, rel=1e-6)
