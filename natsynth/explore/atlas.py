"""Merge multi-start results into an atlas of distinct solutions; write solutions.csv, discovery.csv.

Determinism: starts are merged in start order (the first start that found a solution gives its
values), rows are sorted by (defect-free first, found by more starts, design values rounded to
9 significant digits), and numbers are written with 9 significant digits, so the same seed gives
the same files whatever the number of workers or the batch size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from natsynth.synth.core.model import Model


@dataclass
class Solution:
    """A distinct exact solution and what was learnt about it."""

    key: np.ndarray
    design: dict[str, float]
    coordinates: dict[str, dict[str, list[float]]]
    first_start: int
    size: float
    starts: list[int] = field(default_factory=list)
    flags: dict[str, Any] = field(default_factory=dict)
    id: int = 0
    mirror_of: int | None = None
    proof: dict[str, Any] | None = None

    @property
    def count(self) -> int:
        return len(self.starts)

    @property
    def defect_free(self) -> bool:
        d = self.flags.get("drives") or []
        return bool(d) and d[0]["ok"]


def same(a: np.ndarray, b: np.ndarray, size: float, tol: float) -> bool:
    """Equal to ``tol`` relative to the mechanism size (or to the value, for areas and the like)."""
    scale = np.maximum(size, np.maximum(np.abs(a), np.abs(b)))
    return bool(np.all(np.abs(a - b) <= tol * scale))


def merge(records: list[dict[str, Any]], tol: float = 1e-6) -> tuple[list[Solution], list[int | None]]:
    """Distinct exact solutions in start order, and for every start the index of its solution
    (None: not an exact solution)."""
    sols: list[Solution] = []
    which: list[int | None] = []
    for r in sorted(records, key=lambda r: r["start"]):
        if not r.get("exact"):
            which.append(None)
            continue
        k = np.asarray(r["key"], float)
        for i, s in enumerate(sols):
            if same(k, s.key, s.size, tol):
                s.starts.append(r["start"])
                which.append(i)
                break
        else:
            sols.append(Solution(k, r["design"], r["coordinates"], r["start"], r["size"], [r["start"]]))
            which.append(len(sols) - 1)
    return sols, which


def name_mirrors(sols: list[Solution], model: Model, tol: float = 1e-6) -> None:
    """A solution whose design variables equal another's up to sign (a signed area, a side of a
    dyad) is that one's mirror image: the same links assembled the other way round."""
    names = list(model.design)
    for i, s in enumerate(sols):
        a = np.array([s.design[n] for n in names])
        for t in sols[:i]:
            b = np.array([t.design[n] for n in names])
            if same(np.abs(a), np.abs(b), s.size, tol) and not same(a, b, s.size, tol):
                s.mirror_of = t.id
                break


def order(sols: list[Solution], model: Model) -> list[Solution]:
    names = list(model.design)
    out = sorted(sols, key=lambda s: (not s.defect_free, -s.count,
                                      tuple(float(f"{s.design[n]:.9g}") for n in names)))
    for i, s in enumerate(out, 1):
        s.id = i
    return out


def discovery(which: list[int | None], sols_in_start_order: list[Solution]) -> list[tuple[int, int, int]]:
    """(starts so far, distinct solutions so far, defect-free so far) after every start."""
    seen: set[int] = set()
    free = 0
    rows = []
    for n, w in enumerate(which, 1):
        if w is not None and w not in seen:
            seen.add(w)
            free += sols_in_start_order[w].defect_free
        rows.append((n, len(seen), free))
    return rows


def _unit_columns(model: Model) -> dict[str, str]:
    """Column headers: a design variable named as in the spec, with its unit as the last ``_`` part
    when the spec has ``[mechanism] units`` (``a_mm``, an area ``k_mm2``, ``ratio_1`` not a length);
    the values are written in that unit (the spec's own, :func:`synth.spec.units.design_to_spec`)."""
    from natsynth.synth.spec.units import design_unit

    out = {}
    for n in model.design:
        u = design_unit(model, n).replace("^", "")
        out[n] = f"{n}_{u}" if u else n
    return out


def _g(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.9g}"
    return str(v)


def solutions_csv(sols: list[Solution], model: Model, baseline: dict[str, float] | None) -> str:
    cols = _unit_columns(model)
    head = ["id", "starts_found", "first_start", "defect_free", *cols.values(), "defects", "limits_deg",
            "branches", "sequence", "other_drives", "grashof", "min_transmission_deg", "link_ratio",
            "baseline", "baseline_distance_rel", "mirror_of", "mujoco_proof"]
    from natsynth.synth.spec.units import design_to_spec
    from natsynth.validate.tables import rows_text

    rows = []
    for s in sols:
        f = s.flags
        d0 = (f.get("drives") or [{}])[0]
        others = "; ".join(f"{d['drive']}: {'+'.join(d['defects']) or 'ok'}" for d in (f.get("drives") or [])[1:])
        dist = baseline_distance(s, baseline) if baseline else None
        proof = "" if s.proof is None else ("PASS" if s.proof["ok"] else "FAIL")
        rows.append([s.id, s.count, s.first_start, _g(s.defect_free),
                     *(_g(float(s.design[n]) * design_to_spec(model, n)) for n in cols),
                    "+".join(d0.get("defects", [])) or ("none" if d0 else "n/a"),
                    " ".join(f"{v:.6f}" for v in d0.get("limits_deg", [])),
                    " ".join(str(b) for b in d0.get("branches", [])), " ".join(d0.get("sequence", [])),
                    others, f.get("grashof", "n/a"), _g(f.get("min_transmission_deg")), _g(f.get("link_ratio")),
                    _g(dist is not None and dist <= 1e-6), _g(dist), _g(s.mirror_of), proof])
    return rows_text(head, rows)


def baseline_distance(s: Solution, baseline: dict[str, float]) -> float:
    """Largest design-variable difference from the baseline, relative to the mechanism size (or
    to the value, for areas)."""
    return max(abs(s.design[n] - v) / max(s.size, abs(v)) for n, v in baseline.items() if n in s.design)


def discovery_csv(rows: list[tuple[int, int, int]]) -> str:
    from natsynth.validate.tables import rows_text

    return rows_text(["starts", "distinct_solutions", "defect_free"], rows)
