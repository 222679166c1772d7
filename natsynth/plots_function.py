"""Structural error of a function generator, per precision pair: what a least-squares design
(more pairs than link lengths) leaves, measured at each pair's own input angle."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .plots import _save, subplots


def structural_error(path: Path, title: str, input_deg: np.ndarray, target_deg: np.ndarray,
                     mujoco_deg: np.ndarray, solver_deg: np.ndarray | None = None,
                     labels: list[str] | None = None, tolerance_deg: float | None = None) -> None:
    """Bars of (output reached − output asked) per pair against the pair's input angle, MuJoCo's
    measure and (markers) the solver's; ``tolerance_deg`` as a band when the pairs have one.

    ``input_deg``, ``target_deg``, ``mujoco_deg``, ``solver_deg``: shape ``(P,)``, degrees (the
    output angle each side reaches at the pair's input, and the one the pair asks for)."""
    x = np.asarray(input_deg, float)
    err_mj = np.asarray(mujoco_deg, float) - np.asarray(target_deg, float)
    fig, ax = subplots(figsize=(7.0, 4.2))
    width = 0.6 * (np.min(np.diff(np.sort(x))) if x.size > 1 else 1.0)
    ax.bar(x, err_mj, width=width, color="tab:blue", alpha=0.7, label="MuJoCo")
    if solver_deg is not None:
        err_s = np.asarray(solver_deg, float) - np.asarray(target_deg, float)
        ax.plot(x, err_s, "kx", ms=8, label="solver")
    if tolerance_deg is not None:
        ax.axhspan(-tolerance_deg, tolerance_deg, color="tab:green", alpha=0.1, label="tolerance")
    for i, (xi, e, lab) in enumerate(zip(x, err_mj, labels or [f"P{i + 1}" for i in range(x.size)])):
        # a 1e-13 deg error printed as "+0.000°" reads as rounding: say its size; neighbours'
        # labels alternate in height so they do not overlap
        text = f"{e:+.3f}°" if abs(e) >= 5e-4 else f"{e:+.1e}°"
        ax.annotate(f"{lab}\n{text}", (xi, e), textcoords="offset points", xytext=(0, 4 + 14 * (i % 2)),
                    ha="center", va="bottom", fontsize=8)
    # the scale: at least the tolerance band (or 1e-6 deg), so an exact design shows as exact
    top = max(float(np.max(np.abs(err_mj))) if err_mj.size else 0.0, tolerance_deg or 0.0, 1e-6)
    ax.set_ylim(-1.6 * top, 1.9 * top)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("input angle of the pair [deg]")
    ax.set_ylabel("structural error: output reached − asked [deg]")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    _save(fig, Path(path))
