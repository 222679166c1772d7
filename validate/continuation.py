"""Walking the drive from one settled state to the next station without leaving the branch.

A quasi-static settle converges to whichever closure of the loops is nearest its seed. A long drive
step, or a predictor extrapolating a steep history next to a limit position, can seed it nearer the
other assembly: MuJoCo then settles there, every residual is tiny and the sweep looks fine. So the
walk never trusts a step it has not checked:

* it advances from the last settled state by at most ``max_step`` of drive (sub-stepping between
  requested stations; only the requested stations are reported);
* the predictor only uses states at least ``max_step / MAX_EXTRAPOLATION`` apart, and none after
  a refused step (a plain previous-state seed is the safe one next to a fold);
* after each settle the step is checked against the kinematic tangent of both ends (from MuJoCo's
  own constraint Jacobian, ``efc_J``): the measured sites must have moved as the mean of the two
  tangents says, and the tangents must point the same way. A change of assembly mode fails both;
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
        self.min_gap = self.max_step / MAX_EXTRAPOLATION
        self.predictor, self.checked = predictor, checked
        self.floor = 1e-7 * scale + 1e3 * st.opt.tol
        m = st.m
        self.passive = np.array([i for i in range(m.nv) if i != st.drv.dof_adr], int)
        self._jac = np.zeros((3, m.nv))
        self.u = math.nan
        self.q = np.zeros(m.nq)
        self.x = self.t = np.zeros(0)
        self.hist: list[tuple[float, np.ndarray]] = []
        self.steps_taken = 0
        self.prev = (math.nan, math.nan)            # drive value and |tangent| of the good state before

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
        self.prev = (math.nan, math.nan)
        self.hist = [(h, qh.copy()) for h, qh in hist]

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
        v = np.zeros(m.nv)
        v[st.drv.dof_adr] = 1.0
        J = loop_jacobian(m, d, st.loop_rows)
        if not np.all(np.isfinite(J)):
            return np.full(3 * self.sid.size, np.nan)      # a nan state has no tangent (never consistent)
        if J.size and self.passive.size:
            w, *_ = np.linalg.lstsq(J[:, self.passive], -J[:, st.drv.dof_adr], rcond=None)
            v[self.passive] = w
        out = np.empty((self.sid.size, 3))
        for k, s in enumerate(self.sid.tolist()):
            mujoco.mj_jacSite(m, d, self._jac, None, s)
            out[k] = self._jac @ v
        return out.ravel()

    def consistent(self, du: float, x: np.ndarray, t: np.ndarray) -> bool:
        """Did the sites move from the last good state as its branch does over ``du``?"""
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(t))):
            return False
        ta, tb = self.t, t
        reach = max(float(np.linalg.norm(ta)), float(np.linalg.norm(tb))) * abs(du)
        miss = float(np.linalg.norm(x - self.x - 0.5 * (ta + tb) * du))
        turned = float(ta @ tb) < 0.0 and reach > self.floor
        return not turned and miss <= TANGENT_SLACK * reach + self.floor

    def fold(self, direction: float) -> float:
        """Where the branch ends, past the last good state in ``direction``.

        MuJoCo's soft loop closure stops settling some 1e-3° short of a fold, so the last good state
        is not the limit itself. Next to a fold the sites' speed per unit drive grows as
        ``|t| ∝ (u_L - u)^(-1/2)``; the last two good states give ``u_L`` from their tangents
        (15.35887° for a closed-form 15.35889°, where the last settled state was 15.3613°). Anything
        but a limit ahead of the walk and within one full step is no fold: the last good state it is."""
        (u1, s1), u2, s2 = self.prev, self.u, float(np.linalg.norm(self.t))
        if not (math.isfinite(u1) and math.isfinite(s1) and s2 > s1 > 0):
            return u2
        est = (u2 * s2 * s2 - u1 * s1 * s1) / (s2 * s2 - s1 * s1)
        ahead = (est - u2) * direction
        return est if 0.0 <= ahead <= self.max_step else u2

    # ---- the walk --------------------------------------------------------------------------------
    def _predict(self, w: float) -> None:
        h = self.hist
        if len(h) >= 3:
            self.st.predict(h[-3][1], h[-2][1], h[-1][1], (h[-3][0], h[-2][0], h[-1][0], w))
        elif len(h) == 2:
            self.st.predict(None, h[-2][1], h[-1][1], (math.nan, h[-2][0], h[-1][0], w))

    def _accept(self, w: float, x: np.ndarray, t: np.ndarray) -> None:
        q = self.st.qpos.copy()
        h = self.hist
        if h and abs(w - h[-1][0]) < self.min_gap:
            # too close to the last kept state to extrapolate from: it replaces that state
            h[-1] = (w, q)
        else:
            if len(h) >= 2 and (w - h[-1][0]) * (h[-1][0] - h[-2][0]) <= 0:
                del h[:-1]                      # the sweep turned back
            h.append((w, q))
            del h[:-3]
        self.prev = (self.u, float(np.linalg.norm(self.t)))
        self.u, self.q, self.x, self.t = w, q, x, t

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
                self._accept(v, self._sites(), self.t)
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
            x = t = None
            if ok:
                x, t = self._sites(), self._tangent()
                ok = self.consistent(w - self.u, x, t)
            self.steps_taken += 1
            if ok:
                self._accept(w, x, t)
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


__all__ = ["MIN_STEP_REL", "TANGENT_SLACK", "Walker", "loop_jacobian"]
