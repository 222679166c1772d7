"""Spring, damper and anti-roll-bar drop-link mounts on the moving bodies of a corner.

A mount (``[mounts.<name>]`` in a hardpoint table, docs/hardpoints.md) joins a chassis-fixed point
to a point carried by one moving body: the ``upright``, an A-arm (``lower_wishbone``,
``upper_wishbone``) or a link by its rod name (the link's line, as a damper on a link). For an
``arb_drop_link`` the chassis end is the anti-roll bar's arm end, taken as chassis-fixed (the bar
does not turn in this single-corner analysis). The body point moves rigidly with its body: its
coordinates in the body's frame are taken at design and held.

Frames (solver side; validate.metrics builds its own from MuJoCo's sites):

* upright: the knuckle frame ``kx, ky, kz`` the model carries, origin the wheel centre (a named
  upright point is read directly);
* A-arm: Gram-Schmidt of its hardpoints: ``e1`` along inboard front -> inboard rear, ``e2`` the
  part of inboard front -> outboard ball joint normal to ``e1``, ``e3 = e1 x e2``; origin the
  inboard front pivot (any point is on the arm: an arm is a rigid body);
* link: ``a + t (b - a)`` at the design fraction ``t`` (a point off the line by more than
  :data:`synth.suspension.checks.ON_LINE_M` cannot belong to a two-ball-joint link: refused).

The legacy ``[damper] top/bottom`` is a mount named ``damper``; its columns keep their names
(``damper_length_mm``, ``motion_ratio`` = |d length / d travel|) and their numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import SpecError

KINDS = ("spring", "damper", "arb_drop_link")
#: the A-arms per architecture: body name -> (inboard front, inboard rear, outboard ball joint)
ARMS: dict[str, dict[str, tuple[str, str, str]]] = {
    "double_wishbone": {
        "lower_wishbone": ("lower_wishbone_inboard_front", "lower_wishbone_inboard_rear", "lower_wishbone_outboard"),
        "upper_wishbone": ("upper_wishbone_inboard_front", "upper_wishbone_inboard_rear", "upper_wishbone_outboard")},
    "macpherson": {
        "lower_wishbone": ("lower_wishbone_inboard_front", "lower_wishbone_inboard_rear", "lower_wishbone_outboard")},
    "multilink": {}}


@dataclass(frozen=True)
class Mount:
    """One mount: ``chassis`` and ``body`` are hardpoint names, ``on`` the body carrying ``body``."""

    name: str
    kind: str
    chassis: str
    body: str
    on: str
    legacy: bool = False          # the [damper] table: legacy column names, |ratio|

    @property
    def columns(self) -> tuple[str, str]:
        return ("damper_length_mm", "motion_ratio") if self.legacy else \
            (f"{self.name}_length_mm", f"{self.name}_motion_ratio")


def bodies(arch: str, rods: list[tuple[str, str, str]]) -> list[str]:
    """The body names a mount's ``on`` may take on an architecture."""
    return ["upright", *ARMS[arch], *(r for r, _, _ in rods)]


def arm_frame(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Orthonormal frames ``(..., 3, 3)`` (columns e1, e2, e3) of triangles a, b, c (module docstring)."""
    e1 = (b - a) / np.linalg.norm(b - a, axis=-1, keepdims=True)
    w = (c - a) - e1 * np.sum((c - a) * e1, axis=-1, keepdims=True)
    e2 = w / np.linalg.norm(w, axis=-1, keepdims=True)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


def _on_line(P: dict[str, np.ndarray], a: str, b: str, p: np.ndarray) -> tuple[float, float]:
    """(distance of ``p`` from the line a-b, fraction along it)."""
    A, B = P[a], P[b]
    t = float((p - A) @ (B - A) / ((B - A) @ (B - A)))
    return float(np.linalg.norm(A + t * (B - A) - p)), t


def check_mounts(arch: str, rods, points: dict[str, np.ndarray], upright: list[str],
                 mounts: tuple[Mount, ...]) -> None:
    """One-line SpecError for a mount whose ends are unknown, the same point, a moving chassis end,
    a body the architecture lacks, or a link point off the link's line."""
    from .checks import ON_LINE_M

    rod = {r: (c, u) for r, c, u in rods}
    arms = ARMS[arch]
    moving = set(upright) | {u for _, _, u in rods}
    for m in mounts:
        where = "damper" if m.legacy else f"mounts.{m.name}"
        for k in ("chassis", "body"):
            if getattr(m, k) not in points:
                raise SpecError(f"{where}.{k}", f"unknown hardpoint {getattr(m, k)!r} (name it in [hardpoints])")
        if m.chassis == m.body:
            raise SpecError(f"{where}.body", f"the mount runs from {m.chassis!r} to itself")
        if not m.legacy and m.chassis in moving:
            raise SpecError(f"{where}.chassis", f"{m.chassis} moves with the upright: the chassis end must be "
                            "chassis-fixed")
        if m.on not in ("upright", *arms, *rod):
            raise SpecError(f"{where}.on", f"{m.on!r} is not a body of a {arch}; one of "
                            + ", ".join(bodies(arch, rods)))
        if m.on in rod:
            d, _ = _on_line(points, *rod[m.on], points[m.body])
            if d >= ON_LINE_M:
                raise SpecError(f"{where}.body", f"{m.body} is {d * 1000:.3g} mm off the line of the link {m.on} "
                                f"({rod[m.on][0]} -> {rod[m.on][1]}): a point on a link lies on that line "
                                f"(within {ON_LINE_M * 1000:g} mm)")


def mounts_from_tables(tables: dict[str, dict[str, str]]) -> tuple[Mount, ...]:
    """Mounts of the checked ``[mounts.*]`` tables (every key present: the schema's check)."""
    return tuple(Mount(n, t["kind"], t["chassis"], t["body"], t["on"]) for n, t in tables.items())


def legacy_damper(h) -> Mount | None:
    """The ``[damper]`` table as the mount ``damper``: on the upright, or on the first link whose
    line holds its bottom (synth.suspension.checks.damper_link; a bottom on neither was refused)."""
    if h.damper is None:
        return None
    from .checks import damper_link

    top, bottom = h.damper
    on = "upright"
    if bottom not in h.upright_points:
        hit = damper_link(h)
        if hit is None:
            raise ValueError(f"damper.bottom: {bottom} is neither on the upright nor on a link")
        on = next(r for r, c, u in h.rods if (c, u) == hit[:2])
    return Mount("damper", "damper", top, bottom, on, legacy=True)


@dataclass(frozen=True)
class Placed:
    """How the solver side evaluates one mount's ends from the model's coordinates."""

    mount: Mount
    chassis: str                                 # a model entity (moving or fixed) or a table point
    how: str                                     # "point" | "line" | "frame"
    refs: tuple[str, ...] = ()                   # line: (a, b); frame: the arm's three points, or ()
    local: tuple[float, ...] = ()                # line: (t,); frame: the held local coordinates

    def body_point(self, c: dict[str, np.ndarray]) -> np.ndarray:
        if self.how == "point":
            return c[self.mount.body]
        if self.how == "line":
            a, b = self.refs
            return c[a] + self.local[0] * (c[b] - c[a])
        q = np.asarray(self.local)
        if not self.refs:          # the upright: knuckle frame, origin the wheel centre
            return c["wheel_centre"] + q[0] * c["kx"] + q[1] * c["ky"] + q[2] * c["kz"]
        F = arm_frame(*(c[n] for n in self.refs))
        return c[self.refs[0]] + np.einsum("kij,j->ki", F, q)

    def length(self, c: dict[str, np.ndarray]) -> np.ndarray:
        return np.linalg.norm(c[self.chassis] - self.body_point(c), axis=-1)


def place(h, m: Mount) -> Placed:
    """The solver-side evaluation of mount ``m`` of the corner ``h`` (local coordinates at design)."""
    P = h.points
    rod = {r: (c, u) for r, c, u in h.rods}
    if m.on in rod:
        a, b = rod[m.on]
        return Placed(m, m.chassis, "line", (a, b), (_on_line(P, a, b, P[m.body])[1],))
    if m.on == "upright":
        if m.body in h.upright_points:
            return Placed(m, m.chassis, "point")
        return Placed(m, m.chassis, "frame", (), tuple(float(x) for x in P[m.body] - P["wheel_centre"]))
    refs = ARMS[h.architecture][m.on]
    F = arm_frame(*(P[n] for n in refs))
    return Placed(m, m.chassis, "frame", refs, tuple(float(x) for x in F.T @ (P[m.body] - P[refs[0]])))


def all_mounts(h) -> list[Mount]:
    """The legacy damper (if any) then the ``[mounts.*]`` of ``h``, in the table's order."""
    lg = legacy_damper(h)
    return ([lg] if lg else []) + list(getattr(h, "mounts", ()))


def mount_columns(placed: list[Placed], c, cm, cp, centre: str = "wheel_centre") -> dict[str, np.ndarray]:
    """Per mount: length (mm) at the stations ``c`` and its motion ratio, the central difference
    d length / d wheel-centre z over the stations ``cm``, ``cp`` (signed: negative when the mount
    shortens in bump; the legacy damper's ``motion_ratio`` is its magnitude, as before)."""
    out = {}
    dz = cp[centre][:, 2] - cm[centre][:, 2]
    for pl in placed:
        col_len, col_ratio = pl.mount.columns
        out[col_len] = pl.length(c) * 1000.0
        if pl.mount.legacy:
            out[col_ratio] = np.abs(pl.length(cp) - pl.length(cm)) / np.abs(dz)
        else:
            out[col_ratio] = (pl.length(cp) - pl.length(cm)) / dz
    return out
