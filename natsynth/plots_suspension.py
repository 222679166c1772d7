"""Wheel-travel analysis plot: a grid of the main metrics vs travel (the Adams/Car /
OptimumKinematics layout), solver line and MuJoCo markers."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PANELS = ["camber_deg", "toe_deg", "caster_deg", "kpi_deg", "scrub_radius_mm", "trail_mm",
          "half_track_change_mm", "wheel_centre_x_mm", "roll_centre_z_mm", "camber_gain_deg_per_m",
          "bump_steer_deg_per_m", "motion_ratio"]


def plot_curves(solver: dict, mujoco: dict | None, path: str | Path, title: str) -> None:
    """Write the grid to ``path`` (PNG): metric on the y axis, wheel travel (mm) on the x axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [p for p in PANELS if p in solver]
    ncol = 4
    nrow = (len(names) + ncol - 1) // ncol
    fig, axs = plt.subplots(nrow, ncol, figsize=(4 * ncol, 2.8 * nrow), squeeze=False)
    t = np.asarray(solver["travel_mm"])
    for ax, name in zip(axs.flat, names):
        ax.plot(np.asarray(solver[name]), t, "-", color="C0", lw=1.5, label="solver")
        if mujoco is not None and name in mujoco:
            ax.plot(np.asarray(mujoco[name]), np.asarray(mujoco["travel_mm"]), "o", ms=3, mfc="none",
                    color="C3", label="MuJoCo")
        ax.set_xlabel(name)
        ax.set_ylabel("wheel travel, mm")
        ax.grid(alpha=0.3)
    for ax in list(axs.flat)[len(names):]:
        ax.axis("off")
    axs.flat[0].legend(fontsize=8)
    from .plots import title_text  # the hardpoint table's name: "$" is not mathtext, controls escaped

    fig.suptitle(title_text(title, 200))
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
