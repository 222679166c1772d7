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

from .model import load_mjcf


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


class Quasistatic:
    """Hold one joint (the drive, or another) at a value and let MuJoCo settle."""

    def __init__(self, model: mujoco.MjModel, drive_joint: str = "drive",
                 settle_tol: float = 1e-10, max_steps: int = 60) -> None:
        self.m = model
        self.d = mujoco.MjData(model)
        self.jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, drive_joint)
        self.eid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, "drive")
        if self.jid < 0 or self.eid < 0:
            raise KeyError(f"model has no joint/equality named {drive_joint!r}/'drive'")
        self.holds = {}  # joint id -> equality id
        for e in range(model.neq):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_EQUALITY, e) or ""
            if name.startswith(HOLD):
                self.holds[int(model.eq_obj1id[e])] = e
        self.holds[self.jid] = self.eid
        self.active = self.jid
        self.qadr = model.jnt_qposadr[self.jid]
        self.tol = settle_tol
        self.max_steps = max_steps
        mujoco.mj_forward(model, self.d)

    @property
    def value(self) -> float:
        return float(self.d.qpos[self.qadr])

    def joint_value(self, j: int) -> float:
        return float(self.d.qpos[self.m.jnt_qposadr[j]])

    def equality_violation(self) -> float:
        """Largest |efc_pos| over equality rows except the holding one (length unit / rad)."""
        d = self.d
        n = d.nefc
        if n == 0:
            return 0.0
        sel = (d.efc_type[:n] == mujoco.mjtConstraint.mjCNSTR_EQUALITY) \
            & (d.efc_id[:n] != self.holds[self.active])
        return float(np.abs(d.efc_pos[:n][sel]).max()) if sel.any() else 0.0

    def settle(self) -> bool:
        d, m = self.d, self.m
        for _ in range(self.max_steps):
            mujoco.mj_step(m, d)
            if np.abs(d.qvel).max() < self.tol:
                break
        mujoco.mj_forward(m, d)
        return bool(np.abs(d.qvel).max() < 1e3 * self.tol)

    def hold(self, j: int, value: float, violation: bool = True) -> tuple[bool, float]:
        """Hold joint ``j`` at ``value`` (absolute qpos); returns (held within 1e-9, loop violation;
        0.0 unless ``violation``: skipping it saves time when only positions are wanted)."""
        for jj, e in self.holds.items():
            self.d.eq_active[e] = 1 if jj == j else 0
        self.active = j
        adr = self.m.jnt_qposadr[j]
        self.m.eq_data[self.holds[j], 0] = value - self.m.qpos0[adr]
        self.settle()
        return (abs(self.d.qpos[adr] - value) < 1e-9 * max(1.0, abs(value)),
                self.equality_violation() if violation else 0.0)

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
