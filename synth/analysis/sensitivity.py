"""Sensitivities of a mechanism's motion to its parameters by the implicit function theorem.

At a configuration q of Φ(q, p) = 0 (kinematic analysis: the drive value held, every design
variable and every fixed-point coordinate a constant p_j), differentiating gives

    J_q dq/dp = −∂Φ/∂p,

solved in the least-squares sense (redundant equations are normal: the system is consistent).
∂Φ/∂p comes from the constraint kinds' own analytic Jacobians with respect to *every* argument,
constant ones included (:func:`jacobian_z`), so no finite difference is involved. A metric m(q)
(camber, toe, a coordinate) then has dm/dp = ∂m/∂q · dq/dp.

Nothing here knows where the model came from: any :class:`synth.core.model.Model` that kinematic
analysis accepts (a spec today, a hardpoint table later) and any design work.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.model import AXES, Model
from ..core.problem import Problem
from .kinematics import DRIVE, Analysis, Drive

AXIS_NAMES = list(AXES)


def jacobian_z(problem: Problem, x: np.ndarray) -> np.ndarray:
    """Weighted ∂Φ/∂z, dense ``(m, len(z))``: the Jacobian with respect to the unknowns *and*
    every constant slot of the extended vector (rows in :meth:`Problem.residual` order)."""
    z = problem.z(x)
    out = np.zeros((problem.m, z.size))
    for inst, sl in zip(problem.instances, problem.slices):
        kind = inst.kind
        R, m = inst.index[0].shape[0], kind.n_eq()
        rows = np.arange(sl.start, sl.stop).reshape(R, m)
        for blk, ix in zip(kind.compute_jacobian([z[i] for i in inst.index]), inst.index):
            blk = np.broadcast_to(blk, (R, m, ix.shape[1])) * inst.weight
            np.add.at(out, (rows[:, :, None], ix[:, None, :]), blk)
    return out


def parameter_slots(an: Analysis, names: Sequence[str] | None = None) -> dict[str, int]:
    """Slots in z of the analysis parameters: design variables by name, fixed-point coordinates
    as ``POINT.x`` / ``.y`` / ``.z`` (only those given as numbers: a coordinate that names a
    design variable is that variable). ``names`` selects and orders them."""
    lay = an.problem.layout
    slots: dict[str, int] = {}
    for n, i in lay.design_index.items():
        if n != DRIVE and i >= an.problem.nx:
            slots[n] = int(i)
    for n, e in an.model.entities.items():
        if e.kind == "fixed":
            for k, c in enumerate(e.value or []):
                if not isinstance(c, str):
                    slots[f"{n}.{AXIS_NAMES[k]}"] = int(lay.entity_index[n][0, k])
    if names is None:
        return slots
    missing = [n for n in names if n not in slots]
    if missing:
        raise KeyError(f"unknown parameter(s) {', '.join(missing)}; known: {', '.join(slots)}")
    return {n: slots[n] for n in names}


def state_sensitivity(an: Analysis, q: np.ndarray, slots: dict[str, int]) -> np.ndarray:
    """dq/dp at configuration ``q`` (drive held): ``(nx, len(slots))``."""
    P = an.problem
    Jz = jacobian_z(P, q)
    Jq = Jz[:, : P.nx]
    Jp = Jz[:, list(slots.values())]
    return -np.linalg.lstsq(Jq, Jp, rcond=1e-12)[0]


def _point_index(an: Analysis, name: str) -> np.ndarray:
    return an.problem.layout.entity_index[name][0]


def camber_toe_gradients(c: np.ndarray, a_pt: np.ndarray, side: str) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Camber, toe (rad) and their gradients with respect to the spin-axis vector a = c − a_pt
    (same conventions as :func:`synth.suspension.wheel.wheel_angles`)."""
    a = np.asarray(c, float) - np.asarray(a_pt, float)
    ax, ay, az = a
    h = float(np.hypot(ax, ay))
    s = 1.0 if side == "left" else -1.0
    camber = float(np.arctan2(-az, h))
    toe = float(np.arctan2(ax, s * ay))
    den_c = az * az + h * h
    # d atan2(u, v) = (v du − u dv) / (u² + v²) with u = −a_z, v = |a_xy|
    g_c = np.array([az * ax / h, az * ay / h, -h]) / den_c
    den_t = ax * ax + ay * ay
    g_t = np.array([s * ay, -s * ax, 0.0]) / den_t
    return camber, toe, g_c, g_t


@dataclass
class WheelSensitivity:
    """Nominal curves and their derivatives along a sweep (SI: rad, m, per m or per unit of p)."""

    values: np.ndarray                 # (K,) drive values of the stations
    parameters: list[str]
    camber: np.ndarray                 # (K,)
    toe: np.ndarray                    # (K,)
    lateral: np.ndarray                # (K,) wheel-centre y
    d_camber: np.ndarray               # (K, P)
    d_toe: np.ndarray                  # (K, P)
    d_lateral: np.ndarray              # (K, P)
    q: np.ndarray                      # (K, nx) the configurations


def wheel_sensitivity(model: Model, design: dict[str, float], pose: dict[str, list[float]], drive: Drive,
                      values: np.ndarray, centre: str, axis_point: str, side: str = "left",
                      parameters: Sequence[str] | None = None) -> WheelSensitivity:
    """Camber, toe and wheel-centre y over ``values`` (a continuous sweep from ``pose``, both ways)
    and their derivatives with respect to ``parameters`` (default: every design variable and
    fixed-point coordinate) by the implicit function theorem. Raises ValueError when the sweep
    does not reach every station."""
    an = Analysis(model, design, pose, drive)
    values = np.asarray(values, float)
    ref = drive.value(pose)
    order = np.argsort(values)
    v_sorted = values[order]
    up, down = v_sorted[v_sorted >= ref], v_sorted[v_sorted < ref][::-1]
    Q = np.full((values.size, an.problem.nx), np.nan)
    qs = []
    for part in (down, up):
        if part.size:
            sw = an.sweep(part)
            if not sw.complete:
                raise ValueError(f"the sweep from the reference pose stops: {sw.message}")
            qs.append((part, sw.q))
    for part, q in qs:
        for v, qq in zip(part, q):
            Q[np.flatnonzero(values == v)] = qq
    slots = parameter_slots(an, parameters)
    ic, ia = _point_index(an, centre), _point_index(an, axis_point)
    K, Pn = values.size, len(slots)
    cam, toe, lat = np.empty(K), np.empty(K), np.empty(K)
    dc, dt, dl = np.empty((K, Pn)), np.empty((K, Pn)), np.empty((K, Pn))
    for k in range(K):
        an.set_drive(values[k])
        z = an.problem.z(Q[k])
        c, a = z[ic], z[ia]
        cam[k], toe[k], g_c, g_t = camber_toe_gradients(_xyz(c), _xyz(a), side)
        lat[k] = c[1]
        dq = state_sensitivity(an, Q[k], slots)
        dz = np.zeros((z.size, Pn))
        dz[: an.problem.nx] = dq
        for j, s in enumerate(slots.values()):
            dz[s, j] += 1.0  # a fixed point's own coordinate moves with it
        da = (dz[ic] - dz[ia])[: len(c)]
        dc[k] = g_c[: len(c)] @ da
        dt[k] = g_t[: len(c)] @ da
        dl[k] = dz[ic][1]
    return WheelSensitivity(values, list(slots), cam, toe, lat, dc, dt, dl, Q)


def _xyz(p: np.ndarray) -> np.ndarray:
    return np.pad(np.asarray(p, float), (0, 3 - len(p)))
