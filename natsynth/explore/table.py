"""``natsynth sensitivity | montecarlo HARDPOINTS.toml``: the hardpoint-table path, table semantics
(a point moves, the links follow: :mod:`synth.suspension.table_sensitivity`). Any point of the
table — chassis, upright or spin axis — and any coordinate; travel ``--travel LO HI`` in mm from
design; ``--realign toe|camber|toe+camber`` holds the design toe / camber at the baseline's.
Results per mm of a table coordinate (the table's unit is mm; SI inside)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from natsynth.errors import CLIError

METRIC_COLS = (("camber", "camber_deg"), ("toe", "toe_deg"), ("y", "wheel_centre_y_mm"))
ENDS = (("rebound", 0), ("design", 1), ("bump", 2))
REALIGN_CHOICES = ("toe", "camber", "toe+camber")
#: a table's travel without --travel (mm from design): a road car's corner reaches it
DEFAULT_TRAVEL_MM = (-50.0, 50.0)


def is_table(path: str) -> bool:
    """A hardpoint table (``architecture = ...`` at the top), not a natural-coordinate spec."""
    from natsynth.synth.core.errors import SpecError
    from natsynth.synth.spec.files import read_toml

    if not Path(path).is_file():
        return False
    try:
        doc = read_toml(path)
    except SpecError:
        return False
    return "architecture" in doc and "mechanism" not in doc


def load(path: str):
    """The checked table (one line, exit 2, when it does not read, assemble or is not rigid)."""
    from ..analyze import _load

    return _load(path, False, None)[0]


def travel_of(path: str, h, travel: list[float] | None) -> np.ndarray:
    """``--travel LO HI`` (mm) → (LO, 0, HI) in m, checked: reachable by the table's sweep."""
    from natsynth.synth.suspension.metrics import TravelNotReached, solver_curves

    from ..analyze import check_ranges

    travel = list(DEFAULT_TRAVEL_MM) if travel is None else travel
    if len(travel) != 2:
        raise CLIError(f"--travel: a hardpoint table needs two values LO HI (mm from design), got {len(travel)}")
    check_ranges((travel[0], travel[1]), 2, 1.0, None, None)
    t = np.array([travel[0], 0.0, travel[1]]) * 1e-3
    try:
        solver_curves(h, t)
    except TravelNotReached as e:
        raise CLIError(f"{path}: --travel: {e}") from None
    return t


def kinematic_points(h) -> list[str]:
    """The table's points that carry the linkage (chassis, upright, spin axis), in table order: a
    point that only ends a damper, spring or drop link moves no wheel metric, only its own mount's."""
    moving = set(h.chassis_points) | set(h.upright_points)
    return [n for n in h.points if n in moving]


def parse_coords(path: str, h, items: list[str] | None, option: str = "--point") -> list[str]:
    """``POINT`` (its x, y, z) or ``POINT.AXIS`` of the table → ``["P.x", ...]``; none: every
    coordinate of the linkage's points (:func:`kinematic_points`)."""
    if not items:
        return [f"{n}.{a}" for n in kinematic_points(h) for a in "xyz"]
    out: list[str] = []
    linkage = kinematic_points(h)
    for it in items:
        point, _, axis = it.partition(".")
        if point in h.points and point not in linkage:
            raise CLIError(f"{path}: {option} {it}: {point!r} only ends a damper, spring or drop link: moving "
                           f"it changes no wheel metric (camber, toe, ...), only that mount's length and ratio")
        if point not in h.points:
            raise CLIError(f"{path}: {option} {it}: {point!r} is not a point of the table; points: "
                           f"{', '.join(linkage)}")
        if axis and axis not in ("x", "y", "z"):
            raise CLIError(f"{path}: {option} {it}: coordinate {axis!r} is not x, y or z")
        out += [c for c in (f"{point}.{a}" for a in (axis or "xyz")) if c not in out]
    return out


def realign_of(value: str | None) -> tuple[str, ...]:
    if value is None:
        return ()
    if value not in REALIGN_CHOICES:
        raise CLIError(f"--realign {value}: expected one of {', '.join(REALIGN_CHOICES)}")
    return tuple(value.split("+"))


def body_of(h, point: str) -> str:
    if point in h.chassis_points:
        return "chassis"
    return "spin axis" if point in ("wheel_centre", "axle_inboard") else "upright"


def ranking(h, s) -> list[dict[str, Any]]:
    """One row per coordinate: d metric / d coordinate at rebound, design and bump, per mm, ranked
    by the largest |d camber| or |d toe| (deg per mm) at either end of the travel."""
    rows = []
    for j, c in enumerate(s.coordinates):
        pt, ax = c.split(".")
        r: dict[str, Any] = {"coordinate": c, "point": pt, "axis": ax, "body": body_of(h, pt)}
        for key, col in METRIC_COLS:
            per = s.derivs[key][:, j] * (1.0 if key == "y" else math.degrees(1.0)) / 1000.0
            for end, k in ENDS:
                r[f"{col}_per_mm_{end}"] = float(per[k])
        r["rank_deg_per_mm"] = max(abs(r[f"{m}_deg_per_mm_{e}"]) for m in ("camber", "toe")
                                   for e in ("rebound", "bump"))
        rows.append(r)
    return sorted(rows, key=lambda r: -r["rank_deg_per_mm"])


def run_table_sensitivity(path: str, out: str | None, travel: list[float] | None, points_given: bool,
                          coords_items: list[str] | None, realign: str | None) -> int:
    from natsynth.synth.suspension.table_sensitivity import table_sensitivity

    from ..progress import Stage

    if points_given:
        raise CLIError("--points: a hardpoint table's sensitivities are given at LO, design and HI of --travel")
    h = load(path)
    coords, ra = parse_coords(path, h, coords_items), realign_of(realign)
    t = travel_of(path, h, travel)
    with Stage(f"table sensitivities ({len(coords)} coordinates, implicit function theorem)"):
        try:
            s = table_sensitivity(h, t, coords, ra)
        except (ValueError, np.linalg.LinAlgError) as e:
            raise CLIError(f"{path}: --realign {realign}: {e}", 1) from None
    rows = ranking(h, s)
    lo, hi = t[0] * 1000, t[2] * 1000
    print(f"natsynth sensitivity: {h.name} ({h.architecture}, {h.side}), {len(coords)} table coordinates, "
          f"travel {lo:g} .. {hi:g} mm; table semantics (the point moves, the links follow)"
          + (f"; {' and '.join(ra)} re-aligned at design" if ra else ""))
    for key, label in (("camber_deg", "camber, deg per mm"), ("toe_deg", "toe, deg per mm")):
        for end, at in (("bump", hi), ("rebound", lo)):
            print(f"  {label} at {end} ({at:+g} mm), largest first:")
            for r in sorted(rows, key=lambda r: -abs(r[f"{key}_per_mm_{end}"]))[:5]:
                print(f"    {r['coordinate']:<34} {r[f'{key}_per_mm_{end}']:+.6f}")
    if out:
        _write_sensitivity(path, out, h, rows, f"travel {lo:g} .. {hi:g} mm"
                           + (f", {' and '.join(ra)} re-aligned" if ra else ""))
    return 0


def _write_sensitivity(path: str, out: str, h, rows: list[dict[str, Any]], what: str) -> None:
    from natsynth.validate.tables import write_table

    from ..outputset import OutputSet
    from ..provenance import provenance
    from .plots import tornado_png

    with OutputSet(out, info={"hardpoints": str(Path(path).resolve()), "command": "sensitivity"}) as oset:
        d = oset.path
        write_table(d / "sensitivity.csv", {k: [r[k] for r in rows] for k in rows[0]}, provenance=provenance(path),
                    about=f"natsynth sensitivity of the table {h.name} ({what}): d metric / d table coordinate "
                          "per mm, table semantics; ranked by rank_deg_per_mm")
        for _, col in METRIC_COLS:
            unit = "mm per mm" if col.endswith("_mm") else "deg per mm"
            tornado_png(rows, col, str(d / f"tornado_{col}.png"), f"{h.name}: d {col} / d coordinate [{unit}]")
    print(f"  wrote {Path(out) / 'sensitivity.csv'}, " + ", ".join(f"tornado_{c}.png" for _, c in METRIC_COLS))
