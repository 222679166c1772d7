"""The axle in MuJoCo: one MJCF with both wheels, bar arms and drop links, swept in heave, roll
and rack travel and measured on MuJoCo's own sites (``natsynth axle``).

The MJCF: each side (:func:`synth.suspension.axle.side_model_dict`: corner, bar arm on a hinge
about the bar axis, drop link as a rod) exported by mjcf_export, the right side merged into the
left's file under the prefix ``r:`` (:func:`merge_sides`); the right wheel's drive equality becomes a coupling to the
left's drive, ``z_R − z_R0 = c (z_L − z_L0)``: c = 1 in heave, c = y_R / y_L in roll (both wheel
travels are −y tan φ, so one sweep of the left drive is the roll sweep). Steer: both rack sites
moved in a copy of the model per station at design heights. The corner columns are
validate.metrics.corner_metrics (its own code, never synth's); the spring is a mount on its link
(validate.metrics.MountSpec); the bar arm's angle from its two sites.
"""

from __future__ import annotations

import numpy as np

from natsynth.synth.suspension.axle_metrics import roll_centre

MM = 1000.0
PRE = "r:"


#: attributes of an exported MJCF that name (or refer to) an element: prefixed on the right side
_NAMES = ("name", "class", "joint1", "joint2", "site", "site1", "site2", "tendon1", "body1", "body2")


def merge_sides(left_xml: str, right_xml: str) -> str:
    """One MJCF of the two exported sides: the right's names and classes prefixed ``r:``, its
    defaults, bodies, tendons and equalities added to the left's (its ``<custom>`` metadata left
    out: the left's stays, renamed ``axle``), and the right drive coupled to the left's (c = 1).
    Text-level, so every number is written as the exporter wrote it (MjSpec.to_xml rounds them)."""
    import xml.etree.ElementTree as ET

    L, R = ET.fromstring(left_xml), ET.fromstring(right_xml)
    for el in R.iter():
        for a in _NAMES:
            if a in el.attrib:
                el.set(a, PRE + el.get(a))
    for el in L.iter("text"):
        if el.get("name") == "natsynth:mechanism":
            el.set("data", "axle")
    L.set("model", "axle")
    Rdef = R.find("default")
    Ldef = L.find("default")
    for d in Rdef.findall("default"):
        Ldef.append(d)
    for tag in ("worldbody", "tendon", "equality"):
        dst = L.find(tag)
        for el in list(R.find(tag)):
            if tag == "worldbody" and el.tag in ("light", "camera"):
                continue
            dst.append(el)
    eq = next(e for e in L.find("equality") if e.get("name") == PRE + "drive")
    eq.set("joint2", "drive")
    eq.set("polycoef", "0 1 0 0 0")
    return ET.tostring(L, encoding="unicode") + "\n"


def axle_mjcf(ax, travel: float, prov: dict | None = None) -> str:
    """The two-wheel MJCF text (drive ranges ± ``travel`` m about each side's design height)."""
    from natsynth.synth.spec.load import model_from_dict
    from natsynth.synth.suspension.axle import side_model_dict
    from natsynth.synth.suspension.hardpoints import design_pose

    from .export_pose import export_assembled

    xml = {}
    for side in ("left", "right"):
        m = model_from_dict(side_model_dict(ax, side, travel))
        z0 = float(ax.corner(side).points["wheel_centre"][2])
        xml[side] = export_assembled(m, {k: v.value for k, v in m.design.items()}, design_pose(m),
                                     drive_range=(z0 - travel, z0 + travel), provenance=prov)
    return merge_sides(xml["left"], xml["right"])


def _spec(ax, side: str):
    from natsynth.mjcf_export import site_name
    from natsynth.validate.metrics import CornerSpec, MountSpec

    h = ax.corner(side)
    p = "" if side == "left" else PRE
    up = [p + site_name(f"{side}_{n}") for n in h.upright_points]
    on = ax.spring_on
    axis = (p + f"{side}_lower_wishbone_outboard", p + f"{side}_upper_wishbone_outboard")
    # the spring: a mount on its link (validate.metrics.MountSpec), its ratio a magnitude as the solver's
    spring = MountSpec("spring_length_mm", "spring_motion_ratio", ax.side_point(ax.spring_chassis, side),
                       line=(p + f"{side}_{on.a}", p + f"{side}_{on.b}", on.t), magnitude=True)
    return CornerSpec(side, h.tyre_radius, up, axis, vehicle=dict(h.vehicle), mounts=[spring])


def _sites(ax) -> list[str]:
    out = []
    for side in ("left", "right"):
        s = _spec(ax, side)
        p = "" if side == "left" else PRE
        out += s.upright_sites + list(s.steer_axis) + [n for m in s.mounts for n in m.sites()]
        out += [p + f"{side}_arb_arm_end", p + f"{side}_arb_pivot", p + f"{side}_trackrod_inboard"]
    return list(dict.fromkeys(out))


def _sweep(model, zl: np.ndarray, sites: list[str]) -> tuple[dict[str, np.ndarray], str]:
    """validate's sweep of the left drive, settled as tightly as analyze's (velocity metrics divide
    site differences by 2 delta): (site paths, problems or '')."""
    from natsynth.validate.metrics import SETTLE_TOL
    from natsynth.validate.settle import SettleOptions
    from natsynth.validate.sweep import sweep

    meas = sweep(model, values=zl, sites=sites, warn=False, settle=SettleOptions(tol=SETTLE_TOL))
    return {s: np.asarray(meas.path(s)) for s in sites}, ("; ".join(meas.messages) if not meas.ok else "")


def _pick(allv: np.ndarray, want: np.ndarray, S: dict) -> dict:
    ii = np.abs(allv[:, None] - np.asarray(want)[None, :]).argmin(axis=0)
    return {k: v[ii] for k, v in S.items()}


def _design(spec, d0: dict) -> dict[str, float]:
    cen, axp = spec.upright_sites[0], spec.upright_sites[1]
    b = d0[cen] - d0[axp]
    sg = 1.0 if spec.side == "left" else -1.0
    n = b / np.linalg.norm(b, axis=-1, keepdims=True)
    down = np.stack([n[:, 0] * n[:, 2], n[:, 1] * n[:, 2], n[:, 2] ** 2 - 1.0], -1)
    cy = (d0[cen] + spec.tyre_radius * down / np.linalg.norm(down, axis=-1, keepdims=True))[0, 1]
    return {"centre_z": float(d0[cen][0, 2]), "toe_deg": float(np.degrees(np.arctan2(b[0, 0], sg * b[0, 1]))),
            "contact_y": float(cy)}


def _angles(ax, side: str, T: dict) -> tuple[np.ndarray, np.ndarray]:
    """Camber and toe (deg) of one side's wheel from its two spin-axis sites."""
    spec = _spec(ax, side)
    sg = 1.0 if side == "left" else -1.0
    b = T[spec.upright_sites[0]] - T[spec.upright_sites[1]]
    return np.degrees(np.arctan2(-b[:, 2], np.hypot(b[:, 0], b[:, 1]))), np.degrees(np.arctan2(b[:, 0], sg * b[:, 1]))


def _spring(ax, side: str, T: dict) -> np.ndarray:
    """Spring length (m) from the sites of its link's ends."""
    return _spec(ax, side).mounts[0].length(T)


def _arm_angle(S: dict, side: str) -> np.ndarray:
    p = "" if side == "left" else PRE
    d = S[p + f"{side}_arb_arm_end"] - S[p + f"{side}_arb_pivot"]
    return np.arctan2(d[:, 2], d[:, 0])


def _side(ax, side: str, c, cm, cp, delta, d0) -> dict[str, np.ndarray]:
    from natsynth.validate.metrics import corner_metrics

    spec = _spec(ax, side)
    r = corner_metrics(spec, c, cm, cp, delta, _design(spec, d0))
    p = "" if side == "left" else PRE
    dz = cp[spec.upright_sites[0]][:, 2] - cm[spec.upright_sites[0]][:, 2]
    g = (_arm_angle(cp, side) - _arm_angle(cm, side)) / dz
    arm = np.linalg.norm(c[p + f"{side}_arb_arm_end"] - c[p + f"{side}_arb_pivot"], axis=-1)
    r["arb_link_motion_ratio"] = arm * np.abs(g)
    r["wheel_rate_n_per_mm"] = ax.spring_rate * r["spring_motion_ratio"] ** 2 / MM
    r["wheel_rate_roll_n_per_mm"] = (ax.spring_rate * r["spring_motion_ratio"] ** 2 + 2 * ax.arb_stiffness * g**2) / MM
    return {f"{side}_{k}": v for k, v in r.items()}


def _twist(S, d0) -> np.ndarray:
    return np.degrees(_arm_angle(S, "left") - _arm_angle(S, "right")
                      - (_arm_angle(d0, "left") - _arm_angle(d0, "right"))[0])


def heave(xml: str, ax, travel: np.ndarray, delta: float) -> tuple[dict[str, np.ndarray], str]:
    """MuJoCo's heave columns (both wheels together: the coupling as written, c = 1)."""
    zl0 = float(ax.left.points["wheel_centre"][2])
    t = np.asarray(travel, float)
    allt = np.unique(np.round(np.concatenate([t, t - delta, t + delta, [0.0]]), 12))
    S, msg = _sweep(xml, zl0 + allt, _sites(ax))
    c, cm, cp, d0 = (_pick(allt, x, S) for x in (t, t - delta, t + delta, np.array([0.0])))
    out = {"travel_mm": t * MM}
    for side in ("left", "right"):
        out.update(_side(ax, side, c, cm, cp, delta, d0))
    out["bar_twist_deg"] = _twist(c, d0)
    return out, msg


def roll(xml: str, ax, roll_deg: np.ndarray, delta: float, droll: float) -> tuple[dict[str, np.ndarray], str]:
    """MuJoCo's roll columns: the coupling c = y_R / y_L, one sweep of the left drive."""
    from natsynth.validate.model import load_mjcf

    yl, yr = float(ax.left.points["wheel_centre"][1]), float(ax.right.points["wheel_centre"][1])
    m = load_mjcf(xml).model
    import mujoco

    e = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, PRE + "drive")
    m.eq_data[e, 1] = yr / yl
    phi = np.asarray(roll_deg, float)
    zl0 = float(ax.left.points["wheel_centre"][2])
    allp = np.unique(np.round(np.concatenate([phi, phi - droll, phi + droll, [0.0]]), 12))
    tl = -yl * np.tan(np.radians(allp))
    # the difference stations: the left wheel at tl +- delta; the right at tr +- delta is the
    # left at tl +- delta / c
    cfac = yr / yl
    tlp = -yl * np.tan(np.radians(phi))
    extra = np.concatenate([tlp - delta, tlp + delta, tlp - delta / cfac, tlp + delta / cfac])
    allz = np.unique(np.round(np.concatenate([tl, extra]), 12))
    S, msg = _sweep(m, zl0 + allz, _sites(ax))
    c, d0 = _pick(allz, tlp, S), _pick(allz, np.array([0.0]), S)
    out: dict[str, np.ndarray] = {"roll_deg": phi, "left_travel_mm": tlp * MM, "right_travel_mm": cfac * tlp * MM}
    for side, (lo, hi) in (("left", (tlp - delta, tlp + delta)),
                           ("right", (tlp - delta / cfac, tlp + delta / cfac))):
        if hi[0] < lo[0]:
            lo, hi = hi, lo
        out.update(_side(ax, side, c, _pick(allz, lo, S), _pick(allz, hi, S), delta, d0))
    out["roll_centre_y_mm"], out["roll_centre_z_mm"] = roll_centre(out)
    lo_, hi_ = (_pick(allz, -yl * np.tan(np.radians(phi + d)), S) for d in (-droll, droll))
    for side in ("left", "right"):
        sg = 1.0 if side == "left" else -1.0
        (cl, tl_), (ch, th) = _angles(ax, side, lo_), _angles(ax, side, hi_)
        out[f"{side}_roll_camber_deg_per_deg"] = (ch - cl) / (2 * droll)
        out[f"{side}_roll_steer_deg_per_deg"] = -sg * (th - tl_) / (2 * droll)
    out["bar_twist_deg"] = _twist(c, d0)
    e = 0.5 * ax.arb_stiffness * np.radians(out["bar_twist_deg"]) ** 2
    for side in ("left", "right"):
        e = e + 0.5 * ax.spring_rate * (_spring(ax, side, c) - _spring(ax, side, d0)[0]) ** 2
    out["elastic_energy_j"] = e
    return out, msg


def steer(xml: str, ax, rack: np.ndarray) -> tuple[dict[str, np.ndarray], str]:
    """MuJoCo's steer columns: both rack sites moved ``rack`` (m, y) in a copy of the model per
    station, settled at the design heights (the coupling holds the right one with the left)."""
    import mujoco

    from natsynth.validate.model import load_mjcf

    zl0 = float(ax.left.points["wheel_centre"][2])
    rows, problems = [], []
    sites = _sites(ax)
    for r in np.asarray(rack, float):
        m = load_mjcf(xml).model
        for side in ("left", "right"):
            p = "" if side == "left" else PRE
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, p + f"{side}_trackrod_inboard")
            if sid < 0 or m.site_bodyid[sid] != 0:
                raise ValueError(f"{xml}: site {p}{side}_trackrod_inboard is not a chassis (world) site")
            m.site_pos[sid, 1] += r
        T, msg = _sweep(m, np.array([zl0]), sites)
        if msg:
            problems.append(f"rack {r * MM:.4g} mm: {msg}")
        rows.append({k: v[0] for k, v in T.items()})
    S = {k: np.array([row[k] for row in rows]) for k in rows[0]}
    k0 = int(np.argmin(np.abs(np.asarray(rack, float))))
    out: dict[str, np.ndarray] = {"rack_mm": np.asarray(rack, float) * MM}
    for side in ("left", "right"):
        spec = _spec(ax, side)
        sg = 1.0 if side == "left" else -1.0
        b = S[spec.upright_sites[0]] - S[spec.upright_sites[1]]
        toe = np.degrees(np.arctan2(b[:, 0], sg * b[:, 1]))
        out[f"{side}_steer_deg"] = sg * (toe[k0] - toe)
        out[f"{side}_toe_deg"] = toe
        out[f"{side}_camber_deg"] = np.degrees(np.arctan2(-b[:, 2], np.hypot(b[:, 0], b[:, 1])))
    _steering_figures(ax, out)
    return out, "; ".join(problems)


def _steering_figures(ax, out: dict) -> None:
    """Ackermann % and steering ratio of MuJoCo's steer angles (the same formulas as the solver's
    columns: they are definitions, not kinematics)."""
    from natsynth.synth.suspension.axle_metrics import ackermann_pct, kingpin_track

    rk = out["rack_mm"] / MM
    if "wheelbase" in ax.left.vehicle:
        out["ackermann_pct"] = ackermann_pct(out["left_steer_deg"], out["right_steer_deg"], kingpin_track(ax),
                                             ax.left.vehicle["wheelbase"])
    if ax.rack_per_rev is not None and len(rk) > 1:
        sw = rk / ax.rack_per_rev * 360.0
        out["steering_wheel_deg"] = sw
        mean = (out["left_steer_deg"] + out["right_steer_deg"]) / 2
        out["steering_ratio"] = np.gradient(sw, rk) / np.gradient(mean, rk)


def agreement(sol: dict, mj: dict, half_span_m: float | None = None) -> dict[str, float]:
    """Largest |solver - MuJoCo| per column (NaN in both: agreement); instant-centre columns of
    each side and the axle's roll centre at a 1 m lever and, with ``half_span_m`` (the difference
    step, m), the velocity columns by their span, as natsynth analyze (its IC_NOTE)."""
    from .analyze import IC_COLS, by_span

    out = {}
    for c in sol:
        if c not in mj:
            continue
        a, b = np.asarray(sol[c], float), np.asarray(mj[c], float)
        d = np.where(np.isnan(a) & np.isnan(b), 0.0, np.abs(a - b))
        side, _, base = c.partition("_")
        if side in ("left", "right") and base in IC_COLS:
            ya, za, w = IC_COLS[base]
            lever = np.hypot(np.asarray(sol[f"{side}_{ya}"]) - np.asarray(sol[f"{side}_{w}"]),
                             np.asarray(sol[f"{side}_{za}"]) - np.asarray(sol[f"{side}_wheel_centre_z_mm"]))
            d = d / np.maximum(1.0, lever / 1000.0) ** 2
        if c in ("roll_centre_y_mm", "roll_centre_z_mm"):
            # the crossing of the two contact -> FVIC lines: d away from the centreline's ground
            # point it moves as an instant centre does (d^2 x the lines' angle error): 1 m lever too
            lever = np.hypot(np.asarray(sol["roll_centre_y_mm"]), np.asarray(sol["roll_centre_z_mm"]))
            d = d / np.maximum(1.0, lever / 1000.0) ** 2
        d = by_span(c, d, half_span_m)
        out[c] = float(np.max(d)) if not np.isnan(d).any() else float("inf")
    return out
