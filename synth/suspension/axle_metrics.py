"""Axle metrics, solver side: heave, roll and steer sweeps of :mod:`synth.suspension.axle`
(definitions: docs/suspension_metrics.md, "Axle").

Every corner column is :func:`synth.suspension.metrics.catalogue` of that side's stations (names
prefixed ``left_`` / ``right_``); velocity metrics are central differences at ± ``DELTA`` of both
wheels' travel together (the instant centres of each side depend on that side alone). Axle columns:

* spring motion ratio ``MR = |d spring length / d wheel travel|``; the drop link's motion ratio
  ``|d (bar arm end along its arc) / d wheel travel| = r_arm |dθ/dz|``;
* wheel rate ``k MR²`` (N/mm) in heave, and in roll ``k MR² + 2 k_bar (dθ/dz)²`` (the opposite
  wheel moving opposite twists the bar by twice one arm's turn);
* roll stiffness ``(T²/2) · roll wheel rate`` (Nm/deg; T: wheel-centre track), from the roll input
  ``z = −y tan φ`` at each wheel centre;
* roll camber and roll steer: d(camber) / dφ and d(steer) / dφ (deg/deg, body axes);
* Ackermann % ``100 (δi − δo) / (δi,ideal − δo)`` with ``cot δo − cot δi,ideal = T_k / L`` (T_k:
  the steering axes' track at the ground, L: ``[vehicle] wheelbase``), steering ratio
  ``d(steering-wheel angle) / d(mean road-wheel steer)`` from ``[axle.steering] rack_mm_per_rev``.
"""

from __future__ import annotations

import math

import numpy as np

from .axle import SIDES, Axle, axle_stations, bar_arm_angle, spring_length
from .hardpoints import AXIS_POINT, CENTRE, STEER_AXIS
from .metrics import DELTA, MM, catalogue, contact_point, layout_of
from .wheel import wheel_angles

Cols = dict[str, np.ndarray]


def _corner(c: dict[str, np.ndarray], side: str) -> dict[str, np.ndarray]:
    pre = f"{side}_"
    return {k[len(pre):]: v for k, v in c.items() if k.startswith(pre)}


def _pick(allv: np.ndarray, want: np.ndarray, c: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    ii = np.abs(allv[:, None] - np.asarray(want)[None, :]).argmin(axis=0)
    return {n: a[ii] for n, a in c.items()}


def _design_refs(ax: Axle, side: str) -> tuple[float, float, float]:
    h = ax.corner(side)
    P = h.points
    _, toe = wheel_angles(P[CENTRE], P[AXIS_POINT], side)
    cy = contact_point(P[CENTRE][None], P[AXIS_POINT][None], h.tyre_radius)[0, 1]
    return float(P[CENTRE][2]), float(np.degrees(toe)), float(cy)


def _side_cols(ax: Axle, side: str, c, cm, cp, delta: float) -> Cols:
    h = ax.corner(side)
    lay = layout_of(h)
    lay.mounts = []              # the axle's own spring is reported below
    z0, toe0, cy0 = _design_refs(ax, side)
    cols = catalogue(lay, _corner(c, side), z0, toe0, cy0, _corner(cm, side), _corner(cp, side),
                     np.full(len(c["left_" + CENTRE]), delta))
    return {f"{side}_{k}": v for k, v in cols.items()}


def _rates(ax: Axle, cm, cp, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Spring MR and the bar arm's dθ/dz (rad/m) of ``side`` between stations ``cm`` and ``cp``."""
    dz = cp[f"{side}_{CENTRE}"][:, 2] - cm[f"{side}_{CENTRE}"][:, 2]
    mr = np.abs(spring_length(ax, cp, side) - spring_length(ax, cm, side)) / np.abs(dz)
    g = (bar_arm_angle(cp, side) - bar_arm_angle(cm, side)) / dz
    return mr, g


def _axle_cols(ax: Axle, c, cm, cp) -> Cols:
    out: Cols = {}
    r_arm = float(np.linalg.norm(ax.arb_arm_end - ax.arb_pivot))
    for side in SIDES:
        mr, g = _rates(ax, cm, cp, side)
        out[f"{side}_spring_length_mm"] = spring_length(ax, c, side) * MM
        out[f"{side}_spring_motion_ratio"] = mr
        out[f"{side}_arb_link_motion_ratio"] = r_arm * np.abs(g)
        out[f"{side}_wheel_rate_n_per_mm"] = ax.spring_rate * mr**2 / MM
        out[f"{side}_wheel_rate_roll_n_per_mm"] = (ax.spring_rate * mr**2 + 2 * ax.arb_stiffness * g**2) / MM
    return out


def heave_curves(ax: Axle, travel: np.ndarray, delta: float = DELTA) -> Cols:
    """Both wheels travelling together by ``travel`` (m from design, ascending): every corner
    column of each side, spring and drop-link motion ratios, wheel rates."""
    t = np.asarray(travel, float)
    allt = np.unique(np.round(np.concatenate([t, t - delta, t + delta, [0.0]]), 12))
    S = axle_stations(ax, allt, allt)
    c, cm, cp = (_pick(allt, t + d, S) for d in (0.0, -delta, delta))
    out: Cols = {"travel_mm": t * MM}
    for side in SIDES:
        out.update(_side_cols(ax, side, c, cm, cp, delta))
    out.update(_axle_cols(ax, c, cm, cp))
    d0 = _pick(allt, np.array([0.0]), S)
    tw0 = (bar_arm_angle(d0, "left") - bar_arm_angle(d0, "right"))[0]
    out["bar_twist_deg"] = np.degrees(bar_arm_angle(c, "left") - bar_arm_angle(c, "right") - tw0)
    return out


def roll_travel(ax: Axle, roll_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Wheel travels (m) of a body roll φ (ISO 8855, + right side down): z = −y tan φ at each
    wheel centre (the two moved opposite by track/2 · tan φ on a symmetric axle)."""
    tan = np.tan(np.radians(np.asarray(roll_deg, float)))
    return -float(ax.left.points[CENTRE][1]) * tan, -float(ax.right.points[CENTRE][1]) * tan


def roll_centre(cols: Cols) -> tuple[np.ndarray, np.ndarray]:
    """The axle's roll centre (y, z mm) at every station: where the left and right lines from the
    contact patch through the front-view instant centre cross. Geometry of the columns alone, so
    the MuJoCo side (natsynth.axle_mujoco) reads its own measured columns through it."""
    PL, PR = (np.stack([cols[f"{s}_contact_y_mm"], cols[f"{s}_contact_z_mm"]], -1) for s in ("left", "right"))
    dL = np.stack([cols["left_fvic_y_mm"], cols["left_fvic_z_mm"]], -1) - PL
    dR = np.stack([cols["right_fvic_y_mm"], cols["right_fvic_z_mm"]], -1) - PR
    ab = np.linalg.solve(np.stack([dL, -dR], -1), (PR - PL)[..., None])[..., 0]
    rc = PL + ab[:, :1] * dL
    return rc[:, 0], rc[:, 1]


def roll_curves(ax: Axle, roll_deg: np.ndarray, delta: float = DELTA, droll_deg: float = 0.01) -> Cols:
    """Roll sweep (deg, ascending): each corner's columns, the roll centre (the two contact → FVIC
    lines crossed), roll camber and roll steer (central differences at ± ``droll_deg``), the bar
    twist and the axle's elastic energy."""
    phi = np.asarray(roll_deg, float)
    allp = np.unique(np.round(np.concatenate([phi, phi - droll_deg, phi + droll_deg, [0.0]]), 12))
    tl, tr = roll_travel(ax, allp)
    S = axle_stations(ax, tl, tr)
    Sm, Sp = axle_stations(ax, tl - delta, tr - delta), axle_stations(ax, tl + delta, tr + delta)
    c, cm, cp = (_pick(allp, phi, X) for X in (S, Sm, Sp))
    out: Cols = {"roll_deg": phi}
    ptl, ptr = roll_travel(ax, phi)
    out["left_travel_mm"], out["right_travel_mm"] = ptl * MM, ptr * MM
    for side in SIDES:
        out.update(_side_cols(ax, side, c, cm, cp, delta))
    out.update(_axle_cols(ax, c, cm, cp))
    out["roll_centre_y_mm"], out["roll_centre_z_mm"] = roll_centre(out)
    lo, hi = (_pick(allp, phi + d, S) for d in (-droll_deg, droll_deg))
    for side in SIDES:
        z0, toe0, _ = _design_refs(ax, side)
        s = 1.0 if side == "left" else -1.0
        (cl, tl_), (ch, th) = (wheel_angles(X[f"{side}_{CENTRE}"], X[f"{side}_{AXIS_POINT}"], side) for X in (lo, hi))
        out[f"{side}_roll_camber_deg_per_deg"] = np.degrees(ch - cl) / (2 * droll_deg)
        out[f"{side}_roll_steer_deg_per_deg"] = -s * np.degrees(th - tl_) / (2 * droll_deg)
    d0 = _pick(allp, np.array([0.0]), S)
    tw0 = (bar_arm_angle(d0, "left") - bar_arm_angle(d0, "right"))[0]
    out["bar_twist_deg"] = np.degrees(bar_arm_angle(c, "left") - bar_arm_angle(c, "right") - tw0)
    from .axle import energy

    out["elastic_energy_j"] = energy(ax, c, d0)
    return out


def roll_stiffness(ax: Axle, delta: float = DELTA) -> dict[str, float]:
    """At design: wheel rates (N/mm), the bar's share and the roll stiffness (Nm/deg) from the
    motion ratios (see the module docstring)."""
    allt = np.array([-delta, delta])
    S = axle_stations(ax, allt, allt)
    cm, cp = _pick(allt, [-delta], S), _pick(allt, [delta], S)
    mr, g = _rates(ax, cm, cp, "left")
    kw = ax.spring_rate * float(mr[0]) ** 2
    kb = 2 * ax.arb_stiffness * float(g[0]) ** 2
    T = ax.track
    return {"spring_motion_ratio": float(mr[0]), "bar_rad_per_m": float(g[0]), "wheel_rate_n_per_mm": kw / MM,
            "wheel_rate_roll_n_per_mm": (kw + kb) / MM, "track_mm": T * MM,
            "roll_stiffness_nm_per_deg": T**2 / 2 * (kw + kb) * math.pi / 180,
            "roll_stiffness_springs_nm_per_deg": T**2 / 2 * kw * math.pi / 180}


def kingpin_track(ax: Axle) -> float:
    """Lateral distance (m) between the two steering axes where they meet the ground at design."""
    ys = []
    for side in SIDES:
        h = ax.corner(side)
        lo, up = (h.points[n] for n in STEER_AXIS[h.architecture])
        zc = contact_point(h.points[CENTRE][None], h.points[AXIS_POINT][None], h.tyre_radius)[0, 2]
        u = up - lo
        ys.append(lo[1] + u[1] * (zc - lo[2]) / u[2])
    return float(ys[0] - ys[1])


def ackermann_pct(left_deg: np.ndarray, right_deg: np.ndarray, track: float, wheelbase: float) -> np.ndarray:
    """Ackermann % of steer angles (deg, + = left turn); NaN where the wheels are straight."""
    dl, dr = np.radians(np.asarray(left_deg, float)), np.radians(np.asarray(right_deg, float))
    left_turn = (dl + dr) > 0
    di = np.where(left_turn, dl, -dr)            # the inner wheel is on the side of the turn
    do = np.where(left_turn, dr, -dl)
    with np.errstate(divide="ignore", invalid="ignore"):
        ideal = np.arctan2(wheelbase * np.tan(do), wheelbase - track * np.tan(do))
        out = 100 * (di - do) / (ideal - do)
    return np.where(np.abs(do) > 1e-9, out, np.nan)


def steer_curves(ax: Axle, rack: np.ndarray) -> Cols:
    """Rack sweep at design wheel heights: both track rods' inner points moved ``rack`` (m, +y).
    Per side steer, toe, camber (deg); Ackermann % with a wheelbase; the steering ratio with a
    rack travel per turn."""
    rk = np.asarray(rack, float)
    z = np.zeros_like(rk)
    c = axle_stations(ax, z, z, rk)
    out: Cols = {"rack_mm": rk * MM}
    for side in SIDES:
        s = 1.0 if side == "left" else -1.0
        _, toe0, _ = _design_refs(ax, side)
        cam, toe = wheel_angles(c[f"{side}_{CENTRE}"], c[f"{side}_{AXIS_POINT}"], side)
        out[f"{side}_steer_deg"] = -s * (np.degrees(toe) - toe0)
        out[f"{side}_toe_deg"] = np.degrees(toe)
        out[f"{side}_camber_deg"] = np.degrees(cam)
    mean = (out["left_steer_deg"] + out["right_steer_deg"]) / 2
    if "wheelbase" in ax.left.vehicle:
        out["ackermann_pct"] = ackermann_pct(out["left_steer_deg"], out["right_steer_deg"], kingpin_track(ax),
                                             ax.left.vehicle["wheelbase"])
    if ax.rack_per_rev is not None and len(rk) > 1:
        sw = rk / ax.rack_per_rev * 360.0
        out["steering_wheel_deg"] = sw
        out["steering_ratio"] = np.gradient(sw, rk) / np.gradient(mean, rk)
    return out
