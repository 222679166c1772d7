"""Walking the drive from one settled state to the next station without leaving the branch.

A quasi-static settle converges to whichever closure of the loops is nearest its seed. A long drive
step, or a predictor extrapolating a steep history next to a limit position, can seed it nearer the
other assembly: MuJoCo then settles there, every residual is tiny and the sweep looks fine. So the
walk never trusts a step it has not checked:

* it advances from the last settled state by at most ``max_step`` of drive (sub-stepping between
  requested stations; only the requested stations are reported);
* the predictor only uses states at least 1/MAX_EXTRAPOLATION of the step apart, and none after
  a refused step (a plain previous-state seed is the safe one next to a fold);
* after each settle the step is checked: first against the last step's qpos slope (cheap, and
  enough away from folds); what that cannot confirm, against the kinematic tangent of both ends
  (from MuJoCo's own constraint Jacobian, ``efc_J``): the measured sites must have moved as the
  mean of the two tangents says, and the tangents must point the same way. A change of assembly
  mode fails both;
* a refused or unsettled step is halved and retried from the last good state; refused at
  ``min_step`` it is a limit position of the input (there the two modes meet and the branch cannot
  be followed further by the drive): the walk stops and reports where.

Nothing here knows how the mechanism was designed; it reads only MuJoCo's state.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .settle import MAX_EXTRAPOLATION, _Settler

#: a step is consistent when the sites moved within this fraction of ``|tangent| * |step|`` of the
#: trapezoid of the two ends' tangents: 0.37 at worst for a step that shrinks the distance to a fold
#: 100-fold (sqrt-shaped), about 0.1 for a halving; far from folds the error is O(step²)
TANGENT_SLACK = 0.25

#: the walk's finest step, as a fraction of ``max_step``: the resolution of a located limit position
MIN_STEP_REL = 1e-4

#: a step is on the branch without a Jacobian when its qpos change is within this fraction of the
#: last step's slope times the step (the secant's error is O(step²): ~7% for 2° crank steps at a
#: curvature of 2/rad); a jump between assemblies misses by the distance between them. Anything
#: else gets the tangent check
FAST_SLACK = 0.1

#: good states the predictor may choose from (the latest ones spaced enough for the step)
HISTORY = 8


def loop_jacobian(m: mujoco.MjModel, d: mujoco.MjData, rows: np.ndarray) -> np.ndarray:
    """Rows ``rows`` of MuJoCo's constraint Jacobian ``efc_J`` (dense or sparse), after a forward pass."""
    nv = m.nv
    if not rows.size:
        return np.zeros((0, nv))
    if not mujoco.mj_isSparse(m):
        return np.asarray(d.efc_J[: d.nefc * nv]).reshape(d.nefc, nv)[rows]
    out = np.zeros((rows.size, nv))
    for k, r in enumerate(rows.tolist()):
        a, n = int(d.efc_J_rowadr[r]), int(d.efc_J_rownnz[r])
        out[k, d.efc_J_colind[a:a + n]] = d.efc_J[a:a + n]
    return out


class Walker:
    """Continuation of one sweep: the last good state and the checked steps beyond it.

    Parameters
    ----------
    st : _Settler
        The settling engine (its ``d`` holds the state).
    sid : (S,) int array
        Sites whose motion is checked (the measured ones).
    max_step, min_step : float
        Largest and smallest drive step (rad or length).
    predictor : bool
        Seed steps by extrapolating the history (``settle.predict``).
    scale : float
        The mechanism size (length): the floor of the step check is a 1e-7 part of it.
    checked : bool
        False walks straight to each station with no check (a reference pose that did not settle
        gives no good state to fall back to).
    """

    def __init__(self, st: _Settler, sid: np.ndarray, max_step: float, min_step: float, predictor: bool,
                 scale: float, checked: bool = True) -> None:
        self.st, self.sid = st, np.asarray(sid, int)
        self.max_step, self.min_step = float(max_step), float(min_step)
        self.predictor, self.checked = predictor, checked
        self.floor = 1e-7 * scale + 1e3 * st.opt.tol
        self.floor_q = 1e3 * st.opt.tol                  # the same in qpos units (rad, length)
        m = st.m
        self.passive = np.array([i for i in range(m.nv) if i != st.drv.dof_adr], int)
        self._jac = np.zeros((self.sid.size, 3, m.nv))     # one site Jacobian per checked site
        self._v = np.zeros(m.nv)
        self._dq = np.zeros(m.nv)
        self.u = math.nan
        self.q = np.zeros(m.nq)
        self.x = np.zeros(0)
        self.t: np.ndarray | None = None             # site tangent of the good state, computed when needed
        self.slope: np.ndarray | None = None         # qpos change per unit drive over the last good step
        self.prev: tuple[float, np.ndarray] | None = None   # the good state before (drive, qpos)
        self.hist: list[tuple[float, np.ndarray]] = []

    # ---- state -----------------------------------------------------------------------------------
    def reset(self, u: float, q: np.ndarray, hist: list[tuple[float, np.ndarray]]) -> None:
        """Start a chain from the settled state ``q`` at drive ``u`` (``hist``: earlier settled states)."""
        st = self.st
        st.qpos[:] = q
        st.qvel[:] = 0.0
        # the solver's warm start is state too: a chain must not depend on what ran before it
        st.d.qacc_warmstart[:] = 0.0
        st.last_n = 1
        mujoco.mj_fwdPosition(st.m, st.d)
        self.u, self.q = float(u), q.copy()
        self.x, self.t = self._sites(), self._tangent()
        self.slope, self.prev = None, None
        self.hist = [(h, qh.copy()) for h, qh in hist][-HISTORY:]

    def _restore(self) -> None:
        st = self.st
        st.qpos[:] = self.q
        st.qvel[:] = 0.0
        mujoco.mj_fwdPosition(st.m, st.d)

    def _sites(self) -> np.ndarray:
        return np.array(self.st.d.site_xpos[self.sid]).ravel()

    def _tangent(self) -> np.ndarray:
        """Site velocities per unit drive along the loops' solution curve (``efc_J`` null space)."""
        st, m, d = self.st, self.st.m, self.st.d
        J = loop_jacobian(m, d, st.loop_rows)
        if not np.isfinite(J).all():
            return np.full(3 * self.sid.size, np.nan)      # a nan state has no tangent (never consistent)
        v = self._v
        v[:] = 0.0
        v[st.drv.dof_adr] = 1.0
        if J.size and self.passive.size:
            # least squares through the normal equations (a tenth of lstsq's cost per step); the
            # 1e-14 ridge only settles idle freedoms (a rod spinning about its axis) at zero: next
            # to a fold the smallest eigenvalue is still ~1e-5 of the largest
            Jp = J[:, self.passive]
            A = Jp.T @ Jp
            A.flat[:: A.shape[0] + 1] += 1e-14 * (float(A.trace()) + 1e-300)
            v[self.passive] = np.linalg.solve(A, -(Jp.T @ J[:, st.drv.dof_adr]))
        jac = self._jac
        for k, s in enumerate(self.sid.tolist()):
            mujoco.mj_jacSite(m, d, jac[k], None, s)
        return (jac @ v).ravel()

    def consistent(self, du: float, x: np.ndarray, t: np.ndarray) -> bool:
        """Did the sites move from the last good state as its branch does over ``du``?"""
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(t))):
            return False
        ta, tb = self.t, t
        reach = math.sqrt(max(float(ta @ ta), float(tb @ tb))) * abs(du)
        e = x - self.x - 0.5 * (ta + tb) * du
        miss = math.sqrt(float(e @ e))
        turned = float(ta @ tb) < 0.0 and reach > self.floor
        return not turned and miss <= TANGENT_SLACK * reach + self.floor

    def _tangent_at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sites and site tangent of another settled state ``q``; the current state is put back."""
        st = self.st
        keep = st.qpos.copy()
        st.qpos[:] = q
        mujoco.mj_fwdPosition(st.m, st.d)
        x, t = self._sites(), self._tangent()
        st.qpos[:] = keep
        mujoco.mj_fwdPosition(st.m, st.d)
        return x, t

    def _change(self, q: np.ndarray) -> np.ndarray:
        """``q - self.q`` in the tangent space (a ball joint's quaternion change as a rotation vector)."""
        if self.st.linear_q:
            return q - self.q
        mujoco.mj_differentiatePos(self.st.m, self._dq, 1.0, self.q, q)
        return self._dq.copy()

    def fold(self, direction: float) -> float:
        """Where the branch ends, past the last good state in ``direction``.

        MuJoCo's soft loop closure stops settling some 1e-3° short of a fold, so the last good state
        is not the limit itself. Next to a fold the sites' speed per unit drive grows as
        ``|t| ∝ (u_L - u)^(-1/2)``; the last two good states give ``u_L`` from their tangents
        (15.35887° for a closed-form 15.35889°, where the last settled state was 15.3613°). Anything
        but a limit ahead of the walk and within one full step is no fold: the last good state it is."""
        u2 = self.u
        if self.prev is None:
            return u2
        u1 = self.prev[0]
        if self.t is None:
            self.x, self.t = self._tangent_at(self.q)
        s1, s2 = float(np.linalg.norm(self._tangent_at(self.prev[1])[1])), float(np.linalg.norm(self.t))
        if not (math.isfinite(s1) and math.isfinite(s2) and s2 > s1 > 0):
            return u2
        est = (u2 * s2 * s2 - u1 * s1 * s1) / (s2 * s2 - s1 * s1)
        ahead = (est - u2) * direction
        return est if 0.0 <= ahead <= self.max_step else u2

    # ---- the walk --------------------------------------------------------------------------------
    def _predict(self, w: float) -> None:
        """Seed the step to ``w`` from the latest good states spaced at least 1/MAX_EXTRAPOLATION of
        the step apart: two stations 0.0046° apart are one state to the predictor, never a slope."""
        h = self.hist
        if len(h) < 2:
            return
        u2, q2 = h[-1]
        need = abs(w - u2) / MAX_EXTRAPOLATION
        i1 = next((i for i in range(len(h) - 2, -1, -1) if abs(u2 - h[i][0]) >= need), None)
        if i1 is None:
            return
        u1, q1 = h[i1]
        i0 = next((i for i in range(i1 - 1, -1, -1) if abs(u1 - h[i][0]) >= need), None)
        if i0 is None:
            self.st.predict(None, q1, q2, (math.nan, u1, u2, w))
        else:
            self.st.predict(h[i0][1], q1, q2, (h[i0][0], u1, u2, w))

    def _accept(self, w: float, t: np.ndarray | None, change: np.ndarray | None) -> None:
        q = self.st.qpos.copy()
        h = self.hist
        if h and abs(w - h[-1][0]) <= 1e-12 * self.max_step:
            h[-1] = (w, q)                          # the same station again (round-off apart)
        else:
            if len(h) >= 2 and (w - h[-1][0]) * (h[-1][0] - h[-2][0]) <= 0:
                del h[:-1]                          # the sweep turned back
            h.append((w, q))
            del h[:-HISTORY]
        du = w - self.u
        self.slope = None if change is None or du == 0 else change / du
        self.prev = (self.u, self.q)
        # the sites are read with the tangent, when a full check needs them (self.t None: neither)
        self.u, self.q, self.t = w, q, t
        if t is not None:
            self.x = self._sites()

    def _step_ok(self, w: float) -> tuple[bool, np.ndarray | None, np.ndarray]:
        """Is the settled state at ``w`` on the branch of the good one? (ok, its site tangent if
        computed, the qpos change). First against the last step's slope (no Jacobian: the common
        case costs a few vector operations); what that cannot confirm, against both tangents."""
        du = w - self.u
        change = self._change(self.st.qpos)
        if self.slope is not None:
            miss = change - self.slope * du
            reach = self.slope * du
            if math.sqrt(float(miss @ miss)) <= FAST_SLACK * math.sqrt(float(reach @ reach)) + self.floor_q:
                return True, None, change
        if self.t is None:
            self.x, self.t = self._tangent_at(self.q)
        t = self._tangent()
        return self.consistent(du, self._sites(), t), t, change

    def advance(self, v: float) -> tuple[int, bool, float | None]:
        """Walk to drive value ``v``: (mj_step calls, settled there, limit position or None).

        With a limit position the state is the last good one, within ``min_step`` of the limit."""
        st = self.st
        if not self.checked:
            if self.predictor and self.hist:
                self._predict(v)
            k, ok = st.settle(v)
            mujoco.mj_fwdPosition(st.m, st.d)
            if ok:
                self._accept(v, None, None)
            else:
                self.hist = []
            return k, ok, None
        steps, h, fails = 0, self.max_step, 0
        while self.u != v:
            gap = v - self.u
            h = min(h, abs(gap))
            w = v if abs(gap) <= h * (1 + 1e-12) else self.u + math.copysign(h, gap)
            if self.predictor and fails == 0:
                self._predict(w)
            k, ok = st.settle(w)
            steps += k
            mujoco.mj_fwdPosition(st.m, st.d)
            t = change = None
            if ok:
                ok, t, change = self._step_ok(w)
            if ok:
                self._accept(w, t, change)
                h = min(2 * h, self.max_step) if fails == 0 else h
                fails = 0
                continue
            self._restore()
            st.last_n = 1
            if h <= self.min_step:
                return steps, False, self.fold(gap)
            fails += 1
            h *= 0.5
        return steps, True, None


__all__ = ["FAST_SLACK", "MIN_STEP_REL", "TANGENT_SLACK", "Walker", "loop_jacobian"]
