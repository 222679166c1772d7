"""Continuation over precision points (paper §3.4): solve a growing set of precision points in
turn, each stage started from the previous design."""

from __future__ import annotations

import copy
import math
from typing import Any

from ..core.errors import SpecError
from ..core.model import Entity, Model, _at_pps, _has_at


def restrict(model: Model, keep: list[str]) -> Model:
    """The model with only the precision points ``keep`` (their order kept); per-point fields
    (``{pp: ...}`` tables, ``at`` lists) are cut to match, rows left without a point dropped."""
    keep = [p for p in model.precision_points if p in set(keep)]
    m = Model(model.dim, keep, name=model.name)
    m.design = copy.deepcopy(model.design)
    m.meta = model.meta
    for e in model.entities.values():
        m.entities[e.name] = Entity(e.name, e.vector, e.kind, value=e.value,
                                    initial={p: e.initial[p] for p in keep} if e.initial else {})
    allp = set(model.precision_points)
    for c in model.constraints:
        at = c.at
        if at is not None:
            at = [p for p in at if p in keep]
            if not at:
                continue
        if _has_at(c.fields) and not _at_pps(c.fields) <= set(keep):
            continue
        fields = {k: ({p: x for p, x in v.items() if p in keep}
                      if isinstance(v, dict) and v and set(map(str, v)) <= allp else v)
                  for k, v in c.fields.items()}
        m.add(c.kind, weight=c.weight, label=c.label, at=at, **fields)
    return m


def continuation_stages(model: Model, travel: dict[str, float], reference: str,
                        setting: Any) -> list[list[str]]:
    """Precision-point sets to solve in turn (§3.4): the reference first, then the others in
    order of travel from it. ``setting``: false (one stage), true (up to 4 stages), a number of
    stages, or explicit lists of precision points (each stage must contain the previous one)."""
    pps = model.precision_points
    if not setting:
        return [list(pps)]
    if isinstance(setting, list):
        stages = [[str(p) for p in s] for s in setting]
        for s in stages:
            for p in s:
                if p not in pps:
                    raise SpecError("solver.continuation", f"unknown precision point {p!r}")
        if set(stages[-1]) != set(pps):
            stages.append(list(pps))
        return stages
    n = 4 if setting is True else int(setting)
    dist = {p: abs(travel[p] - travel[reference]) for p in pps}
    levels = sorted({round(d, 12) for p, d in dist.items() if p != reference})
    if not levels:
        return [list(pps)]
    n = max(1, min(n, len(levels)))
    cuts = [levels[int(math.ceil((i + 1) * len(levels) / n)) - 1] for i in range(n)]
    stages = [[reference]] + [[p for p in pps if p == reference or round(dist[p], 12) <= c]
                              for c in cuts]
    return stages
