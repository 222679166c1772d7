"""Sensitivities and re-alignment of a hardpoint table with *table semantics*: a hardpoint moves
and everything the table implies follows — the link lengths, the upright's offsets from the wheel
centre, the design ride height (travel stays relative to the table's wheel-centre height) — as if
the moved table were read again and the model rebuilt (:func:`synth.suspension.hardpoints.build_model`).

The model's parameters p (design values: link lengths ``L_*``, upright offsets ``P_x``; fixed-point
coordinates ``P.x``; the drive value of a station, z_wc + travel) are functions p(T) of the table T.
Their Jacobian ∂p/∂T comes from central differences of that closed-form map (algebra only: rod
lengths and point differences; step 1e-6 m, truncation ~ (h / L)² ≈ 4e-12 relative), and the
kinematics by the implicit function theorem (:mod:`synth.analysis.sensitivity`: J_q dq = −∂Φ/∂p dp):

    dm/dT = ∂m/∂z · (E_p + [dq/dp; 0]) · ∂p/∂T

Re-alignment at ride height (``realign``: "toe", "camber" or both) holds the design toe and / or
camber at the baseline's: toe by the track-rod length, camber by the camber control of the
architecture (:data:`CAMBER_CONTROL`: the upper links' lengths together, or a MacPherson's top mount
moved in y). With controls u and held metrics g(T, u) = g₀: du/dT = −(∂g/∂u)⁻¹ ∂g/∂T, and the
re-aligned derivative is dm/dT + ∂m/∂u du/dT. :func:`table_curves` does the same re-alignment by
Newton's method on u (the brute force the derivatives are tested against).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analysis.assembly import analysis, sweep_travel
from ..analysis.kinematics import DRIVE, _q_of
from ..analysis.sensitivity import camber_toe_gradients, jacobian_z, parameter_slots
from ..solvers.newton import newton
from ..spec.load import model_from_dict
from .hardpoints import AXIS_POINT, CENTRE, Hardpoints, design_pose, model_dict
from .metrics import TravelNotReached
from .wheel import wheel_angles

#: the camber control of each architecture: parameters moved together by one control value u (m)
CAMBER_CONTROL = {"double_wishbone": ["L_upper_wishbone_front_leg", "L_upper_wishbone_rear_leg"],
                  "multilink": ["L_upper_front_link", "L_upper_rear_link"],
                  "macpherson": ["strut_top.y"]}
TOE_CONTROL = ["L_trackrod"]
REALIGN = ("toe", "camber")
#: half step of the central differences of the table → parameter map (m)
MAP_STEP = 1e-6
METRICS = ("camber", "toe", "y")


def coordinates_of(h: Hardpoints) -> list[str]:
    """Every coordinate of the table, ``POINT.x`` (spin-axis points included: wheel_centre, axle_inboard)."""
    return [f"{n}.{a}" for n in h.points for a in "xyz"]


def controls(h: Hardpoints, realign: tuple[str, ...]) -> dict[str, list[str]]:
    """Re-alignment control → the parameters it moves (each by the control value)."""
    out = {}
    for r in realign:
        if r not in REALIGN:
            raise ValueError(f"realign {r!r}: expected one of {', '.join(REALIGN)}")
        out[r] = TOE_CONTROL if r == "toe" else CAMBER_CONTROL[h.architecture]
    return out


def table_doc(h: Hardpoints, u: dict[str, float] | None = None, ctrl: dict[str, list[str]] | None = None) -> dict:
    """The model document of the table, with control values ``u`` (m) added to their parameters."""
    doc = model_dict(h)
    for name, dv in (u or {}).items():
        for p in (ctrl or {})[name]:
            if "." in p:
                pt, ax = p.split(".")
                doc["points"][pt]["fixed"]["xyz".index(ax)] += dv
            else:
                doc["design"][p]["value"] += dv
    return doc


def parameters_of(h: Hardpoints) -> dict[str, float]:
    """p(T): design values, fixed-point coordinates, and the design drive value (z of the wheel centre)."""
    doc = model_dict(h)
    out = {k: float(v["value"]) for k, v in doc["design"].items()}
    for n, p in doc["points"].items():
        if "fixed" in p:
            out.update({f"{n}.{a}": float(c) for a, c in zip("xyz", p["fixed"])})
    out[DRIVE] = float(h.points[CENTRE][2])
    return out


def parameter_jacobian(h: Hardpoints, coords: list[str]) -> tuple[list[str], np.ndarray]:
    """(parameter names, ∂p/∂T ``(P, N)``) by central differences of the closed-form map."""
    names = list(parameters_of(h))
    G = np.zeros((len(names), len(coords)))
    for j, c in enumerate(coords):
        pt, ax = c.split(".")
        e = np.zeros(3)
        e["xyz".index(ax)] = MAP_STEP
        pp, pm = parameters_of(h.moved({pt: e})), parameters_of(h.moved({pt: -e}))
        G[:, j] = [(pp[n] - pm[n]) / (2 * MAP_STEP) for n in names]
    return names, G


def _sweep_model(h: Hardpoints, model, travel: np.ndarray):
    """The analysis and its configurations q ``(K, nx)`` at the travels (m from the table's design)."""
    design = {k: v.value for k, v in model.design.items()}
    pose = design_pose(model)
    z0 = float(h.points[CENTRE][2])
    values = z0 + np.asarray(travel, float)
    tr = sweep_travel(model, design, pose, values, reference_value=z0)
    want = np.isin(tr.values, values)
    if not tr.ok[want].all():
        lost = (tr.values[want & ~tr.ok] - z0) * 1000
        raise TravelNotReached(f"the sweep cannot reach travel {lost[np.argmin(np.abs(lost))]:.4g} mm: {tr.message}")
    an = analysis(model, design, pose)
    Q = []
    for k, v in enumerate(tr.values[want]):
        q, ok = an.solve(float(v), _q_of(an, {n: a[want][k] for n, a in tr.coords.items()}))
        Q.append(q)
    order = np.argsort(np.argsort(values))          # values may come unsorted: back to their order
    return an, values, np.array(Q)[order]


@dataclass
class TableSensitivity:
    """Camber, toe (rad), wheel-centre y (m) at the travels and their derivatives per m of table
    coordinate (``(K, N)``); with ``realign``, the design toe / camber held by the controls."""

    travel: np.ndarray
    coordinates: list[str]
    realign: tuple[str, ...]
    values: dict[str, np.ndarray]
    derivs: dict[str, np.ndarray]


def _station(an, q: np.ndarray, v: float, slots: list[int], G: np.ndarray, h: Hardpoints) -> np.ndarray:
    """d(camber, toe, y)/d(columns of G) at one station: ``(3, N)``, and the metrics ``(3,)``."""
    P = an.problem
    an.set_drive(v)
    Jz = jacobian_z(P, q)
    dz = np.zeros((Jz.shape[1], G.shape[1]))
    dz[slots] = G
    dz[: P.nx] = -np.linalg.lstsq(Jz[:, : P.nx], Jz[:, slots] @ G, rcond=1e-12)[0]
    z = P.z(q)
    ic, ia = P.layout.entity_index[CENTRE][0], P.layout.entity_index[AXIS_POINT][0]
    cam, toe, g_c, g_t = camber_toe_gradients(z[ic], z[ia], h.side)
    da = dz[ic] - dz[ia]
    return np.array([cam, toe, z[ic][1]]), np.stack([g_c @ da, g_t @ da, dz[ic][1]])


def _derivatives(h: Hardpoints, model, travel: np.ndarray, coords: list[str],
                 ctrl: dict[str, list[str]]) -> tuple[np.ndarray, np.ndarray]:
    """Metrics ``(K, 3)`` and derivatives ``(K, 3, N + C)`` w.r.t. the coordinates, then the controls."""
    an, values, Q = _sweep_model(h, model, travel)
    slot_of = parameter_slots(an)
    slot_of[DRIVE] = int(an.problem.layout.design_index[DRIVE])
    names, G = parameter_jacobian(h, coords)
    C = np.zeros((len(names), len(ctrl)))
    for i, ps in enumerate(ctrl.values()):
        for p in ps:
            C[names.index(p), i] = 1.0
    G = np.hstack([G, C])
    keep = [i for i, n in enumerate(names) if n in slot_of]
    slots = [slot_of[names[i]] for i in keep]
    out = [_station(an, Q[k], float(values[k]), slots, G[keep], h) for k in range(len(values))]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


def table_sensitivity(h: Hardpoints, travel: np.ndarray, coords: list[str] | None = None,
                      realign: tuple[str, ...] = ()) -> TableSensitivity:
    """Table-semantics derivatives at ``travel`` (m from design; design 0 is added when missing)."""
    coords = coordinates_of(h) if coords is None else list(coords)
    ctrl = controls(h, realign)
    t = np.asarray(travel, float)
    allt = np.unique(np.append(t, 0.0))
    vals, D = _derivatives(h, model_from_dict(table_doc(h)), allt, coords, ctrl)
    N = len(coords)
    if ctrl:
        k0 = int(np.flatnonzero(allt == 0.0)[0])
        held = [METRICS.index(r) for r in ctrl]
        A, B = D[k0][held][:, N:], D[k0][held][:, :N]        # ∂g/∂u, ∂g/∂T at design
        du = -np.linalg.solve(A, B)                          # (C, N)
        D = D[:, :, :N] + D[:, :, N:] @ du
    ii = np.searchsorted(allt, t)
    return TableSensitivity(t, coords, tuple(realign), {m: vals[ii, i] for i, m in enumerate(METRICS)},
                            {m: D[ii, i, :N] for i, m in enumerate(METRICS)})


def _realigned(h: Hardpoints, ctrl: tuple[str, ...], goal: np.ndarray, tol: float) -> dict[str, float]:
    """The control values (tie-rod length, camber adjuster) that put the design camber / toe on
    ``goal`` (rad): Newton on the one core, the Jacobian the implicit derivative at each iterate."""
    held = [METRICS.index(r) for r in ctrl]
    jac: dict[str, np.ndarray] = {}

    def residual(x: np.ndarray) -> np.ndarray:
        vals, D = _derivatives(h, model_from_dict(table_doc(h, dict(zip(ctrl, x.tolist())), ctrl)),
                               np.array([0.0]), [], ctrl)
        jac["at_x"] = D[0][held]  # the core evaluates, then steps from the same iterate
        return vals[0][held] - goal

    def step(x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, None]:
        return -np.linalg.solve(jac["at_x"], r), None

    res = newton(residual, np.zeros(len(ctrl)), step, tol=tol, max_iter=12)
    if not res.solved:
        raise ValueError(f"the {' and '.join(ctrl)} re-alignment did not converge "
                         f"(residual {res.measure:.3g} rad)")
    return dict(zip(ctrl, res.x.tolist()))


def table_curves(h: Hardpoints, travel: np.ndarray, realign: tuple[str, ...] = (),
                 target: dict[str, float] | None = None, tol: float = 1e-13) -> dict[str, np.ndarray]:
    """Camber, toe (rad) and wheel-centre y (m) at ``travel`` of the table rebuilt as it is; with
    ``realign`` the controls first set by Newton's method so that the design camber / toe equal
    ``target`` (rad). Raises TravelNotReached; ValueError when the re-alignment does not converge."""
    ctrl = controls(h, realign)
    t = np.asarray(travel, float)
    allt = np.unique(np.append(t, 0.0))
    u = {r: 0.0 for r in ctrl}
    if ctrl:
        u = _realigned(h, ctrl, np.array([target[r] for r in ctrl]), tol)
    an, values, Q = _sweep_model(h, model_from_dict(table_doc(h, u, ctrl)), allt)
    ii = np.searchsorted(allt, t)
    P = an.problem
    ic, ia = P.layout.entity_index[CENTRE][0], P.layout.entity_index[AXIS_POINT][0]
    Z = np.array([P.z(q) for q in Q])
    cam, toe = wheel_angles(Z[:, ic], Z[:, ia], h.side)
    out = {"camber": cam[ii], "toe": toe[ii], "y": Z[ii][:, ic][:, 1]}
    return out | {f"u_{r}": np.array(v) for r, v in u.items()}
