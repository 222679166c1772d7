"""The verdict of a run: its check lines, the table it prints and the ``validation.json`` it writes.

A :class:`Check` is one requirement measured once (value, tolerance, unit); the run is PASS only
when every requirement holds. A line marked ``info`` is a reported residual, not a requirement (a
least-squares target without a tolerance of its own). Long per-precision-point lists are
summarised on screen and kept whole in ``validation.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from natsynth.output_files import write_json

#: more precision-point lines than this are summarised on screen (all are in validation.json)
SUMMARY_LINES = 24


@dataclass
class Check:
    """One pass/fail line of a run."""

    group: str
    name: str
    value: float
    tolerance: float
    unit: str = ""
    detail: str = ""
    #: a reported residual, not a requirement: a least-squares target without a tolerance of its own
    info: bool = False

    @property
    def ok(self) -> bool:
        return self.info or bool(np.isfinite(self.value) and self.value <= self.tolerance)

    def to_dict(self) -> dict[str, Any]:
        return {"group": self.group, "name": self.name, "value": self.value,
                "tolerance": None if self.info else self.tolerance, "unit": self.unit, "ok": self.ok,
                "requirement": not self.info, "detail": self.detail}


@dataclass
class RunReport:
    """Every check line of a run, free-text notes, and the measured summaries that go into
    ``validation.json`` beside the lines (``data``: JSON-able values only)."""

    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)

    def add(self, *a: Any, **k: Any) -> Check:
        c = Check(*a, **k)
        self.checks.append(c)
        return c

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def to_dict(self, provenance: dict[str, Any] | None = None) -> dict[str, Any]:
        """What ``validation.json`` holds; ``provenance`` (natsynth.provenance) under its own key."""
        return {"ok": self.ok, "provenance": provenance, "checks": [c.to_dict() for c in self.checks],
                "notes": self.notes, **self.data}

    def write(self, path: Path, provenance: dict[str, Any] | None = None) -> None:
        """``validation.json`` (see :meth:`to_dict`)."""
        write_json(path, self.to_dict(provenance))

    def print_table(self, name: str, command: str = "run") -> None:
        """The run's table (``command``: the natsynth command that made it, run or check): every
        line (long per-precision-point lists summarised), the measured figures worth reading,
        RESULT, and every failed line again in full."""
        print(f"\nnatsynth {command}: {name} — checks")
        per_pp = [c for c in self.checks if c.name.startswith("P")]
        long = len(per_pp) > SUMMARY_LINES
        summarised = {id(c) for c in per_pp if c.ok} if long else set()  # by identity: linear in lines
        shown = [c for c in self.checks if id(c) not in summarised]
        w = max(len(c.name) for c in shown) if shown else 10
        for c in shown:
            print("  " + _line(c, w))
        if long:
            for g in dict.fromkeys(c.group for c in per_pp):
                lines = [c for c in per_pp if c.group == g]
                req = [c for c in lines if not c.info]
                worst = max(req, key=lambda c: c.value / c.tolerance if c.tolerance > 0 else math.inf,
                            default=None)
                print(f"  {g}: {len(lines)} precision-point lines — {sum(c.ok for c in req)} of {len(req)} "
                      f"requirements met, {len(lines) - len(req)} residuals reported"
                      + (f"; worst: {worst.name} {worst.value:.3g}{_unit(worst)} (tol {worst.tolerance:.3g})"
                         if worst else "") + "; every line is in validation.json")
        self._print_figures()
        print(f"  RESULT: {'PASS' if self.ok else 'FAIL'}")
        for c in self.checks:
            if not c.ok:
                print(f"  failed: {c.group}: {c.name}: {c.value:.6g} > {c.tolerance:.3g}{_unit(c)}"
                      + (f" {c.detail}" if c.detail else ""))

    def _print_figures(self) -> None:
        d = self.data
        for k, v in d.get("swing", {}).items():
            print(f"  {k}: MuJoCo swing {v['swing_deg']:.6f} deg ({v['min_deg']:.6f} .. {v['max_deg']:.6f})")
        mc = d.get("motion_check_solver")
        if mc:
            rl = mc.get("rod_length_ratio", {})
            km = mc.get("knuckle_moves", {})
            print("  rod length / original: " + ", ".join(f"{k} {v:.3f}" for k, v in rl.items()))
            print("  knuckle point moves [mm]: " + ", ".join(f"{k} {1000 * v:.1f}" for k, v in km.items()))
            if "rod_clearance" in mc:
                print(f"  closest rod approach (solver sweep): {1000 * mc['rod_clearance']:.2f} mm "
                      f"({' / '.join(mc.get('rod_clearance_pair') or [])})")
            if "worst_camber_error_deg" in mc:
                print(f"  worst |camber error| over the travel (solver): {mc['worst_camber_error_deg']:.4f} deg")
        if "min_rod_clearance_mm" in d:
            print(f"  closest rod approach (MuJoCo sweep): {d['min_rod_clearance_mm']:.2f} mm")
        bm = d.get("branches_mujoco")
        if bm:
            seq = bm.get("sequence", [])
            shown = " → ".join("P" + p for p in seq[:SUMMARY_LINES]) + (f" … ({len(seq)} in all)"
                                                                         if len(seq) > SUMMARY_LINES else "")
            lim = bm["limit_positions_deg"]
            where = (f"limit positions at {', '.join(f'{v:.4f}' for v in lim)} deg" if lim
                     else "no limit position (the input turns fully)")
            print(f"  MuJoCo circuit: {bm['message']}; {where}; precision points met in order: {shown}")


def _line(c: Check, w: int) -> str:
    """A check's line: the value in its unit (the tolerance is in the same unit), then the tolerance."""
    mark = "info" if c.info else ("ok  " if c.ok else "FAIL")
    tol = "residual, no tolerance" if c.info else f"tol {c.tolerance:.3g}"
    return (f"[{mark}] {c.group:<9} {c.name:<{w}}  {c.value:.3g}{_unit(c)} ({tol})"
            + (f"  — {c.detail}" if c.detail and (not c.ok or c.group in ('targets', 'branches')) else ""))


def _unit(c: Check) -> str:
    """`` unit`` after a number, or nothing for a count (a check without a unit)."""
    return f" {c.unit}" if c.unit else ""
