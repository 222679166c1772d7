"""Settling one drive value in MuJoCo: the options (``SettleOptions``) and the per-point engine.

``mj_step`` with the quasi-static options is a Newton assembly solver: the drive equality gets its
new target and the mechanism is stepped until it no longer moves and every equality holds. The
sweep (``validate.sweep``) strings these settles together by continuation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from .model import DriveJoint, QuasiStatic


@dataclass(frozen=True)
class SettleOptions:
    """How a sweep point is settled and judged.

    Attributes
    ----------
    max_steps : int
        ``mj_step`` cap per point; reaching it without settling is a failure.
    tol : float
        Settled when one step moves ``qpos`` by less than ``tol`` (``timestep * |qvel|``, rad or
        length) and every equality residual ``|efc_pos|`` is below ``tol``.
    predictor : bool
        Seed each point by secant extrapolation of the two previous settled states (through
        ``mj_differentiatePos`` / ``mj_integratePos``, so ball-joint quaternions stay unit). Saves
        1-2 steps a point; set False for a pure previous-state seed.
    quasi_static : QuasiStatic or None
        Solver options applied to a private copy of the model; ``None`` keeps the file's options.
    jump_ratio, jump_window, jump_floor : float, int, float
        Branch-jump detector parameters (see ``geometry.detect_branch_jumps``).
    max_step : float or None
        Largest drive step of the continuation (rad or length): the sweep sub-steps between
        stations further apart (``validate.continuation``). ``None``: 2° for a crank, 1/40 of the
        travelled range for a slide.
    """

    max_steps: int = 200
    tol: float = 1e-10
    predictor: bool = True
    quasi_static: QuasiStatic | None = field(default_factory=QuasiStatic)
    jump_ratio: float = 5.0
    jump_window: int = 3
    jump_floor: float = 1e-9
    max_step: float | None = None


#: the predictor extrapolates over at most this many times the spacing of the states it uses; a
#: sweep's own stations are evenly spaced (ratio 1) and the approach from the reference at most
#: one station step, so only a history crowded by round-off or an inserted precision point is refused
MAX_EXTRAPOLATION = 4.0


# ---- the sweep ---------------------------------------------------------------------------------

class _Settler:
    """Holds the model, data and cached views; ``settle`` is the per-point hot path."""

    def __init__(self, m: mujoco.MjModel, drv: DriveJoint, opt: SettleOptions):
        self.m, self.drv, self.opt = m, drv, opt
        self.d = mujoco.MjData(m)
        # the equality that holds the input now: the drive, or another joint's (a circuit trace
        # passing a limit position holds another joint instead)
        self.held, self.held_qpos0 = drv.eq_id, drv.qpos0
        self.d.eq_active[drv.eq_id] = 1
        mujoco.mj_fwdPosition(m, self.d)
        self._rows()
        self.vtol2 = (opt.tol / m.opt.timestep) ** 2
        # plain vector arithmetic is exact for the predictor unless a ball/free joint has a quaternion
        self.linear_q = m.nq == m.nv
        self.dq1 = np.zeros(m.nv)
        self.dq2 = np.zeros(m.nv)
        # fixed-size MjData buffers: the views stay valid for the life of d (efc_* do not: per step)
        self.qpos, self.qvel = self.d.qpos, self.d.qvel
        self.eq_data = m.eq_data
        self.last_n = 1

    def _rows(self) -> None:
        """The equality rows of the forward-computed state and which of them close the loops."""
        self.ne = int(self.d.ne)
        # MuJoCo puts the equality rows first in efc_*; every residual read relies on it
        if not np.all(self.d.efc_type[:self.ne] == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)):
            raise RuntimeError("unexpected efc row order: equality rows are not first")
        ids = np.asarray(self.d.efc_id[:self.ne])
        self.loop_rows = np.flatnonzero(ids != self.held)

    def hold_with(self, eq_id: int, qpos0: float) -> None:
        """Hold the input by the one-joint equality ``eq_id`` (its joint's ``qpos0``) instead of the
        current one, which is released; the state is forward-computed again."""
        if eq_id == self.held:
            return
        self.d.eq_active[self.held] = 0
        self.d.eq_active[eq_id] = 1
        self.held, self.held_qpos0 = eq_id, qpos0
        mujoco.mj_fwdPosition(self.m, self.d)
        self._rows()
        self.last_n = 1

    def settle(self, value: float) -> tuple[int, bool]:
        """Hold the input at ``value`` and ``mj_step`` until settled: (steps, settled). The one
        convergence test of ``validate``: the last step moved ``qpos`` by less than ``tol`` and every
        equality row (loops and the holding one) is within ``tol`` too."""
        m, d = self.m, self.d
        self.eq_data[self.held, 0] = value - self.held_qpos0
        qvel, vtol2, tol, ne = self.qvel, self.vtol2, self.opt.tol, self.ne
        step = mujoco.mj_step
        # the previous point needed last_n steps: take all but the last one in one C call (no
        # per-step Python check), then check after every step
        n = max(1, min(self.last_n - 1, self.opt.max_steps))
        step(m, d, n)
        while True:
            if qvel @ qvel < vtol2:
                # efc_pos is from this step's forward pass (the pre-step state): a step that moved
                # nothing means it holds for the final state too (rechecked after fwdPosition)
                if ne == 0 or np.abs(d.efc_pos[:ne]).max() < tol:
                    self.last_n = n
                    return n, True
            if n >= self.opt.max_steps:
                self.last_n = 1
                return n, False
            step(m, d)
            n += 1

    def predict(self, q0: np.ndarray | None, q1: np.ndarray, q2: np.ndarray, u: tuple) -> bool:
        """Seed the state by extrapolating the settled states ``q0, q1, q2`` (at drive values
        ``u[0..2]``) to ``u[3]``: quadratic with three states, secant with two (``q0 = None``).
        In the tangent space at ``q2`` (``mj_differentiatePos``) so quaternions stay unit.

        Returns False, leaving the state at ``q2`` untouched, when the history is too close
        together for the step: an extrapolation over more than MAX_EXTRAPOLATION of the history's
        own spacing multiplies that spacing's round-off (a station 3e-35 beside the reference made
        the secant factor 1e33: a NaN state). The quadratic then falls back to the secant."""
        u0, u1, u2, u3 = u
        h = abs(u3 - u2)
        if not h <= MAX_EXTRAPOLATION * abs(u1 - u2):
            return False
        if q0 is not None and not h <= MAX_EXTRAPOLATION * min(abs(u0 - u1), abs(u0 - u2)):
            q0 = None
        m = self.m
        if self.linear_q:
            x1 = q1 - q2
            x0 = None if q0 is None else q0 - q2
        else:
            mujoco.mj_differentiatePos(m, self.dq1, 1.0, q2, q1)
            x1 = self.dq1
            x0 = None
            if q0 is not None:
                mujoco.mj_differentiatePos(m, self.dq2, 1.0, q2, q0)
                x0 = self.dq2
        if x0 is None:
            dx = x1 * ((u3 - u2) / (u1 - u2))
        else:
            # Lagrange through (u0, x0), (u1, x1), (u2, 0) evaluated at u3
            l0 = (u3 - u1) * (u3 - u2) / ((u0 - u1) * (u0 - u2))
            l1 = (u3 - u0) * (u3 - u2) / ((u1 - u0) * (u1 - u2))
            dx = l0 * x0 + l1 * x1
        if self.linear_q:
            self.qpos[:] = q2 + dx
        else:
            self.qpos[:] = q2
            mujoco.mj_integratePos(m, self.qpos, dx, 1.0)
        self.qvel[:] = 0.0
        return True

    def loop_violation(self) -> float:
        """Largest loop-closure ``|efc_pos|`` of the current state (after ``mj_fwdPosition``)."""
        e = self.d.efc_pos[:self.ne]
        return float(np.abs(e[self.loop_rows]).max()) if self.loop_rows.size else 0.0


__all__ = ["SettleOptions"]
