"""The atlas figure of a homotopy run: its real, polished solutions drawn as ``natsynth explore``
draws a multi-start atlas (coupler curve over the declared input's circuit, the linkage at the
first precision point, the defects in the title), defect-free first. Each panel needs the
explore's classification (two circuit traces, seconds per design), so a run asks for it with
``report.atlas_panels`` (families/ninepoint.py: 12) and gets at most that many panels."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def draw(model, report, path: str | Path, panels: int) -> int:
    """atlas.png of up to ``panels`` real solutions of ``report``; returns the panels drawn."""
    from . import atlas, plots
    from .work import classify, size_of

    real = [s for s in report.real if s.polished]
    real.sort(key=lambda s: (not s.flags.get("defect_free"), s.flags.get("triple", 0), s.flags.get("cognate", 0),
                             s.flags.get("swapped", False)))
    sols = []
    for k, s in enumerate(real[:panels]):
        sols.append(atlas.Solution(np.asarray(list(s.design.values())), s.design, s.coordinates, k,
                                   size_of(s.coordinates[model.precision_points[0]]), starts=[k],
                                   flags=classify(model, s.design, s.coordinates), id=k + 1))
    free = sum(bool(s.flags.get("defect_free")) for s in real)
    plots.atlas_png(sols, model, str(path), max_panels=panels,
                    heading=f"{model.name}: {len(sols)} of {len(real)} real solutions ({free} defect-free for the "
                          f"declared input), defect-free first")
    return len(sols)
