"""MuJoCo held quasi-statically: one joint (the drive, or another) held at a value, the rest
settled by MuJoCo's own dynamics and soft equalities; and the trace samples it produces.

Only MuJoCo state is read; nothing here knows how the mechanism was designed.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .model import load_mjcf, resolve_drive
from .settle import SettleOptions, _Settler

#: how far a circuit trace's settle is taken (rad or length): one step moves qpos by less than this
#: (the trace's former velocity test, |qvel| < 1e-10 at the 0.01 s quasi-static timestep) and
#: every equality row is within it, the one convergence test of ``validate.settle``
SETTLE_TOL = 1e-12
#: mj_step per settle: a held value is a small move from a settled state
MAX_STEPS = 60


@dataclass
class CircuitTrace:
    """Samples of a MuJoCo circuit trace."""

    drive: np.ndarray                 # (K,) drive joint qpos (absolute: rad for a crank)
    branch: np.ndarray                # (K,) branch index (0 = the start branch)
    sites: dict[str, np.ndarray]      # name -> (K, 3)
    qpos: np.ndarray                  # (K, nq) MuJoCo states, to restart from any sample
    limits: list[dict[str, float]] = field(default_factory=list)
    closed: bool = False
    message: str = ""
    max_violation: float = 0.0
    model: mujoco.MjModel | None = None  # the compiled copy (with hold equalities) it was traced on
    arc: np.ndarray | None = None     # (K,) arc index in trace order (the start arc counted again)
    period: float = 0.0               # closed: fractional sample index at which the start recurs


HOLD = "validate:hold:"  # prefix of the joint equalities we add to hold other joints


def with_hold_equalities(path: str | os.PathLike) -> mujoco.MjModel:
    """Load ``path`` with an inactive joint equality for every other hinge/slide joint.

    Past a limit position of the input the mechanism is moved by holding another joint instead;
    these equalities exist only in our private compiled copy, never in the user's file. The
    quasi-static options give them the drive's stiffness, as every equality of the copy.
    """
    def add_holds(spec: mujoco.MjSpec) -> None:
        drive = next((e for e in spec.equalities if e.name == "drive"), None)
        if drive is None:
            raise KeyError(f"{path}: no equality named 'drive'")
        for j in spec.joints:
            if j.name and j.name != drive.name1 and j.type in (mujoco.mjtJoint.mjJNT_HINGE,
                                                                mujoco.mjtJoint.mjJNT_SLIDE):
                e = spec.add_equality()
                e.name, e.type, e.name1 = HOLD + j.name, mujoco.mjtEq.mjEQ_JOINT, j.name
                e.active = False

    return load_mjcf(path, edit=add_holds).model


class JointHold:
    """Hold one joint (the drive, or another) at a value and let MuJoCo settle (``validate.settle``)."""

    def __init__(self, model: mujoco.MjModel) -> None:
        drv = resolve_drive(model, "drive")
        if drv is None:
            raise KeyError("model has no joint equality named 'drive'")
        self.st = _Settler(model, drv, SettleOptions(tol=SETTLE_TOL, max_steps=MAX_STEPS, predictor=False,
                                                     quasi_static=None))
        self.m, self.d = model, self.st.d
        self.jid, self.eid = drv.joint_id, drv.eq_id
        self.holds = {}  # joint id -> equality id
        for e in range(model.neq):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_EQUALITY, e) or ""
            if name.startswith(HOLD):
                self.holds[int(model.eq_obj1id[e])] = e
        self.holds[self.jid] = self.eid
        self.active = self.jid
        self.qadr = drv.qpos_adr
        self.target = self.value

    @property
    def value(self) -> float:
        return float(self.d.qpos[self.qadr])

    def joint_value(self, j: int) -> float:
        return float(self.d.qpos[self.m.jnt_qposadr[j]])

    def equality_violation(self) -> float:
        """Largest |efc_pos| over equality rows except the holding one (length unit / rad)."""
        return self.st.loop_violation()

    def settle(self) -> bool:
        """Settle on at the held value (a state that did not settle yet): settled?"""
        _, ok = self.st.settle(self.target)
        mujoco.mj_fwdPosition(self.m, self.d)
        return ok

    def hold(self, j: int, value: float, violation: bool = True) -> tuple[bool, float]:
        """Hold joint ``j`` at ``value`` (absolute qpos); returns (settled, loop violation; 0.0
        unless ``violation``: skipping it saves time when only positions are wanted)."""
        self.st.hold_with(self.holds[j], float(self.m.qpos0[self.m.jnt_qposadr[j]]))
        self.active, self.target = j, value
        return self.settle(), (self.equality_violation() if violation else 0.0)

    def go(self, value: float, violation: bool = True) -> tuple[bool, float]:
        """Drive the input to ``value``."""
        return self.hold(self.jid, value, violation)

    def restore(self, qpos: np.ndarray) -> None:
        self.d.qpos[:] = qpos
        self.d.qvel[:] = 0
        mujoco.mj_forward(self.m, self.d)


def _golden(f, a: float, c: float, tol: float) -> float:
    """Minimiser of a unimodal ``f`` on [a, c]."""
    g = (math.sqrt(5) - 1) / 2
    x1, x2 = c - g * (c - a), a + g * (c - a)
    f1, f2 = f(x1), f(x2)
    while abs(c - a) > tol:
        if f1 < f2:
            c, x2, f2 = x2, x1, f1
            x1 = c - g * (c - a)
            f1 = f(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + g * (c - a)
            f2 = f(x2)
    return 0.5 * (a + c)
