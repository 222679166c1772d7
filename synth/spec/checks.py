"""Small checks shared by the spec section schemas: each raises SpecError naming the field."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.errors import SpecError
from ..core.model import Model

BIG = 1e12  # largest magnitude of any number in a spec (as for coordinates)
NOT_READ = {
    "drive.steps": "is not read by natsynth; the sweep density is [validate] steps (or --steps)",
    "wheel.targets": "is not read by natsynth; wheel targets go in [validate] targets.point / "
                     "targets.bound",
}


def check_keys(d: dict, allowed: set[str], where: str) -> None:
    for k in d:
        if k not in allowed:
            key = f"{where}.{k}"
            raise SpecError(key, NOT_READ.get(key, f"unknown field; allowed: {', '.join(sorted(allowed))}"))


def as_table(v: Any, where: str) -> dict:
    if not isinstance(v, dict):
        raise SpecError(where, f"expected a table, got {type(v).__name__}")
    return v


def number(v: Any, where: str, *, lo: float = -BIG, hi: float = BIG, lo_open: bool = False,
         integer: bool = False) -> Any:
    """A finite number in [lo, hi] (or (lo, hi] with ``lo_open``); a whole number if ``integer``."""
    ok = not isinstance(v, bool) and isinstance(v, int if integer else (int, float))
    if ok:
        try:
            x = float(v)
        except OverflowError:
            ok = False
        else:
            ok = math.isfinite(x) and (lo < x if lo_open else lo <= x) and x <= hi
    if not ok:
        what = "a whole number" if integer else "a finite number"
        if lo <= -BIG and hi >= BIG:
            rng = f"(|value| ≤ {BIG:g})"
        elif hi >= BIG:
            rng = f"{'>' if lo_open else '≥'} {lo:g}"
        else:
            rng = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise SpecError(where, f"expected {what} {rng}, got {v!r}")
    return int(v) if integer else float(v)


def boolean(v: Any, where: str) -> bool:
    if not isinstance(v, bool):
        raise SpecError(where, f"expected true or false, got {v!r}")
    return v


def choice(v: Any, where: str, options: tuple[str, ...]) -> str:
    if v not in options:
        raise SpecError(where, f"expected {' or '.join(repr(o) for o in options)}, got {v!r}")
    return v


def point_names(v: Any, where: str, model: Model, points_only: bool = True) -> list[str]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v:
        raise SpecError(where, f"expected point names, got {v!r}")
    for n in v:
        if not isinstance(n, str) or n not in model.entities:
            raise SpecError(where, f"unknown point {n!r}")
        if points_only and model.entities[n].vector:
            raise SpecError(where, f"{n!r} is a vector, expected a point")
    return v


def point_name(v: Any, where: str, model: Model) -> str:
    """One point name (not a list)."""
    if not isinstance(v, str):
        raise SpecError(where, f"expected one point name, got {v!r}")
    return point_names(v, where, model)[0]


def pair(v: Any, where: str, lo: float = -BIG, hi: float = BIG, strict: bool = True) -> list[float]:
    if not isinstance(v, list) or len(v) != 2:
        raise SpecError(where, f"expected [low, high], got {v!r}")
    a, b = (number(x, f"{where}[{i}]", lo=lo, hi=hi) for i, x in enumerate(v))
    if a > b or (strict and a == b):
        raise SpecError(where, f"expected [low, high] with low {'<' if strict else '≤'} high, got {v!r}")
    return [a, b]


def model_size(model: Model) -> float:
    """Size of the mechanism for bounds: the largest coordinate extent or magnitude of any numeric
    fixed, initial or prescribed point coordinate (at least 1e-9)."""
    rows = []
    for e in model.entities.values():
        if e.vector:
            continue
        if e.kind == "fixed":
            if all(not isinstance(v, str) for v in e.value or []):
                rows.append(np.asarray(e.value, float))
        else:
            rows.extend(np.asarray(c, float) for c in e.initial.values())
    if not rows:
        return 1.0
    p = np.array(rows)
    return max(float(np.ptp(p, axis=0).max()), float(np.abs(p).max()), 1e-9)
