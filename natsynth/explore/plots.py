"""Figures: the atlas (one panel per distinct solution) and the sensitivity / Monte-Carlo plots."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from natsynth.synth.core.model import Model


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def atlas_png(sols: list, model: Model, path: str, max_panels: int = 36, heading: str | None = None) -> None:
    """Each solution's probe-point curve over the declared input's circuit, its precision points
    (numbered), the linkage at the first precision point; a red title for a defective one."""
    plt = _plt()
    shown = sols[:max_panels]
    n = max(len(shown), 1)
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.4 * rows), squeeze=False)
    pp0 = model.precision_points[0]
    bodies = model.meta.get("body", [])
    for ax in axes.flat:
        ax.set_axis_off()
    if not shown:
        axes[0, 0].text(0.5, 0.5, "no exact solution found", ha="center", va="center")
    for ax, s in zip(axes.flat, shown):
        ax.set_axis_on()
        f = s.flags
        probe = f.get("probe")
        if f.get("curve"):
            c = np.asarray(f["curve"])
            ax.plot(c[:, 0], c[:, 1], "-", color="tab:blue", lw=1.0)
        cfg = s.coordinates[pp0]
        for b in bodies:
            pts = [p for p in b.get("points", []) if p in cfg and not model.entities[p].vector]
            if len(pts) >= 2:
                xy = np.array([cfg[p][:2] for p in pts + ([pts[0]] if len(pts) > 2 else [])])
                ax.plot(xy[:, 0], xy[:, 1], "-o", color="0.5", ms=2.5, lw=1.0)
        if probe is not None:
            P = np.array([s.coordinates[p][probe][:2] for p in model.precision_points])
            ax.plot(P[:, 0], P[:, 1], "k+", ms=8)
            for p, xy in zip(model.precision_points, P):
                ax.annotate(f"P{p}", xy, textcoords="offset points", xytext=(3, 3), fontsize=7)
        d0 = (f.get("drives") or [{}])[0]
        defects = "+".join(d0.get("defects", [])) or "defect-free"
        bad = not s.defect_free
        title = f"#{s.id} ×{s.count}  {defects}"
        if s.mirror_of:
            title += f" (mirror of #{s.mirror_of})"
        ax.set_title(title, fontsize=8, color="tab:red" if bad else "tab:green")
        sub = f"{f.get('grashof', '')}, μmin {f.get('min_transmission_deg', math.nan):.1f}°"
        ax.text(0.02, 0.02, sub, transform=ax.transAxes, fontsize=6.5, color="0.3")
        if bad:
            ax.text(0.98, 0.98, "✗", transform=ax.transAxes, ha="right", va="top", color="tab:red", fontsize=14)
        ax.set_aspect("equal", adjustable="datalim")
        ax.tick_params(labelsize=6)
    fig.suptitle(heading or f"{model.name}: {len(sols)} distinct exact solutions "
                 f"({sum(s.defect_free for s in sols)} defect-free for the declared input)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def bars_png(rows: list[dict[str, Any]], metric: str, path: str, top: int = 15, label: str | None = None) -> None:
    """Horizontal bars of the largest |d metric / d parameter| (sensitivity ranking); ``label``:
    the x axis with its unit, a rate (e.g. "camber at full bump [deg per mm of the coordinate]")."""
    plt = _plt()
    r = sorted(rows, key=lambda x: -abs(x[metric]))[:top][::-1]
    fig, ax = plt.subplots(figsize=(6.5, 0.3 * len(r) + 1.2))
    ax.barh([x["parameter"] for x in r], [x[metric] for x in r], color="tab:blue")
    ax.set_xlabel(label or f"d {metric} / d parameter")
    ax.axvline(0, color="0.3", lw=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def band_png(travel: np.ndarray, bands: dict[str, dict[str, np.ndarray]], path: str, title: str) -> None:
    """Monte-Carlo band (min-max and ±2σ) beside the linearised ±2σ band, per quantity."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(bands), figsize=(4.2 * len(bands), 3.4), squeeze=False)
    for ax, (q, b) in zip(axes[0], bands.items()):
        ax.fill_between(travel, b["mc_min"], b["mc_max"], color="tab:blue", alpha=0.2, label="MC min-max")
        ax.plot(travel, b["mc_mean"] + 2 * b["mc_std"], "b-", lw=1, label="MC ±2σ")
        ax.plot(travel, b["mc_mean"] - 2 * b["mc_std"], "b-", lw=1)
        ax.plot(travel, b["nominal"] + 2 * b["lin_std"], "r--", lw=1, label="linearised ±2σ")
        ax.plot(travel, b["nominal"] - 2 * b["lin_std"], "r--", lw=1)
        ax.plot(travel, b["nominal"], "k-", lw=0.8, label="nominal")
        ax.set_xlabel("wheel travel [mm]")
        ax.set_ylabel(q)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def tornado_png(rows: list[dict[str, Any]], col: str, path: str, title: str, top: int = 15) -> None:
    """Tornado chart of a table sensitivity: per coordinate (largest effect on top) the change of
    ``col`` per +1 mm at full rebound and at full bump (``{col}_per_mm_rebound`` / ``_bump``)."""
    plt = _plt()
    lo, hi = f"{col}_per_mm_rebound", f"{col}_per_mm_bump"
    r = sorted(rows, key=lambda x: -max(abs(x[lo]), abs(x[hi])))[:top][::-1]
    y = np.arange(len(r))
    fig, ax = plt.subplots(figsize=(7.0, 0.32 * len(r) + 1.4))
    ax.barh(y - 0.2, [x[lo] for x in r], height=0.4, color="tab:blue", label="full rebound")
    ax.barh(y + 0.2, [x[hi] for x in r], height=0.4, color="tab:orange", label="full bump")
    ax.set_yticks(y, [x["coordinate"] for x in r], fontsize=7)
    ax.axvline(0, color="0.3", lw=0.8)
    ax.set_xlabel(f"d {col} per +1 mm of the coordinate")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
