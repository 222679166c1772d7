"""Suspension kinematic metric catalogue, solver side (definitions: docs/suspension_metrics.md).

Built on :mod:`synth.suspension.wheel` (camber, toe). Input: the natural coordinates of every station of a
wheel-travel sweep (entity -> ``(K, 3)`` in m) and the same at travel ± ``delta`` (the velocity
metrics: instant centres, roll centre, gradients, motion ratio are central differences over
± delta, whose error is O(delta²)) and, for a screw-axis steering axis, at rack ± ``rack_delta``.
The upright's orientation is the natural-coordinate frame kx, ky, kz it carries.
Output: columns with the unit in every name (mm, deg), ISO 8855 axes, travel relative to design.
``validate.metrics`` computes the same catalogue from MuJoCo's sites with its own code.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .mounts import Placed, all_mounts, mount_columns, place
from .schema import anti_plan
from .wheel import wheel_angles

MM = 1000.0
#: half the spacing of the difference stations of the velocity metrics (m of wheel travel)
DELTA = 1e-3
Coords = dict[str, np.ndarray]


@dataclass
class MetricLayout:
    """What the metrics need to know about the suspension (point names; lengths in m)."""

    side: str
    tyre_radius: float
    centre: str = "wheel_centre"
    axis_point: str = "axle_inboard"
    steer_axis: tuple[str, str] | None = None      # ball-joint line (lower, upper); None: screw axis
    mounts: list[Placed] = field(default_factory=list)   # the [damper] and [mounts.*], evaluated
    vehicle: dict = field(default_factory=dict)

    @property
    def s(self) -> float:
        return 1.0 if self.side == "left" else -1.0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def contact_point(centre: np.ndarray, axis_point: np.ndarray, radius: float) -> np.ndarray:
    """Lowest point of a rigid disc tyre (radius, in the wheel plane) on flat ground."""
    a = _unit(centre - axis_point)
    ez = np.array([0.0, 0.0, 1.0])
    down = -(ez - a[..., 2:3] * a)          # vertical, minus its component along the spin axis
    return centre + radius * _unit(down)


def _frame(c: Coords) -> np.ndarray:
    """Upright orientation ``(K, 3, 3)``: columns kx, ky, kz."""
    return np.stack([c["kx"], c["ky"], c["kz"]], axis=-1)


def screw_axis(c_minus: Coords, c_plus: Coords, centre: str) -> tuple[np.ndarray, np.ndarray]:
    """Axis (unit, pointing up) and a point of the rigid motion of the upright from ``c_minus``
    to ``c_plus`` (the instantaneous screw axis when the two are close)."""
    R = _frame(c_plus) @ np.swapaxes(_frame(c_minus), -1, -2)
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1)
    u = _unit(w) * np.sign(w[:, 2:3])
    t = c_plus[centre] - c_minus[centre]     # displacement of the centre (origin at c_minus centre)
    pts = np.empty_like(t)
    for k in range(len(t)):                  # (I - R) p = t⊥ ; min-norm p about the wheel centre
        tp = t[k] - u[k] * (u[k] @ t[k])
        pts[k] = np.linalg.lstsq(np.eye(3) - R[k], tp, rcond=None)[0] + c_minus[centre][k]
    return u, pts


def _velocity(cm: Coords, cp: Coords, centre: str, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """Angular velocity of the upright and velocity of the wheel centre per unit travel."""
    R = _frame(cp) @ np.swapaxes(_frame(cm), -1, -2)
    w = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1)
    sn = np.linalg.norm(w, axis=-1, keepdims=True)
    ang = np.arcsin(np.clip(sn, 0, 1))
    span = 2 * np.reshape(np.asarray(delta, float), (-1, 1))    # delta: a number or one per station
    omega = np.where(sn > 0, w / np.where(sn > 0, sn, 1) * ang, 0.0) / span
    return omega, (cp[centre] - cm[centre]) / span


def swing_arms(fy, fz, sx, sz, cpnt: np.ndarray, s: float, axle: str) -> dict[str, np.ndarray]:
    """Swing arms (docs/suspension_metrics.md): the lines from the contact point to the front- and
    side-view instant centres. Length (mm): that line's length in its view, signed + when the centre
    lies inboard of the contact point (front view) or toward the vehicle's middle (side view:
    rearward on a front axle, forward on a rear axle), - beyond it. Angle (deg, -90..90): the
    line's slope, + when it rises toward the inboard / middle side (continuous as the centre
    passes through infinity, where the length changes sign)."""
    d = -1.0 if axle == "front" else 1.0
    dy, dz = s * (cpnt[:, 1] - fy), fz - cpnt[:, 2]
    ex, ez = d * (sx - cpnt[:, 0]), sz - cpnt[:, 2]
    return {"fvsa_length_mm": np.sign(dy) * np.hypot(dy, dz) * MM, "fvsa_angle_deg": np.degrees(np.arctan(dz / dy)),
            "svsa_length_mm": np.sign(ex) * np.hypot(ex, ez) * MM, "svsa_angle_deg": np.degrees(np.arctan(ez / ex))}


def anti_columns(veh: dict, sx: np.ndarray, sz: np.ndarray, cpnt: np.ndarray, wc: np.ndarray) -> dict[str, np.ndarray]:
    """Anti-dive / anti-lift / anti-squat (%) of :func:`synth.suspension.schema.anti_plan`: 100 x the
    axle's force share x tan(theta) x wheelbase / CG height, theta the side-view slope of the line
    from the contact patch or the wheel centre to the SVIC, toward the vehicle's middle."""
    out = {}
    front = veh.get("axle", "front") == "front"
    for col, f, through in anti_plan(veh):
        p = cpnt if through == "contact" else wc
        tan = (sz - p[:, 2]) / (p[:, 0] - sx) if front else (sz - p[:, 2]) / (sx - p[:, 0])
        out[col] = 100 * f * tan * veh["wheelbase"] / veh["cg_height"]
    return out


def catalogue(lay: MetricLayout, c: Coords, design_centre_z: float, design_toe_deg: float,
              design_contact_y: float, cm: Coords, cp: Coords, delta: float | np.ndarray,
              rack: tuple[Coords, Coords] | None = None) -> dict[str, np.ndarray]:
    """Every metric column at the stations ``c`` (see the module docstring). An instant centre at
    infinity (parallel arms, a wheel that does not turn) is an honest ±inf or NaN in its columns
    and those computed from it, not a floating-point warning on the user's terminal."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _catalogue(lay, c, design_centre_z, design_toe_deg, design_contact_y, cm, cp, delta, rack)


def _catalogue(lay: MetricLayout, c: Coords, design_centre_z: float, design_toe_deg: float,
               design_contact_y: float, cm: Coords, cp: Coords, delta: float | np.ndarray,
               rack: tuple[Coords, Coords] | None) -> dict[str, np.ndarray]:
    s = lay.s
    wc, ap = c[lay.centre], c[lay.axis_point]
    out: dict[str, np.ndarray] = {"travel_mm": (wc[:, 2] - design_centre_z) * MM}
    camber, toe = wheel_angles(wc, ap, lay.side)
    a = wc - ap
    out["camber_deg"] = np.degrees(camber)
    out["camber_yz_deg"] = np.degrees(np.arctan2(-a[:, 2], s * a[:, 1]))
    out["toe_deg"] = np.degrees(toe)
    out["steer_deg"] = -s * (out["toe_deg"] - design_toe_deg)
    cpnt = contact_point(wc, ap, lay.tyre_radius)
    if lay.steer_axis is not None:
        lo, up = c[lay.steer_axis[0]], c[lay.steer_axis[1]]
        u, p0 = _unit(up - lo), lo
    else:
        if rack is None:
            raise ValueError("a screw-axis steering axis needs the rack-perturbed stations")
        u, p0 = screw_axis(rack[0], rack[1], lay.centre)
    out["caster_deg"] = np.degrees(np.arctan2(-u[:, 0], u[:, 2]))
    out["kpi_deg"] = np.degrees(np.arctan2(-s * u[:, 1], u[:, 2]))
    g = p0 + u * ((cpnt[:, 2] - p0[:, 2]) / u[:, 2])[:, None]     # axis meets the ground plane
    out["scrub_radius_mm"] = s * (cpnt[:, 1] - g[:, 1]) * MM
    out["trail_mm"] = (g[:, 0] - cpnt[:, 0]) * MM
    h = p0 + u * ((wc[:, 2] - p0[:, 2]) / u[:, 2])[:, None]    # the axis at wheel-centre height
    out["kingpin_offset_wc_mm"] = s * (wc[:, 1] - h[:, 1]) * MM
    out["caster_offset_wc_mm"] = (h[:, 0] - wc[:, 0]) * MM
    for i, ax in enumerate("xyz"):
        out[f"wheel_centre_{ax}_mm"] = wc[:, i] * MM
    out["contact_x_mm"], out["contact_y_mm"], out["contact_z_mm"] = cpnt[:, 0] * MM, cpnt[:, 1] * MM, cpnt[:, 2] * MM
    out["half_track_change_mm"] = s * (cpnt[:, 1] - design_contact_y) * MM
    om, v = _velocity(cm, cp, lay.centre, delta)
    fy, fz = wc[:, 1] - v[:, 2] / om[:, 0], wc[:, 2] + v[:, 1] / om[:, 0]
    sx, sz = wc[:, 0] + v[:, 2] / om[:, 1], wc[:, 2] - v[:, 0] / om[:, 1]
    out["fvic_y_mm"], out["fvic_z_mm"] = fy * MM, fz * MM
    out["svic_x_mm"], out["svic_z_mm"] = sx * MM, sz * MM
    out["roll_centre_z_mm"] = ((fz - cpnt[:, 2]) * (0.0 - cpnt[:, 1]) / (fy - cpnt[:, 1])) * MM
    out.update(swing_arms(fy, fz, sx, sz, cpnt, s, lay.vehicle.get("axle", "front")))
    out.update(anti_columns(lay.vehicle, sx, sz, cpnt, wc))
    out.update(mount_columns(lay.mounts, c, cm, cp, lay.centre))
    cam_m, toe_m = wheel_angles(cm[lay.centre], cm[lay.axis_point], lay.side)
    cam_p, toe_p = wheel_angles(cp[lay.centre], cp[lay.axis_point], lay.side)
    dz = cp[lay.centre][:, 2] - cm[lay.centre][:, 2]
    out["bump_steer_deg_per_m"] = np.degrees(toe_p - toe_m) / dz
    out["camber_gain_deg_per_m"] = np.degrees(cam_p - cam_m) / dz
    return out


# ---------------------------------------------------------------------------------------------
# the solver-side sweep of a hardpoint set
# ---------------------------------------------------------------------------------------------
class TravelNotReached(RuntimeError):
    """The sweep stopped before the requested travel (message: where and why)."""


def layout_of(h) -> MetricLayout:
    """:class:`MetricLayout` of a :class:`synth.suspension.hardpoints.Hardpoints`."""
    from .hardpoints import STEER_AXIS

    # the damper and the [mounts.*]: each body point held in its body's frame (synth.suspension.mounts)
    return MetricLayout(h.side, h.tyre_radius, steer_axis=STEER_AXIS.get(h.architecture), vehicle=dict(h.vehicle),
                        mounts=[place(h, m) for m in all_mounts(h)])


def _sweep(h, travel: np.ndarray, rack_offset: float = 0.0, requested: np.ndarray | None = None) -> Coords:
    from ..analysis.assembly import sweep_travel
    from .hardpoints import CENTRE, build_model, design_pose

    m = build_model(h, rack_offset)
    pose = design_pose(m)
    z0 = float(h.points[CENTRE][2])
    values = z0 + np.asarray(travel, float)
    tr = sweep_travel(m, {k: v.value for k, v in m.design.items()}, pose, values, reference_value=z0)
    want = np.isin(tr.values, values)
    if not tr.ok[want].all():
        import re

        req = np.asarray(travel if requested is None else requested, float)
        ok_t = tr.values[tr.ok] - z0
        lost = req[(req < ok_t.min() - 1e-12) | (req > ok_t.max() + 1e-12)]
        lost = lost if lost.size else tr.values[want & ~tr.ok] - z0
        worst = lost[np.argmin(np.abs(lost))]       # the first station lost, on its side of the design
        held = req[(req >= ok_t.min()) & (req <= ok_t.max())]
        lo_ok, hi_ok = (held.min(), held.max()) if held.size else (0.0, 0.0)
        why = re.sub(r"drive (-?[0-9.eE+-]+)", lambda g: f"travel {(float(g.group(1)) - z0) * MM:.4g} mm",
                     tr.message)
        raise TravelNotReached(f"the sweep cannot reach travel {worst * MM:.4g} mm (requested stations reached: "
                               f"{lo_ok * MM:.4g} to {hi_ok * MM:.4g} mm): {why}")
    coords = {n: a[want] for n, a in tr.coords.items()}
    K = len(values)
    for n, p in h.points.items():    # chassis-fixed points the model does not carry (damper top)
        coords.setdefault(n, np.broadcast_to(p, (K, 3)).copy())
    return coords


def steer_stations(h, stations: Coords, rack_offset: float) -> Coords:
    """The stations with the rack pickup moved ``rack_offset`` (m, along y) and the height of the
    held point (:data:`synth.suspension.hardpoints.STEER_HELD`) kept: one Newton solve per station from it."""
    from ..analysis.assembly import analysis
    from ..analysis.kinematics import _q_of
    from .hardpoints import STEER_HELD, build_model, design_pose

    held = STEER_HELD[h.architecture]
    m = build_model(h, rack_offset, drive_point=held)
    an = analysis(m, {k: v.value for k, v in m.design.items()}, design_pose(m))
    K = len(stations[held])
    out = {n: np.array(a, float) for n, a in stations.items()}
    for k in range(K):
        q0 = _q_of(an, {n: a[k] for n, a in stations.items() if n in an.problem.layout.entity_index})
        q, ok = an.solve(float(stations[held][k, 2]), q0)
        if not ok:
            raise TravelNotReached(f"steer input {rack_offset * MM:.3g} mm does not assemble at station {k}")
        for n, a in an.coordinates(q).items():
            out[n][k] = a
    return out


def difference_offsets(travel: np.ndarray, delta: float = DELTA, inside: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Per station, how far below and above it the difference stations of the velocity metrics
    lie: ``delta`` each, or with ``inside`` clipped to the requested travel (one-sided at its ends,
    where the travel beyond is not reachable). Solver and MuJoCo sweeps use the same offsets."""
    t = np.asarray(travel, float)
    dm, dp = np.full(t.shape, float(delta)), np.full(t.shape, float(delta))
    if inside and t.size:
        dm, dp = np.minimum(dm, t - t.min()), np.minimum(dp, t.max() - t)
    return dm, dp


def solver_curves(h, travel: np.ndarray, delta: float = DELTA, rack_delta: float = 1e-3,
                  screw_axis_steering: bool = False, delta_inside: bool = False) -> dict[str, np.ndarray]:
    """Every metric at wheel travels ``travel`` (m, relative to design, ascending) on the solver's
    continuous sweep (raises :class:`TravelNotReached`). ``screw_axis_steering``: take the steering
    axis as the upright's screw axis about the rack input even where ball joints define it.
    ``delta_inside``: difference stations kept inside the travel (:func:`difference_offsets`)."""
    from .hardpoints import CENTRE

    lay = layout_of(h)
    if screw_axis_steering:
        lay.steer_axis = None
    travel = np.asarray(travel, float)
    dm, dp = difference_offsets(travel, delta, delta_inside)
    allt = np.unique(np.round(np.concatenate([travel, travel - dm, travel + dp, [0.0]]), 12))
    c = _sweep(h, allt, requested=travel)

    def pick(tt: np.ndarray, cc: Coords) -> Coords:
        ii = np.abs(allt[:, None] - np.asarray(tt)[None, :]).argmin(axis=0)
        return {n: a[ii] for n, a in cc.items()}

    rack = None
    if lay.steer_axis is None:
        st = pick(travel, c)
        rack = (steer_stations(h, st, -rack_delta), steer_stations(h, st, rack_delta))
    d0 = pick(np.array([0.0]), c)
    _, toe0 = wheel_angles(d0[CENTRE], d0[lay.axis_point], lay.side)
    cy0 = contact_point(d0[CENTRE], d0[lay.axis_point], lay.tyre_radius)[0, 1]
    return catalogue(lay, pick(travel, c), float(h.points[CENTRE][2]), float(np.degrees(toe0[0])), float(cy0),
                     pick(travel - dm, c), pick(travel + dp, c), (dm + dp) / 2, rack)


def reachable_curves(h, travel: np.ndarray, delta: float = DELTA) -> tuple[dict[str, np.ndarray], bool]:
    """:func:`solver_curves`, with the difference stations moved inside the travel when only they
    lie beyond a limit position (near lock-up a reachable end station's ``+-delta`` neighbour
    is not); returns (columns, whether the ends' differences are one-sided). Raises
    :class:`TravelNotReached` when a requested station itself is out of reach."""
    try:
        return solver_curves(h, travel, delta), False
    except TravelNotReached:
        return solver_curves(h, travel, delta, delta_inside=True), True


def steer_curves(h, rack: np.ndarray) -> dict[str, np.ndarray]:
    """Rack-travel sweep at design wheel travel (wheel-centre height held): rack pickup moved
    ``rack`` (m along y, ascending, through 0), each station solved from its neighbour toward 0.
    Columns rack_mm, steer_deg, toe_deg, camber_deg, wheel_centre_{x,y,z}_mm."""
    from ..analysis.assembly import analysis
    from ..analysis.kinematics import _q_of
    from .hardpoints import CENTRE, build_model, design_pose

    rack = np.asarray(rack, float)
    z0 = float(h.points[CENTRE][2])
    k0 = int(np.argmin(np.abs(rack)))
    coords: list[Coords | None] = [None] * len(rack)
    for order in (range(k0, len(rack)), range(k0 - 1, -1, -1)):
        prev = coords[k0]                      # None on the first pass: start from the design
        for k in order:
            m = build_model(h, float(rack[k]))
            pose = design_pose(m) if prev is None else prev
            an = analysis(m, {n: v.value for n, v in m.design.items()}, pose)
            q, ok = an.solve(z0, _q_of(an, pose))
            if not ok:
                raise TravelNotReached(f"the steer sweep cannot reach rack travel {rack[k] * MM:.4g} mm "
                                       f"(no assembly from the neighbouring station)")
            prev = coords[k] = {n: np.asarray(v, float) for n, v in an.coordinates(q).items()}
    C = {n: np.array([c[n] for c in coords]) for n in coords[0]}
    cam, toe = wheel_angles(C[CENTRE], C["axle_inboard"], h.side)
    s = 1.0 if h.side == "left" else -1.0
    toe_d = np.degrees(toe)
    out = {"rack_mm": rack * MM, "steer_deg": -s * (toe_d - toe_d[k0]), "toe_deg": toe_d,
           "camber_deg": np.degrees(cam)}
    for i, ax in enumerate("xyz"):
        out[f"wheel_centre_{ax}_mm"] = C[CENTRE][:, i] * MM
    return out


def roll_curves(h, roll_deg: np.ndarray) -> dict[str, np.ndarray]:
    """Roll sweep of an axle (this corner and its mirror image), body-fixed axes: at body roll φ
    (ISO 8855: + right side down) each wheel travels by its contact point's height change on a
    ground plane rolled by −φ about the design centreline, z_L = −y_L tan φ, z_R = −y_R tan φ
    (wheel travel taken equal to the contact's height change: first order in the wheel's own
    camber change). The kinematic roll centre is where the two contact → FVIC lines cross; each
    wheel's camber and toe (road-vehicle signs of its own side) come with it."""
    from .hardpoints import CENTRE

    phi = np.radians(np.asarray(roll_deg, float))
    left = h if h.side == "left" else h.mirrored()
    right = left.mirrored()
    out = {"roll_deg": np.degrees(phi)}
    cols = {}
    for side, hh in (("left", left), ("right", right)):
        y = float(hh.points[CENTRE][1])
        t = -y * np.tan(phi)
        order = np.argsort(t)
        c = solver_curves(hh, t[order])
        inv = np.empty_like(order)
        inv[order] = np.arange(len(order))
        cols[side] = {k: v[inv] for k, v in c.items()}
        out[f"{side}_travel_mm"] = t * MM
        out[f"{side}_camber_deg"], out[f"{side}_toe_deg"] = cols[side]["camber_deg"], cols[side]["toe_deg"]
    L, R = cols["left"], cols["right"]
    # lines contact -> FVIC of each side (mm) in the y-z plane, crossed: P_L + a d_L = P_R + b d_R
    PL = np.stack([L["contact_y_mm"], L["contact_z_mm"]], -1)
    PR = np.stack([R["contact_y_mm"], R["contact_z_mm"]], -1)
    dL = np.stack([L["fvic_y_mm"], L["fvic_z_mm"]], -1) - PL
    dR = np.stack([R["fvic_y_mm"], R["fvic_z_mm"]], -1) - PR
    A = np.stack([dL, -dR], -1)                                   # (K, 2, 2)
    ab = np.linalg.solve(A, (PR - PL)[..., None])[..., 0]
    rc = PL + ab[:, :1] * dL
    out["roll_centre_y_mm"], out["roll_centre_z_mm"] = rc[:, 0], rc[:, 1]
    return out
