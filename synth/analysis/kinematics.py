"""Kinematic analysis: solve Φ(q; b, drive) = 0 for a frozen design, and sweeps with continuation.

The analysis model keeps the geometric constraints of the synthesis model, turns prescribed
entities into unknowns, freezes every design variable and adds one driver equation. Sweeps use
a tangent predictor and a Newton corrector; a corrector that lands far from the prediction has
jumped branch and the step is halved instead of accepted.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..core.drive import Drive, configuration_model  # Drive: re-exported, the analysis' drive
from ..core.model import Model
from ..solvers.common import lu_solve
from ..solvers.newton import newton, norm_inf

DRIVE = "__drive__"  # the design variable of the drive value
#: the synthesis' acceptance (every hard row within 1e-8 x size^k, synth.solvers.front): redundant rows of a
#: design that disagree by less than this are a least-squares assembly, not a failure to assemble
ASSEMBLY_SLACK = 1e-8
#: sweeps of at least this many values solve anchors sequentially and correct every value
#: between them at once (:meth:`Analysis._sweep_batched`); shorter ones stay sequential
BATCH_MIN = 16
#: anchors every BATCH_STRIDE values in a long sweep; a shorter one keeps about BATCH_ANCHORS
#: anchors, at least BATCH_STRIDE_MIN values apart (a 41-value sweep: 5 anchors, 8 apart)
BATCH_STRIDE = 50
BATCH_ANCHORS = 6
BATCH_STRIDE_MIN = 8
#: chord corrections of a batched sweep use its anchors' inverse Jacobians only when every one is
#: this well conditioned (near a limit position the batched Newton corrector takes over)
CHORD_MAX_COND = 1e8


@dataclass
class SweepResult:
    """A continuous sweep. ``q[k]`` is valid where ``ok[k]``; it stops at the first failure.
    ``coordinates`` (one ``{entity: coordinates}`` per valid point) is built when first read:
    a sweep used for its ``q`` alone (the motion strategy, the benchmarks) never pays for it."""

    values: np.ndarray
    q: np.ndarray
    ok: np.ndarray
    residual: np.ndarray
    message: str
    #: which sweep ran: "numpy" or "compiled" (synth.solvers._sweep_kernels)
    kernel: str = field(default="numpy", compare=False)
    _coordinates: list[dict[str, list[float]]] | Callable[[], list[dict[str, list[float]]]] = \
        field(default_factory=list, repr=False)

    @property
    def coordinates(self) -> list[dict[str, list[float]]]:
        if callable(self._coordinates):
            self._coordinates = self._coordinates()
        return self._coordinates

    @property
    def complete(self) -> bool:
        return bool(self.ok.all())


class Analysis:
    """Kinematic analysis of ``model`` at design ``design``, seeded from configuration ``pose``."""

    def __init__(self, model: Model, design: dict[str, float], pose: dict[str, list[float]],
                 drive: Drive, tol: float = 1e-12) -> None:
        #: residual tolerance relative to (mechanism scale)²; relax it only to look at designs whose
        #: redundant constraints disagree slightly (e.g. rounded printed values)
        self.tol = tol
        self.drive = drive
        #: the export bodies of the spec ([[body]] points), used to suggest a missing constraint
        self.meta_bodies = list(model.meta.get("body", []))
        m = configuration_model(model, design, pose, drive, DRIVE)
        self.model = m
        # one configuration's structure recurs with every design and drive: reuse its set-up
        from ..core.reuse import compile_model

        self.problem = compile_model(m)
        self._slot = self.problem.layout.design_index[DRIVE] - self.problem.nx
        self.q0 = self.problem.x0.copy()
        self.scale = max(float(np.abs(self.problem.z(self.q0)).max()), 1e-12)
        self._kern = None  # the compiled sweep's module while a sweep runs it (sweep's kernel)
        self.tol = self._least_squares_tol(tol)

    def _least_squares_tol(self, tol: float) -> float:
        """``tol``, or the floor a design with redundant rows sets itself. Redundant rows that
        disagree slightly (a design solved to the synthesis' acceptance, every hard row within
        ASSEMBLY_SLACK x size^k, or rounded, or jittered: natsynth.jitter) have no exact assembly,
        only a least-squares one, max |Φ| = ε, at every configuration; a 1e-12 tolerance then
        called a 1e-9-consistent four-bar "does not assemble" and flipped its verdict. Here ε is
        found at the pose the analysis starts from and the tolerance becomes 10 ε (the residual of
        a least-squares assembly varies along the motion); a design whose rows disagree by more
        than the synthesis would accept keeps ``tol`` and fails to assemble, as before."""
        p, q = self.problem, self.q0.copy()
        tol_abs = tol * self.scale**2
        r = p.residual(q)
        # within a tenth of the tolerance: exactly consistent (round-off), nothing to look for; no
        # redundant rows: an exact assembly or none. Between a tenth and 1: consistent here, but a
        # least-squares residual varies along the motion and may exceed the tolerance elsewhere
        if r.size <= p.nx or float(np.abs(r).max()) <= 0.1 * tol_abs:
            return tol
        # Gauss-Newton to the least-squares assembly (a stationary point): until the step is small
        res = newton(p.residual, q, lambda q, r: (_newton_step(p.jacobian_dense(q), r, 1e-12), None), r0=r,
                     max_iter=30, xtol=1e-12, xnorm=norm_inf, xref=self.scale)
        if res.stop != "small_step":
            return tol
        eps = res.measure
        if eps <= 0.1 * tol_abs or eps > ASSEMBLY_SLACK * self.scale**2:
            return tol
        return max(tol, 10 * eps / self.scale**2)

    # -- single configuration ----------------------------------------------------------------
    def set_drive(self, value: float) -> None:
        self.problem.consts[self._slot] = value

    def residual_norm(self, q: np.ndarray) -> float:
        r = self.problem.residual(q)
        return float(np.abs(r).max()) if r.size else 0.0

    def solve(self, value: float, q0: np.ndarray, tol: float | None = None,
              max_iter: int = 30) -> tuple[np.ndarray, bool]:
        """Newton-Raphson (least-squares steps) for drive ``value`` from ``q0``."""
        q, ok, _ = self._solve(value, q0, tol, max_iter)
        return q, ok

    def _solve(self, value: float, q0: np.ndarray, tol: float | None = None,
               max_iter: int = 30) -> tuple[np.ndarray, bool, float]:
        """:meth:`solve`, and max |Φ| at the returned q (a sweep records it: evaluating Φ again
        would cost a tenth of an anchor's solve)."""
        tol = self.tol if tol is None else tol
        self.set_drive(value)
        p = self.problem
        res = newton(p.residual, q0.copy(), lambda q, r: (_newton_step(p.jacobian_dense(q), r, 1e-12), None),
                     tol=tol * self.scale**2, max_iter=max_iter)
        if res.stop == "diverged":
            return q0, False, math.inf
        return res.x, res.solved, res.measure

    def tangent(self, q: np.ndarray, value: float) -> np.ndarray:
        """dq/d(drive) from J_q dq = −∂Φ/∂drive."""
        h = 1e-7 * max(1.0, abs(value))
        self.set_drive(value + h)
        rp = self.problem.residual(q)
        self.set_drive(value - h)
        rm = self.problem.residual(q)
        self.set_drive(value)
        return _newton_step(self.problem.jacobian_dense(q), (rp - rm) / (2 * h), 1e-10)

    # -- sweeps --------------------------------------------------------------------------------
    def sweep(self, values: np.ndarray, q_start: np.ndarray | None = None,
              value_start: float | None = None, jump_ratio: float = 0.3,
              min_step: float = 1e-9, kernel: str | None = None) -> SweepResult:
        """Follow the configuration continuously through ``values`` from ``q_start``.

        A step is refused (and halved) when the Newton corrector moves further than
        ``jump_ratio`` × the predicted step from the tangent prediction: that is a branch jump.
        ``kernel``: numpy or compiled (synth.solvers.compiled.selected: default NATSYNTH_KERNEL,
        else numpy); the compiled sweep (synth.solvers._sweep_kernels) runs the same steps, and
        the result says which ran (``SweepResult.kernel``).
        """
        from ..solvers.batched_newton import sweep_kernel

        self._kern = sweep_kernel(self.problem, kernel)
        try:
            out = self._sweep(np.ascontiguousarray(values, float), q_start, value_start, jump_ratio, min_step)
        finally:   # the module is no state of the analysis (which stays picklable)
            kern, self._kern = self._kern, None
        out.kernel = "numpy" if kern is None else "compiled"
        return out

    def _sweep(self, values: np.ndarray, q_start: np.ndarray | None, value_start: float | None,
               jump_ratio: float, min_step: float) -> SweepResult:
        q = self.q0.copy() if q_start is None else np.asarray(q_start, float).copy()
        v = self.drive.value(self.problem.coordinates(q)["0"]) if value_start is None \
            else value_start
        if self._kern is not None:
            self.set_drive(v)
            q, ok0, _ = self._kern.solve(q, self.problem.z(q), self._arrays(), self.problem.nx,
                                         self.tol * self.scale**2, 30)
        else:
            q, ok0 = self.solve(v, q)
        if ok0 and values.size >= BATCH_MIN:
            out = self._sweep_batched(values, q, v, jump_ratio, min_step)
            if out is not None:
                return out
        return self._follow(values, q, v, ok0, jump_ratio, min_step)

    def _follow(self, values: np.ndarray, q: np.ndarray, v: float, ok0: bool, jump_ratio: float,
                min_step: float, coordinates: bool = True) -> SweepResult:
        """The sequential continuation of :meth:`sweep` from the solved start (v, q)."""
        K = len(values)
        qs = np.full((K, self.problem.nx), np.nan)
        ok = np.zeros(K, bool)
        res = np.full(K, np.nan)
        message = "complete"
        if not ok0:
            return SweepResult(values, qs, ok, res, f"start configuration does not assemble at "
                               f"drive {v:.6g}")
        if self._kern is not None:
            qs, ok, res, stopped, v = self._kern.follow(
                values, q, float(v), self.problem.consts.copy(), self._arrays(), self._slot,
                self.tol * self.scale**2, self.scale, float(jump_ratio), float(min_step))
            message = _stopped(v) if stopped else message
        else:
            message, v = self._follow_numpy(values, q, v, jump_ratio, min_step, qs, ok, res)
        self.set_drive(v)
        coords = self._coordinates_of(qs[ok]) if coordinates else []
        return SweepResult(values, qs, ok, res, message, _coordinates=coords)

    def _follow_numpy(self, values: np.ndarray, q: np.ndarray, v: float, jump_ratio: float,
                      min_step: float, qs: np.ndarray, ok: np.ndarray, res: np.ndarray) -> tuple[str, float]:
        """:meth:`_follow`'s continuation in numpy, filling ``qs``, ``ok``, ``res``; returns
        the message and the drive where the continuation ended."""
        message = "complete"
        prev: tuple[float, np.ndarray] | None = None  # last accepted (drive, q), for a secant
        r_q = self.residual_norm(q)                     # max |Φ| at q, kept with q below
        for k, target in enumerate(values):
            step = target - v
            while abs(target - v) > 0:
                dv = math.copysign(min(abs(step), abs(target - v)), target - v)
                # the secant through the last two configurations predicts as well as the tangent
                # on a smooth stretch and costs nothing; after a refused step use the tangent
                if prev is not None and (v - prev[0]) * dv > 0:
                    t = (q - prev[1]) / (v - prev[0])
                else:
                    t = self.tangent(q, v)
                q_pred = q + t * dv
                q_new, conv, r_new = self._solve(v + dv, q_pred)
                moved = np.linalg.norm(q_pred - q)
                if conv and np.linalg.norm(q_new - q_pred) <= jump_ratio * moved + 1e-9 * self.scale:
                    prev = (v, q)
                    q, v, r_q = q_new, v + dv, r_new
                    step = dv * 2.0
                else:
                    prev = None
                    step = dv / 2.0
                    if abs(step) < min_step * max(1.0, abs(v)):
                        message = _stopped(v)
                        break
            else:
                qs[k], ok[k], res[k] = q, True, r_q
                continue
            break
        return message, v

    def _sweep_batched(self, values: np.ndarray, q0: np.ndarray, v0: float, jump_ratio: float,
                       min_step: float) -> SweepResult | None:
        """The sweep as a sequential continuation through every :data:`BATCH_STRIDE`-th value
        (and the last), the anchors; then every value is predicted by the cubic through the four
        anchors around it and corrected, all at once, by chord iterations with the inverse
        Jacobian of its nearest anchor (:func:`synth.solvers.batched_newton.chord_many`); a point
        the chord does not bring in goes to the batched Newton corrector (``newton_many``), and
        so does every point when an anchor's Jacobian is ill-conditioned (near a limit
        position). An analysis with redundant rows (more equations than unknowns, consistent on
        the motion: most of them) steps with its anchors' pseudo-inverses, and the points its
        chord leaves take least-squares Newton steps one by one; with an ill-conditioned anchor it
        is swept sequentially. Each corrected point must stay within
        ``jump_ratio`` × its anchors' distance of the prediction (the sequential branch-jump
        test); a monotone drive is required. None when any of this does not hold: the caller
        then runs the sequential sweep, which also says where and why a sweep stops. When the
        anchors stop short (a limit position), the values up to the last anchor reached are
        corrected at once and the rest is followed sequentially from there, which finds the stop."""
        p = self.problem
        K = values.size
        # redundant rows (m > nx, consistent on the motion) are fine for the chord, which then
        # steps with the anchors' pseudo-inverses; the batched Newton takes a whole sweep only when
        # m = nx (with redundant rows it steps point by point)
        square = p.m == p.nx
        d, first = values[1:] - values[:-1], values[0] - v0      # monotone from v0: one sign throughout
        if p.m < p.nx or not ((first >= 0 and (d >= 0).all()) or (first <= 0 and (d <= 0).all())) \
                or not p._block_unique():
            return None
        stride = min(BATCH_STRIDE, max(BATCH_STRIDE_MIN, K // BATCH_ANCHORS))
        idx = np.arange(stride - 1, K, stride)
        if not idx.size or idx[-1] != K - 1:
            idx = np.append(idx, K - 1)
        # the anchors give up on a limit position after a few halvings of their spacing (the
        # sequential tail below then finds the stop at min_step): the halving to min_step, with
        # a failed corrector at every level, is most of a sweep that meets a limit, done once
        spacing = float(np.max(np.abs(np.diff(np.concatenate([[v0], values[idx]])))))
        coarse_min = max(min_step, spacing / 8.0 / max(1.0, abs(float(values[0])), abs(float(values[-1]))))
        coarse = self._follow(values[idx], q0, v0, True, jump_ratio, coarse_min, coordinates=False)
        if coarse.complete:
            head = self._correct(values, q0, v0, idx, coarse.q, jump_ratio, square)
            if head is None:
                return None
            self.set_drive(float(values[-1]))
            qs, res = head
            return SweepResult(values, qs, np.ones(K, bool), res, "complete", _coordinates=self._coordinates_of(qs))
        # the anchors stopped (a limit position, a branch point): the values up to the last anchor
        # reached are corrected at once, and the sequential continuation from there finds the stop
        # and says where and why, as the sequential sweep of the whole would
        reached = int(coarse.ok.sum())               # the anchors reached: a prefix
        if reached == 0:
            return None
        last = int(idx[reached - 1])
        head = self._correct(values[:last + 1], q0, v0, idx[:reached], coarse.q[:reached], jump_ratio, square)
        if head is None:
            return None
        tail = self._follow(values[last + 1:], head[0][-1], float(values[last]), True, jump_ratio, min_step,
                            coordinates=False)
        qs = np.concatenate([head[0], tail.q])
        ok = np.concatenate([np.ones(last + 1, bool), tail.ok])
        res = np.concatenate([head[1], tail.residual])
        return SweepResult(values, qs, ok, res, tail.message, _coordinates=self._coordinates_of(qs[ok]))

    def _correct(self, values: np.ndarray, q0: np.ndarray, v0: float, idx: np.ndarray, anchor_q: np.ndarray,
                 jump_ratio: float, square: bool) -> tuple[np.ndarray, np.ndarray] | None:
        """Every one of ``values`` (monotone from ``v0``) corrected at once from the anchors
        ``values[idx]`` (solved: ``anchor_q``; ``idx[-1]`` is the last value) and the start
        ``(v0, q0)``: the cubic prediction, the chord (Newton where it does not converge and the
        analysis is square) and the branch-jump test of :meth:`_sweep_batched`. Returns
        ``(q, max |Φ|)`` per value, or None when any of it fails."""
        from ..solvers.batched_newton import chord_many, newton_many

        p = self.problem
        if self._kern is not None:
            qs, res, good = self._kern.correct(values, q0, float(v0), idx, np.ascontiguousarray(anchor_q),
                                               p.consts.copy(), self._arrays(), self._slot,
                                               self.tol * self.scale**2, self.scale, float(jump_ratio),
                                               CHORD_MAX_COND)
            return (qs, res) if good else None
        K = values.size
        av = np.concatenate([[v0], values[idx]])
        aq = np.concatenate([q0[None, :], anchor_q])
        seg = np.searchsorted(idx, np.arange(K))       # anchors seg (before) and seg + 1 (after)
        dq_seg = aq[seg + 1] - aq[seg]
        pred = _cubic_between(av, aq, values, seg)
        pred[idx] = anchor_q
        C = np.repeat(p.consts[None, :], K, axis=0)
        C[:, self._slot] = values
        tol_abs = self.tol * self.scale**2
        # every value is corrected, the anchors too: each is taken to round-off (the correctors'
        # extra steps), so all agree with a fine sequential sweep to round-off
        Ca = np.repeat(p.consts[None, :], av.size, axis=0)
        Ca[:, self._slot] = av
        Ja = p.jacobians_z(np.concatenate([aq, Ca], axis=1))
        with np.errstate(all="ignore"):
            cond = np.linalg.cond(Ja)
        if np.all(np.isfinite(cond)) and cond.max() < CHORD_MAX_COND:
            near = np.abs(values[:, None] - av[None, :]).argmin(axis=1)
            M = np.linalg.inv(Ja) if square else np.linalg.pinv(Ja)
            qs, conv, res = chord_many(p, pred, C, M, near, tol_abs)
            left = np.flatnonzero(~conv)
            # what the chord leaves (near a limit, where an anchor's Jacobian is far from the
            # point's): Newton from the prediction; with redundant rows its steps are least
            # squares point by point, which for a whole sweep costs what the sequential one does
            if left.size:
                qs[left], conv[left], res[left] = newton_many(p, pred[left], C[left], tol_abs)
        elif square:
            qs, conv, res = newton_many(p, pred, C, tol_abs)
        else:
            return None
        moved = np.linalg.norm(qs - pred, axis=1)
        if not conv.all() or np.any(moved > jump_ratio * np.linalg.norm(dq_seg, axis=1)
                                    + 1e-9 * self.scale):
            return None
        return qs, res

    def _coordinates_of(self, qs: np.ndarray) -> Callable[[], list[dict[str, list[float]]]]:
        """``coordinates(q)`` of every row of ``qs`` (one gather per entity, not per point), built
        when called; the constants are taken now, so a later change of the drive or the design
        does not reach them."""
        p = self.problem
        Z = p.z_rows(qs)
        index = p.layout.entity_index

        def build() -> list[dict[str, list[float]]]:
            cols = {name: Z[:, ix[0]].tolist() for name, ix in index.items()}
            return [{name: c[k] for name, c in cols.items()} for k in range(Z.shape[0])]
        return build

    def coordinates(self, q: np.ndarray) -> dict[str, list[float]]:
        return self.problem.coordinates(q)["0"]

    def _arrays(self) -> tuple:
        from ..solvers.compiled import arrays

        return arrays(self.problem.kernel)


def _stopped(v: float) -> str:
    return (f"stopped at drive {v:.9g}: no continuous configuration beyond (limit position or "
            f"branch point)")


def _cubic_between(av: np.ndarray, aq: np.ndarray, values: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """The configuration at each of ``values`` by the Lagrange cubic through the four anchors
    ``(av, aq)`` around its segment ``[seg, seg + 1]`` (one-sided at the ends; the line through
    the two when there are fewer than four anchors). Error O(h⁴) against the line's O(h²): the
    five-link's prediction is 1e-7 from the root instead of 6e-5."""
    A = av.size
    if A < 4:
        span = av[seg + 1] - av[seg]
        t = np.divide(values - av[seg], span, out=np.zeros(values.size), where=span != 0)
        return aq[seg] + t[:, None] * (aq[seg + 1] - aq[seg])
    s0 = np.clip(seg - 1, 0, A - 4)
    out = np.zeros((values.size, aq.shape[1]))
    for j in range(4):
        w = np.ones(values.size)
        for k in range(4):
            if k != j:
                w *= (values - av[s0 + k]) / (av[s0 + j] - av[s0 + k])
        out += w[:, None] * aq[s0 + j]
    return out


def _newton_step(J: np.ndarray, r: np.ndarray, rcond: float) -> np.ndarray:
    """−J⁺r: LU of J when it is square and regular (one getrf/getrs, ~5× cheaper than the SVD
    least squares), the rank-revealing least squares when rows are redundant (m > n) or J is
    singular or too ill-conditioned for LU to beat ``rcond`` (near a limit position)."""
    m, n = J.shape
    if m == n and n:
        dq = lu_solve(J, -r)            # NaN when J is singular: the least squares below
        # the step a truncated SVD would shorten: trust LU only when J is far from singular
        # (‖J‖₁‖J⁻¹r‖ / ‖r‖ bounds the condition number from below)
        if np.all(np.isfinite(dq)):
            rn = float(np.abs(r).max())
            if rn == 0.0 or float(np.abs(J).sum(0).max()) * float(np.abs(dq).max()) <= 1e-3 / rcond * rn:
                return dq
    return np.linalg.lstsq(J, -r, rcond=rcond)[0]


def _q_of(an: Analysis, coords: dict[str, list[float]]) -> np.ndarray:
    """The analysis unknowns of a configuration ``{entity: coordinates}``."""
    q = an.q0.copy()
    for n, table in an.problem.layout.entity_index.items():
        ix = table[0]
        m = ix < an.problem.nx
        if n in coords:
            q[ix[m]] = np.asarray(coords[n], float)[m]
    return q
