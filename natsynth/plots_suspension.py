"""Wheel-travel analysis plot: a grid of the main metrics vs travel (the Adams/Car /
OptimumKinematics layout), solver line and MuJoCo markers; with a steer or roll sweep, a row
per sweep below the travel panels (metric vs rack travel, metric vs body roll)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

PANELS = ["camber_deg", "toe_deg", "caster_deg", "kpi_deg", "scrub_radius_mm", "trail_mm",
          "half_track_change_mm", "wheel_centre_x_mm", "roll_centre_z_mm", "camber_gain_deg_per_m",
          "bump_steer_deg_per_m", "motion_ratio"]
#: the steer row (``analyze --rack``) and the roll row (``analyze --roll``): y columns drawn against
#: the sweep's own x column
STEER_PANELS = ["steer_deg", "toe_deg", "camber_deg", "wheel_centre_x_mm"]
ROLL_PANELS = ["left_camber_deg", "right_camber_deg", "left_toe_deg", "roll_centre_z_mm"]


@dataclass
class Sweep:
    """A second sweep drawn as a row of the grid: ``x`` its own abscissa column (``rack_mm``,
    ``roll_deg``), ``solver`` / ``mujoco`` its columns (``mujoco`` None: solver only)."""
    x: str
    label: str
    panels: list[str]
    solver: dict
    mujoco: dict | None = None


def steer_sweep(solver: dict, mujoco: dict | None) -> Sweep:
    return Sweep("rack_mm", "rack travel, mm", STEER_PANELS, solver, mujoco)


def roll_sweep(solver: dict) -> Sweep:
    return Sweep("roll_deg", "body roll, deg (ISO 8855: + right side down)", ROLL_PANELS, solver)


def _travel_row(axs, solver: dict, mujoco: dict | None, names: list[str]) -> None:
    t = np.asarray(solver["travel_mm"])
    for ax, name in zip(axs, names):
        ax.plot(np.asarray(solver[name]), t, "-", color="C0", lw=1.5, label="solver")
        if mujoco is not None and name in mujoco:
            ax.plot(np.asarray(mujoco[name]), np.asarray(mujoco["travel_mm"]), "o", ms=3, mfc="none",
                    color="C3", label="MuJoCo")
        ax.set_xlabel(name)
        ax.set_ylabel("wheel travel, mm")
        ax.grid(alpha=0.3)


def _sweep_row(axs, sw: Sweep) -> None:
    """Sweeps are drawn the usual way round (the sweep's input on x), unlike travel panels."""
    names = [p for p in sw.panels if p in sw.solver]
    for ax, name in zip(axs, names):
        ax.plot(np.asarray(sw.solver[sw.x]), np.asarray(sw.solver[name]), "-", color="C0", lw=1.5,
                label="solver")
        if sw.mujoco is not None and name in sw.mujoco:
            ax.plot(np.asarray(sw.mujoco[sw.x]), np.asarray(sw.mujoco[name]), "o", ms=3, mfc="none",
                    color="C3", label="MuJoCo")
        ax.set_xlabel(sw.label)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axs)[len(names):]:
        ax.axis("off")


def plot_curves(solver: dict, mujoco: dict | None, path: str | Path, title: str,
                sweeps: list[Sweep] | None = None) -> None:
    """Write the grid to ``path`` (PNG): metric on the y axis, wheel travel (mm) on the x axis,
    then one row per entry of ``sweeps``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ncol = 4
    names = [p for p in PANELS if p in solver]
    rows = (len(names) + ncol - 1) // ncol
    sweeps = sweeps or []
    fig, axs = plt.subplots(rows + len(sweeps), ncol, figsize=(4 * ncol, 2.8 * (rows + len(sweeps))),
                            squeeze=False)
    travel_axes = list(axs[:rows].flat)
    _travel_row(travel_axes, solver, mujoco, names)
    for ax in travel_axes[len(names):]:
        ax.axis("off")
    for i, sw in enumerate(sweeps):
        _sweep_row(axs[rows + i], sw)
    axs.flat[0].legend(fontsize=8)
    from .plots import title_text  # the hardpoint table's name: "$" is not mathtext, controls escaped

    fig.suptitle(title_text(title, 200))
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
