"""``tune.png``: each targeted metric before and after ``natsynth tune``, with its target band."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .plots import _save, subplots, title_text


def before_after(path: Path, title: str, before: dict[str, np.ndarray], after: dict[str, np.ndarray],
                 targets: list[dict[str, Any]], after_label: str = "tuned (MuJoCo)") -> None:
    """One panel per targeted metric over the wheel travel: the table as given (solver, dotted), the
    tuned table (``after``: MuJoCo's analysis, markers) and each target's band, value ± tolerance
    over its travel (a point target: a bar). ``targets``: tune.json's target entries."""
    metrics = list(dict.fromkeys(t["metric"] for t in targets))
    fig, axes = subplots(1, len(metrics), figsize=(6.2 * len(metrics), 4.4), squeeze=False)
    for ax, m in zip(axes[0], metrics):
        ax.plot(before["travel_mm"], before[m], ":", lw=2, color="tab:gray", label="as given (solver)")
        step = max(len(after["travel_mm"]) // 40, 1)
        ax.plot(after["travel_mm"][::step], np.asarray(after[m])[::step], "o-", ms=3.5, mfc="none", lw=1,
                color="tab:blue", label=after_label)
        for i, t in enumerate(t for t in targets if t["metric"] == m):
            lo, hi = t["travel_mm"]
            if hi - lo < 1e-9:
                lo, hi = lo - 1.0, hi + 1.0   # a point target: a bar 2 mm wide
            ax.fill_between([lo, hi], t["value"] - t["tolerance"], t["value"] + t["tolerance"], color="tab:green",
                            alpha=0.25, label="target ± tolerance" if i == 0 else None)
        ax.set_xlabel("wheel travel [mm]")
        ax.set_ylabel(m)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title_text(title))
    _save(fig, Path(path))
