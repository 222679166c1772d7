"""Suspension kinematic metrics measured on MuJoCo's own sites (never imports synth).

The same catalogue as the solver side (definitions: docs/suspension_metrics.md), computed with its
own code from site positions of a MuJoCo sweep of the exported model: the upright's orientation is
a least-squares rotation (Kabsch) of its sites, not the solver's frame vectors. Velocity metrics
(instant centres, roll centre, gradients, motion ratio) are central differences of MuJoCo sweeps at
travel ± delta; a screw-axis steering axis comes from two sweeps of the steer model (its drive holds
the height of the held site) with the rack pickup site moved ± rack_delta along y. Lengths in the
model's unit (m) in, mm / deg out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from .model import load_mjcf
from .settle import SettleOptions
from .sweep import sweep as mj_sweep

MM = 1000.0
SETTLE_TOL = 1e-13


@dataclass
class CornerSpec:
    """Site names and data of one corner (all lengths m)."""

    side: str
    tyre_radius: float
    upright_sites: list[str]                   # rigid on the upright; first = wheel centre, second = axis point
    steer_axis: tuple[str, str] | None = None  # (lower, upper) sites; None: screw axis about the rack
    rack_site: str = "trackrod_inboard"
    held_site: str | None = None                # held (drive) site of the steer model
    vehicle: dict = field(default_factory=dict)
    #: mounts (:class:`MountSpec`): the damper and any spring / ARB drop link
    mounts: list = field(default_factory=list)


@dataclass
class MountSpec:
    """One mount measured on MuJoCo's sites: its chassis end (a site or a chassis-fixed point) and
    its body end: a site, a point ``(site a, site b, t)`` on a link, or a point carried rigidly by
    the body whose sites ``rigid`` are at ``ref`` at design (a Kabsch fit of the sites carries it)."""

    length_column: str
    ratio_column: str
    chassis: np.ndarray | str
    site: str | None = None
    line: tuple[str, str, float] | None = None
    rigid: list[str] = field(default_factory=list)
    ref: np.ndarray | None = None               # (n, 3) design positions of ``rigid``
    point: np.ndarray | None = None             # (3,) design position of the body end
    magnitude: bool = False                     # the legacy damper's |ratio|

    def sites(self) -> list[str]:
        return ([self.chassis] if isinstance(self.chassis, str) else []) + ([self.site] if self.site else []) \
            + (list(self.line[:2]) if self.line else []) + list(self.rigid)

    def length(self, T: dict[str, np.ndarray]) -> np.ndarray:
        top = T[self.chassis] if isinstance(self.chassis, str) else np.asarray(self.chassis)
        if self.site:
            bot = T[self.site]
        elif self.line:
            a, b, t = self.line
            bot = (1 - t) * T[a] + t * T[b]
        else:
            P1 = np.stack([T[s] for s in self.rigid], 1)
            P0 = np.broadcast_to(self.ref, P1.shape)
            R = _rotation(P0, P1)
            bot = P1.mean(axis=1) + np.einsum("kij,j->ki", R, self.point - self.ref.mean(axis=0))
        return np.linalg.norm(bot - top, axis=-1)


def _norm(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rotation(P0: np.ndarray, P1: np.ndarray) -> np.ndarray:
    """Rotations R_k with P1 - mean ≈ R (P0 - mean), sites ``(K, n, 3)`` (Kabsch)."""
    A = P0 - P0.mean(axis=1, keepdims=True)
    B = P1 - P1.mean(axis=1, keepdims=True)
    H = np.einsum("kni,knj->kij", A, B)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("kji,kjl->kil", Vt, np.swapaxes(U, 1, 2))))
    D = np.zeros_like(H)
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    return np.einsum("kji,kjl,klm->kim", Vt, D, np.swapaxes(U, 1, 2))


def _axis_angle(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (axis × angle) of rotations ``(K, 3, 3)``."""
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1) / 2
    s = np.linalg.norm(w, axis=-1, keepdims=True)
    c = (np.trace(R, axis1=1, axis2=2)[:, None] - 1) / 2
    ang = np.arctan2(s, c)
    return np.where(s > 0, w / np.where(s > 0, s, 1) * ang, 0.0)


def _steer_axis(spec: CornerSpec, S: dict[str, np.ndarray],
                rack: tuple[dict, dict] | None) -> tuple[np.ndarray, np.ndarray]:
    """(a point on, unit direction of) the steering axis per station: the line of two sites, or
    the screw axis of the upright between the two rack sweeps."""
    if spec.steer_axis is not None:
        base = S[spec.steer_axis[0]]
        return base, _norm(S[spec.steer_axis[1]] - base)
    if rack is None:
        raise ValueError("a screw-axis steering axis needs the rack sweeps")
    cen, names = spec.upright_sites[0], spec.upright_sites
    P0 = np.stack([rack[0][s] for s in names], 1)
    P1 = np.stack([rack[1][s] for s in names], 1)
    R = _rotation(P0, P1)
    w = _axis_angle(R)
    ax = _norm(w) * np.sign(w[:, 2:3])
    m0, m1 = P0.mean(1), P1.mean(1)
    base = np.empty_like(m0)
    for k in range(len(m0)):
        t = m1[k] - R[k] @ m0[k]            # x' = R x + t
        t_perp = t - ax[k] * (ax[k] @ t)
        # point on the axis nearest the wheel centre: (I - R) p = t_perp, p = c0 + least-norm q
        q = np.linalg.lstsq(np.eye(3) - R[k], t_perp - (np.eye(3) - R[k]) @ rack[0][cen][k], rcond=None)[0]
        base[k] = rack[0][cen][k] + q
    return base, ax


def corner_metrics(spec: CornerSpec, S: dict[str, np.ndarray], Sm: dict[str, np.ndarray],
                   Sp: dict[str, np.ndarray], delta: float | np.ndarray, design: dict[str, float],
                   rack: tuple[dict, dict] | None = None) -> dict[str, np.ndarray]:
    """Metric columns from site positions ``S`` (site -> (K, 3)) at the stations and ``Sm`` / ``Sp``
    at travel ∓ delta; ``design``: centre_z, toe_deg, contact_y of the design position."""
    sg = 1.0 if spec.side == "left" else -1.0
    cen, axp = spec.upright_sites[0], spec.upright_sites[1]
    c, a = S[cen], S[cen] - S[axp]
    r: dict[str, np.ndarray] = {"travel_mm": (c[:, 2] - design["centre_z"]) * MM}
    horiz = np.sqrt(a[:, 0] ** 2 + a[:, 1] ** 2)
    r["camber_deg"] = np.degrees(np.arctan2(-a[:, 2], horiz))
    r["camber_yz_deg"] = np.degrees(np.arctan2(-a[:, 2], sg * a[:, 1]))
    r["toe_deg"] = np.degrees(np.arctan2(a[:, 0], sg * a[:, 1]))
    r["steer_deg"] = sg * (design["toe_deg"] - r["toe_deg"])
    n = _norm(a)
    down = np.stack([n[:, 0] * n[:, 2], n[:, 1] * n[:, 2], n[:, 2] ** 2 - 1.0], -1)
    cp = c + spec.tyre_radius * _norm(down)
    base, ax = _steer_axis(spec, S, rack)
    r["caster_deg"] = np.degrees(np.arctan2(-ax[:, 0], ax[:, 2]))
    r["kpi_deg"] = np.degrees(np.arctan2(-sg * ax[:, 1], ax[:, 2]))
    lam = (cp[:, 2] - base[:, 2]) / ax[:, 2]
    gx, gy = base[:, 0] + lam * ax[:, 0], base[:, 1] + lam * ax[:, 1]
    r["scrub_radius_mm"] = sg * (cp[:, 1] - gy) * MM
    r["trail_mm"] = (gx - cp[:, 0]) * MM
    lam = (c[:, 2] - base[:, 2]) / ax[:, 2]            # the axis at wheel-centre height
    r["kingpin_offset_wc_mm"] = sg * (c[:, 1] - base[:, 1] - lam * ax[:, 1]) * MM
    r["caster_offset_wc_mm"] = (base[:, 0] + lam * ax[:, 0] - c[:, 0]) * MM
    r["wheel_centre_x_mm"], r["wheel_centre_y_mm"], r["wheel_centre_z_mm"] = (c[:, i] * MM for i in range(3))
    r["contact_x_mm"], r["contact_y_mm"], r["contact_z_mm"] = cp[:, 0] * MM, cp[:, 1] * MM, cp[:, 2] * MM
    r["half_track_change_mm"] = sg * (cp[:, 1] - design["contact_y"]) * MM
    names = spec.upright_sites
    R = _rotation(np.stack([Sm[s] for s in names], 1), np.stack([Sp[s] for s in names], 1))
    span = 2 * np.reshape(np.asarray(delta, float), (-1, 1))    # delta: a number or one per station
    om = _axis_angle(R) / span
    v = (Sp[cen] - Sm[cen]) / span
    # projected instant centres: in the front view v_y = -w_x (z - Cz), v_z = w_x (y - Cy); side view alike
    fy, fz = c[:, 1] - v[:, 2] / om[:, 0], c[:, 2] + v[:, 1] / om[:, 0]
    sx, sz = c[:, 0] + v[:, 2] / om[:, 1], c[:, 2] - v[:, 0] / om[:, 1]
    r["fvic_y_mm"], r["fvic_z_mm"], r["svic_x_mm"], r["svic_z_mm"] = fy * MM, fz * MM, sx * MM, sz * MM
    slope = (fz - cp[:, 2]) / (fy - cp[:, 1])
    r["roll_centre_z_mm"] = slope * (0.0 - cp[:, 1]) * MM
    vh = spec.vehicle
    r.update(_swing_arms(fy, fz, sx, sz, cp, sg, vh.get("axle", "front")))
    r.update(_anti(vh, sx, sz, cp, c))
    dzc = Sp[cen][:, 2] - Sm[cen][:, 2]
    for m in spec.mounts:
        r[m.length_column] = m.length(S) * MM
        ratio = (m.length(Sp) - m.length(Sm)) / dzc
        r[m.ratio_column] = np.abs(ratio) if m.magnitude else ratio
    def cam_toe(T):
        b = T[cen] - T[axp]
        return (np.degrees(np.arctan2(-b[:, 2], np.hypot(b[:, 0], b[:, 1]))),
                np.degrees(np.arctan2(b[:, 0], sg * b[:, 1])))
    (cm, tm), (cpl, tp) = cam_toe(Sm), cam_toe(Sp)
    dz = Sp[cen][:, 2] - Sm[cen][:, 2]
    r["bump_steer_deg_per_m"] = (tp - tm) / dz
    r["camber_gain_deg_per_m"] = (cpl - cm) / dz
    return r


def _swing_arms(fy, fz, sx, sz, cp: np.ndarray, sg: float, axle: str) -> dict[str, np.ndarray]:
    """Front- and side-view swing arms, contact point -> instant centre: signed length (+ toward the
    inboard side / the vehicle's middle) and slope in -90..90 deg (+ rising that way)."""
    out = {}
    toward = -1.0 if axle == "front" else 1.0
    for view, h, v in (("fvsa", sg * (cp[:, 1] - fy), fz - cp[:, 2]),
                       ("svsa", toward * (sx - cp[:, 0]), sz - cp[:, 2])):
        ang = np.arctan2(v, h)                                  # direction of the arm, -180..180
        ang = np.where(ang > np.pi / 2, ang - np.pi, np.where(ang <= -np.pi / 2, ang + np.pi, ang))
        out[f"{view}_length_mm"] = np.where(h >= 0, 1.0, -1.0) * np.sqrt(h * h + v * v) * MM
        out[f"{view}_angle_deg"] = np.degrees(ang)
    return out


def _anti(vh: dict, sx, sz, cp: np.ndarray, c: np.ndarray) -> dict[str, np.ndarray]:
    """Anti-dive / anti-lift (front: braking, drive) and anti-lift / anti-squat (rear: braking,
    drive), % (definitions: docs/suspension_metrics.md)."""
    r: dict[str, np.ndarray] = {}
    if not {"wheelbase", "cg_height"} <= set(vh):
        return r
    front = vh.get("axle", "front") == "front"
    uses = []
    if "brake_front_fraction" in vh:
        bf = vh["brake_front_fraction"]
        uses.append(("anti_dive_pct" if front else "anti_lift_brake_pct", bf if front else 1 - bf,
                     c if vh.get("brakes") == "inboard" else cp))
    if "drive_rear_fraction" in vh and vh.get("drive") != "none":
        dr = vh["drive_rear_fraction"]
        uses.append(("anti_lift_drive_pct" if front else "anti_squat_pct", 1 - dr if front else dr,
                     cp if vh.get("drive") == "outboard" else c))
    for col, share, p in uses:
        run = (p[:, 0] - sx) if front else (sx - p[:, 0])
        r[col] = 100 * share * vh["wheelbase"] / vh["cg_height"] * (sz - p[:, 2]) / run
    return r


def _site_sweep(model, values: np.ndarray, sites: list[str]) -> tuple[dict[str, np.ndarray], str]:
    # velocity metrics divide site differences by 2 delta: settle 1000x tighter than the default
    meas = mj_sweep(model, values=values, sites=sites, warn=False, settle=SettleOptions(tol=SETTLE_TOL))
    msg = "; ".join(meas.messages) if not meas.ok else ""
    return {s: np.asarray(meas.path(s)) for s in sites}, msg


def mujoco_curves(xml: str, spec: CornerSpec, design_centre_z: float, travel: np.ndarray,
                  delta: float = 1e-3, rack_delta: float = 1e-3,
                  chassis_sites: list[str] | None = None,
                  steer_xml: str | None = None,
                  offsets: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[dict[str, np.ndarray], str]:
    """Sweep the exported model in MuJoCo at wheel travels ``travel`` (m from design, ascending)
    and ± delta and measure every metric on its sites; returns (columns, problems or '').
    ``offsets``: per station, how far below and above it the difference stations lie (default
    ``delta`` each; one-sided at an end next to a limit position: the caller's choice)."""
    travel = np.asarray(travel, float)
    dm, dp = (np.full(travel.shape, delta), np.full(travel.shape, delta)) if offsets is None else \
        (np.asarray(offsets[0], float), np.asarray(offsets[1], float))
    allt = np.unique(np.round(np.concatenate([travel, travel - dm, travel + dp, [0.0]]), 12))
    sites = list(dict.fromkeys(spec.upright_sites + list(spec.steer_axis or []) + (chassis_sites or [])
                               + ([spec.held_site] if spec.held_site else [])
                               + [n for m in spec.mounts for n in m.sites()]))
    S, msg = _site_sweep(xml, design_centre_z + allt, sites)

    def pick(tt, T):
        ii = np.abs(allt[:, None] - np.asarray(tt)[None, :]).argmin(axis=0)
        return {s: a[ii] for s, a in T.items()}

    rack = None
    problems = [msg] if msg else []
    if spec.steer_axis is None:
        if steer_xml is None or spec.held_site is None:
            raise ValueError("a screw-axis steering axis needs the steer model (drive on the held point)")
        St = pick(travel, S)
        zh = St[spec.held_site][:, 2]
        order = np.argsort(zh)
        pair = []
        for sgn in (-1.0, 1.0):
            m = load_mjcf(steer_xml).model
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, spec.rack_site)
            if sid < 0 or m.site_bodyid[sid] != 0:
                raise ValueError(f"{steer_xml}: site {spec.rack_site!r} is not a chassis (world) site")
            m.site_pos[sid, 1] += sgn * rack_delta
            T, msg = _site_sweep(m, zh[order], sites)
            if msg:
                problems.append(msg)
            inv = np.empty_like(order)
            inv[order] = np.arange(len(order))
            pair.append({k: a[inv] for k, a in T.items()})
        rack = (pair[0], pair[1])
    d0 = pick(np.array([0.0]), S)
    b = d0[spec.upright_sites[0]] - d0[spec.upright_sites[1]]
    sg = 1.0 if spec.side == "left" else -1.0
    toe0 = float(np.degrees(np.arctan2(b[0, 0], sg * b[0, 1])))
    n = _norm(b)
    down = np.stack([n[:, 0] * n[:, 2], n[:, 1] * n[:, 2], n[:, 2] ** 2 - 1.0], -1)
    cy0 = float((d0[spec.upright_sites[0]] + spec.tyre_radius * _norm(down))[0, 1])
    design = {"centre_z": design_centre_z, "toe_deg": toe0, "contact_y": cy0}
    cols = corner_metrics(spec, pick(travel, S), pick(travel - dm, S), pick(travel + dp, S), (dm + dp) / 2,
                          design, rack)
    return cols, "; ".join(problems)


def mujoco_steer_curves(xml: str, spec: CornerSpec, design_centre_z: float,
                        rack: np.ndarray) -> tuple[dict[str, np.ndarray], str]:
    """Rack-travel sweep in MuJoCo at design wheel height: the rack pickup site moved ``rack`` (m, y)
    in a private copy of the model per station, settled at the design drive value."""
    cen, axp = spec.upright_sites[0], spec.upright_sites[1]
    rows, problems = [], []
    for r in np.asarray(rack, float):
        m = load_mjcf(xml).model
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, spec.rack_site)
        if sid < 0 or m.site_bodyid[sid] != 0:
            raise ValueError(f"{xml}: site {spec.rack_site!r} is not a chassis (world) site")
        m.site_pos[sid, 1] += r
        T, msg = _site_sweep(m, np.array([design_centre_z]), [cen, axp])
        if msg:
            problems.append(f"rack {r * MM:.4g} mm: {msg}")
        rows.append((T[cen][0], T[axp][0]))
    c = np.array([a for a, _ in rows])
    a = c - np.array([b for _, b in rows])
    sg = 1.0 if spec.side == "left" else -1.0
    toe = np.degrees(np.arctan2(a[:, 0], sg * a[:, 1]))
    k0 = int(np.argmin(np.abs(np.asarray(rack, float))))
    out = {"rack_mm": np.asarray(rack, float) * MM, "steer_deg": sg * (toe[k0] - toe), "toe_deg": toe,
           "camber_deg": np.degrees(np.arctan2(-a[:, 2], np.hypot(a[:, 0], a[:, 1])))}
    for i, ax in enumerate("xyz"):
        out[f"wheel_centre_{ax}_mm"] = c[:, i] * MM
    return out, "; ".join(problems)
