"""Four-bar classification shared by every atlas (multi-start and homotopy)."""

from __future__ import annotations


def grashof(lengths: dict[str, float], rel_tol: float = 1e-9) -> str:
    """Grashof type of a four-bar from its link lengths ``{"ground", "input", "coupler",
    "output"}`` (s + l vs p + q; the shortest link decides which link turns fully)."""
    L = sorted(lengths.values())
    s, p, q, lng = L
    excess = (s + lng) - (p + q)
    if abs(excess) <= rel_tol * lng:
        return "change-point"
    if excess > 0:
        return "non-Grashof (triple rocker)"
    shortest = min(lengths, key=lengths.get)
    return {"ground": "Grashof double crank", "input": "Grashof crank-rocker",
            "coupler": "Grashof double rocker", "output": "Grashof rocker-crank"}[shortest]
