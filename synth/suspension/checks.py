"""Sanity of a hardpoint table's geometry, before any analysis: the mistakes an engineer makes
when typing or converting a table, each caught with one line that names the points.

Errors (:class:`synth.core.errors.SpecError`, exit 2 from the CLI) — the table cannot describe the
suspension its names say:

* a table whose size says the other unit (a corner spans hundreds of mm: under 10 mm of spread in
  a table declared ``mm`` is a table in metres; over 10 m in one declared ``m`` is one in mm);
* a rod of (nearly) zero length, two rods with the same two ends, the two inboard pivots of one
  arm within 1 mm of each other (the arm has no pivot axis: one constraint is lost, the upright
  gains a degree of freedom);
* two differently named points at one place (within 0.01 mm): one point typed twice;
* an upper joint at or below its lower one (upper and lower swapped: the steering axis would
  point down, caster and KPI come out near ±180°);
* a MacPherson strut axis strut_bottom -> strut_top without two distinct points, with the top mount
  not above the clamp, or with the clamp at the lower ball joint's level on the axis (each error
  names the point that is wrong);
* a damper whose bottom point is neither on the upright nor on a link's line.

Warnings (``WARNING: ...`` lines, printed on stderr; the analysis runs) — legal but unusual:

* arms that cross in the front view (their y-z projections intersect);
* an upper arm whose inboard axis lies below the lower arm's;
* a tyre radius outside 150..600 mm (road tyres) — a radius typed in the wrong unit shows here.

Why errors and not warnings for the first group: each makes every number the analysis prints
wrong while still giving plausible-looking curves (or a solver/MuJoCo disagreement with no
diagnosis), so running on would only hide the cause.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..core.errors import SpecError
from ..core.model import Model
from ..core.problem import Problem

#: a corner's points spread over hundreds of mm; under this (m) the table is in the wrong unit
MIN_SPAN_M, MAX_SPAN_M = 0.010, 10.0
PIVOT_AXIS_MIN_M = 1e-3       # an arm's two inboard pivots closer than this: no pivot axis
SAME_POINT_M = 1e-5           # two names closer than this: one point typed twice
ON_LINE_M = 1e-3              # a damper bottom this close to a link's line is on the link
TYRE_RADIUS_M = (0.150, 0.600)

#: (upper outboard points, lower outboard points) per architecture: the upper joints lie above
UPPER_LOWER = {
    "double_wishbone": (("upper_wishbone_outboard",), ("lower_wishbone_outboard",)),
    "macpherson": (("strut_top",), ("lower_wishbone_outboard",)),
    "multilink": (("upper_front_link_outboard", "upper_rear_link_outboard"),
                  ("lower_front_link_outboard", "lower_rear_link_outboard")),
}


def _mm(d: float) -> str:
    return f"{d * 1000:.3g} mm"


def _check_units(h, units: str) -> None:
    P = np.array([p for n, p in h.points.items()])
    span = float((P.max(axis=0) - P.min(axis=0)).max())
    if span < MIN_SPAN_M:
        raise SpecError("units", f"the points span only {_mm(span)} with {units}: "
                        f"a table in metres? (units = \"m\")")
    if span > MAX_SPAN_M:
        raise SpecError("units", f"the points span {span:.4g} m with {units}: "
                        f"a table in mm? (units = \"mm\")")


def _check_rods(h) -> None:
    P = h.points
    seen: dict[frozenset[str], str] = {}
    for rod, c, u in h.rods:
        L = float(np.linalg.norm(P[u] - P[c]))
        if L < PIVOT_AXIS_MIN_M:
            raise SpecError(f"hardpoints.{u}", f"the {rod} from {c} is only {_mm(L)} long: a rod needs two "
                            f"distinct ends")
        ends = frozenset((c, u))
        if ends in seen:
            raise SpecError(f"hardpoints.{c}", f"the {rod} and the {seen[ends]} join the same two points")
        seen[ends] = rod
    by_outboard: dict[str, list[str]] = {}
    for _, c, u in h.rods:
        by_outboard.setdefault(u, []).append(c)
    for u, inboard in by_outboard.items():
        for a, b in itertools.combinations(inboard, 2):
            d = float(np.linalg.norm(P[a] - P[b]))
            if d < PIVOT_AXIS_MIN_M:
                raise SpecError(f"hardpoints.{b}", f"{a} and {b} are {_mm(d)} apart: the arm to {u} has no "
                                f"pivot axis (its two inboard pivots must be distinct)")


def _check_distinct(h) -> None:
    for (a, pa), (b, pb) in itertools.combinations(h.points.items(), 2):
        d = float(np.linalg.norm(pa - pb))
        if d < SAME_POINT_M:
            raise SpecError(f"hardpoints.{b}", f"{a} and {b} are at the same place ({_mm(d)} apart): "
                            f"one point typed twice?")


def _check_upper_lower(h) -> None:
    up, low = UPPER_LOWER[h.architecture]
    zu = float(np.mean([h.points[n][2] for n in up]))
    zl = float(np.mean([h.points[n][2] for n in low]))
    if zu <= zl:
        raise SpecError(f"hardpoints.{up[0]}", f"{' and '.join(up)} (z {zu * 1000:.4g} mm) is not above "
                        f"{' and '.join(low)} (z {zl * 1000:.4g} mm): upper and lower points swapped?")


def strut_foot(P: dict[str, np.ndarray]) -> tuple[np.ndarray, float]:
    """(the point of the strut axis strut_bottom -> strut_top nearest the lower ball joint, the ball
    joint's distance from the axis) in the points' unit."""
    b, t, a = P["strut_bottom"], P["strut_top"], P["lower_wishbone_outboard"]
    u = (t - b) / max(float(np.linalg.norm(t - b)), 1e-300)
    foot = b + ((a - b) @ u) * u
    return foot, float(np.linalg.norm(a - foot))


def _check_strut(h) -> None:
    """A MacPherson strut axis strut_bottom -> strut_top (any offset from the kingpin): two distinct
    points, the top mount above the clamp, the clamp up the axis from the lower ball joint."""
    if h.architecture != "macpherson":
        return
    P = h.points
    b, t = P["strut_bottom"], P["strut_top"]
    d = float(np.linalg.norm(t - b))
    if d < PIVOT_AXIS_MIN_M:
        raise SpecError("hardpoints.strut_bottom", f"is {_mm(d)} from strut_top: the strut axis strut_bottom -> "
                        f"strut_top needs two distinct points")
    if t[2] <= b[2]:
        raise SpecError("hardpoints.strut_top", f"(z {t[2] * 1000:.4g} mm) is not above strut_bottom (z "
                        f"{b[2] * 1000:.4g} mm): the top mount sits above the clamp on the strut axis (swapped?)")
    foot, _ = strut_foot(P)
    along = float(np.linalg.norm(b - foot))
    if along < PIVOT_AXIS_MIN_M:
        raise SpecError("hardpoints.strut_bottom", f"is {_mm(along)} along the strut axis from the lower ball "
                        "joint's level on it: the clamp sits up the strut, above lower_wishbone_outboard")


def _link_offsets(h, point: np.ndarray) -> list[tuple[float, str, str, str, float]]:
    """(distance from the line, rod, chassis end, upright end, fraction along it) of ``point``
    against every link's line, in the links' order."""
    out = []
    for rod, c, u in h.rods:
        A, B = h.points[c], h.points[u]
        t = float((point - A) @ (B - A) / ((B - A) @ (B - A)))
        out.append((float(np.linalg.norm(A + t * (B - A) - point)), rod, c, u, t))
    return out


def damper_link(h) -> tuple[str, str, float] | None:
    """(chassis end, upright end, fraction) of the first link whose line holds the damper's bottom
    point (within ON_LINE_M), or None (no damper, a bottom on the upright, or on no link)."""
    if h.damper is None or h.damper[1] in h.upright_points:
        return None
    hit = next((x for x in _link_offsets(h, h.points[h.damper[1]]) if x[0] < ON_LINE_M), None)
    return None if hit is None else (hit[2], hit[3], hit[4])


def _check_damper(h) -> None:
    if h.damper is None or h.damper[1] in h.upright_points or damper_link(h) is not None:
        return
    d, rod = min(x[:2] for x in _link_offsets(h, h.points[h.damper[1]]))
    raise SpecError("damper.bottom", f"{h.damper[1]} is neither on the upright nor on a link: the nearest "
                    f"link line ({rod}) passes {_mm(d)} from it (a damper on a link needs its bottom point "
                    f"on the line of the link's two ends, within {_mm(ON_LINE_M)})")


def _front_view_cross(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    """Do segments p1-p2 and q1-q2 intersect in the y-z plane (properly, not at an end)?"""
    def orient(a, b, c):
        return np.sign((b[1] - a[1]) * (c[2] - a[2]) - (b[2] - a[2]) * (c[1] - a[1]))
    return (orient(p1, p2, q1) * orient(p1, p2, q2) < 0) and (orient(q1, q2, p1) * orient(q1, q2, p2) < 0)


def _warnings(h) -> list[str]:
    out = []
    P = h.points
    if h.architecture == "double_wishbone":
        ui = (P["upper_wishbone_inboard_front"] + P["upper_wishbone_inboard_rear"]) / 2
        li = (P["lower_wishbone_inboard_front"] + P["lower_wishbone_inboard_rear"]) / 2
        if _front_view_cross(ui, P["upper_wishbone_outboard"], li, P["lower_wishbone_outboard"]):
            out.append("WARNING: hardpoints: the upper and lower wishbones cross in the front view")
        elif ui[2] < li[2]:
            out.append(f"WARNING: hardpoints: the upper wishbone's inboard axis (z {ui[2] * 1000:.4g} mm) lies below "
                       f"the lower one's (z {li[2] * 1000:.4g} mm)")
    lo, hi = TYRE_RADIUS_M
    if not lo <= h.tyre_radius <= hi:
        out.append(f"WARNING: tyre: radius {h.tyre_radius * 1000:.4g} mm is outside {lo * 1000:g}..{hi * 1000:g} mm "
                   f"(road tyres): a radius in the wrong unit?")
    return out


def check_geometry(h, units: str = 'units = "mm"') -> list[str]:
    """Raise :class:`SpecError` for a table that cannot be what its names say; return the
    ``WARNING: ...`` lines for what is legal but unusual. ``units``: how the table gave its unit
    (for the message), e.g. ``units = "mm"``."""
    _check_units(h, units)
    _check_rods(h)
    _check_strut(h)
    _check_distinct(h)
    _check_upper_lower(h)
    _check_damper(h)
    return _warnings(h)


def design_pose(model: Model) -> dict[str, list[float]]:
    """The design configuration (every entity at its hardpoint / initial value)."""
    p = Problem.from_model(model)
    return p.coordinates(p.x0)["design"]


def check_mobility(h, model) -> None:
    """With the wheel-centre height held the corner must be rigid (``natsynth run``'s mobility
    check, for tables): a lost or duplicated link leaves the upright free, and every sweep would
    wander in the free direction (a solver/MuJoCo disagreement with no diagnosis)."""
    from ..analysis.kinematics import Analysis, Drive
    from ..analysis.mobility import mobility

    an = Analysis(model, {k: v.value for k, v in model.design.items()}, design_pose(model),
                  Drive.from_meta(model.meta["drive"]))
    mob = mobility(an)
    if mob.dof:
        # the knuckle frame kx, ky, kz is the model's, not the table's: it shows as "the upright turns"
        moving = sorted({n for f in mob.free_points for n in f if n in h.points})
        what = f"{', '.join(moving)} move freely" if moving else "the upright turns freely"
        word = "degree" if mob.dof == 1 else "degrees"
        raise SpecError("hardpoints", f"with the wheel-centre height held the {h.architecture} still has {mob.dof} "
                        f"{word} of freedom ({what}): a link missing, given twice or lined up with another?")
