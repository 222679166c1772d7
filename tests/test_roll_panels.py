"""The single-corner roll sweep's wheel columns and the analysis grid's steer and roll rows."""

from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.suspension.hardpoints import load_hardpoints
from natsynth.synth.suspension.metrics import roll_curves, solver_curves

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "examples" / "suspensions" / "double_wishbone.toml"


def test_roll_wheel_columns_are_each_side_at_its_own_travel_and_mirror_in_roll():
    h = load_hardpoints(str(TABLE))
    phi = np.array([-3.0, -1.0, 0.0, 2.0, 3.0])     # unsorted travel per side: the columns are re-ordered
    r = roll_curves(h, phi)
    left = solver_curves(h, np.sort(r["left_travel_mm"]) * 1e-3)
    order = np.argsort(r["left_travel_mm"])
    np.testing.assert_allclose(r["left_camber_deg"][order], left["camber_deg"], atol=1e-12)
    np.testing.assert_allclose(r["left_toe_deg"][order], left["toe_deg"], atol=1e-12)
    # a mirrored axle: the right wheel at roll +phi is the left wheel at roll -phi (the sweep
    # solves each side's own table: the mirror is exact up to the Newton tolerance, ~1e-12 deg)
    flip = roll_curves(h, -phi)
    np.testing.assert_allclose(r["right_camber_deg"], flip["left_camber_deg"], atol=1e-9)
    np.testing.assert_allclose(r["right_toe_deg"], flip["left_toe_deg"], atol=1e-9)


@pytest.mark.slow  # the analyze tests draw the grid by default; its steer and roll rows in CI's slow set
def test_grid_has_a_row_per_sweep(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from natsynth import plots_suspension as ps

    h = load_hardpoints(str(TABLE))
    sol = solver_curves(h, np.linspace(-0.03, 0.03, 7))
    roll = roll_curves(h, np.linspace(-2, 2, 5))
    steer = {"rack_mm": np.linspace(-10, 10, 5), "steer_deg": np.linspace(-3, 3, 5), "toe_deg": np.zeros(5)}
    made = {}
    real = plt.subplots

    def spy(*a, **k):
        fig, axs = real(*a, **k)
        made["axs"] = axs
        return fig, axs

    monkeypatch.setattr(plt, "subplots", spy)
    ps.plot_curves(sol, None, tmp_path / "c.png", "t", [ps.steer_sweep(steer, None), ps.roll_sweep(roll)])
    axs = made["axs"]
    assert axs.shape == (5, 4)                        # 11 travel panels in 3 rows, then steer, then roll
    assert [a.get_xlabel() for a in axs[3][:2]] == ["rack travel, mm"] * 2
    assert not axs[3][2].axison                       # steer has two of its four columns here
    assert [a.get_ylabel() for a in axs[4]] == ps.ROLL_PANELS
    assert (tmp_path / "c.png").stat().st_size > 10_000
