"""The reduced-space method on the motion: poses by kinematic analysis, least squares over the
design variables only (``[analysis] poses = "analysis"``).

For every design b the precision poses q(b) solve the geometric equations plus one driver row per
precision point (Newton, all precision points at once), so the geometric equations hold exactly and
the poses follow the design continuously on their branch; Gauss-Newton then minimises the
functional rows F(q(b), b) with the implicit derivative G = F_b − F_q A_q⁻¹ A_b.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, replace
from typing import Any

import numpy as np

from ..core.blockarrow import row_points
from ..core.constraints import KINDS
from ..core.errors import SpecError
from ..core.model import Model
from ..core.problem import Problem
from ..core.reuse import compile_model, problem_of
from .common import Trace
from .newton import Stop, newton, norm_inf, sum_squares
from .outcome import assess
from .result import STOP_OF_STATUS, RankReport, SynthesisResult

#: the residual rows' Jacobian is assembled dense up to this many entries (the five-link with
#: three precision points has 3,850 and gains 1 ms per linearisation; with 21, 93,000, and dense
#: costs 4× the sparse product)
DENSE_F = 20_000

#: the label of the driver rows :func:`_drive_rows` adds
DRIVE_LABEL = "__drive__"


def _drive_rows(model: Model, travel: dict[str, float]) -> Model:
    """The model with one driver row per precision point (wheel-centre height = its travel)."""
    # a shallow copy with its own constraint list: only the driver row is added, nothing else of
    # the model changes (a deep copy cost more than the rest of the set-up)
    m = copy.copy(model)
    m.constraints = list(model.constraints)
    drive = m.meta["drive"]
    m.add("coordinate", label=DRIVE_LABEL, point=drive["point"], axis=drive.get("axis", "z"),
          value={p: float(travel[p]) for p in m.precision_points})
    return m


class MotionProblem:
    """Synthesis with the precision poses eliminated by kinematic analysis (``poses = "analysis"``).

    The unknowns are the free design variables b only. For every b the poses q(b) solve the
    geometric equations plus one driver row per precision point (Newton, all precision points at
    once, from the previous poses: the poses follow the design continuously and stay on their
    branch). The residual is the functional rows F(q(b), b) — targets, guards, minimum change —
    and its Jacobian G = F_b − F_q A_q⁻¹ A_b (implicit function theorem, one sparse LU of the
    block-diagonal A_q). ``triple`` rows are redundant for exact poses and only reported.
    """

    def __init__(self, model: Model, travel: dict[str, float]) -> None:
        self.model = model
        self.problem = compile_model(_drive_rows(model, travel))
        p = self.problem
        self.nq = p.layout.n_q
        a_inst, f_inst = [], []
        for inst in p.instances:
            functional = not inst.kind.per_configuration or inst.kind.invariant_along_motion
            (f_inst if functional else a_inst).append(inst)
        # two problems on the same layout: the pose equations (Newton) and the residual rows
        self.pa = problem_of(p.layout, a_inst, [])
        self.pf = problem_of(p.layout, f_inst, [])
        if self.pa.m != self.nq:
            raise SpecError("analysis.poses", f"poses = 'analysis' needs as many geometric equations "
                            f"as pose unknowns (one driver row added per precision point): "
                            f"{self.pa.m} equations, {self.nq} unknowns")
        self._last_F: tuple[bytes, np.ndarray] | None = None
        self._last_lin: tuple[bytes, tuple] | None = None
        self.blocks = _PoseBlocks.of(self.pa, len(p.model.precision_points), self.nq)
        self.lower = p.lower[self.nq:]
        self.upper = p.upper[self.nq:]
        self.scale = max(float(np.abs(p.z(p.x0)).max()), 1.0)

    def original(self) -> Problem:
        """The model's own problem (all its rows, no driver rows) on the same binding: what
        ``Problem.from_model(model)`` gives, with the driver rows' constants left unused at the end of z."""
        layout = copy.copy(self.problem.layout)
        layout.model = self.model
        return problem_of(layout, [inst for inst in self.problem.instances if inst.label != DRIVE_LABEL],
                          self.problem.checks)

    def with_anchor_weights(self, factor: float) -> MotionProblem:
        """The same problem with every soft row's weight × ``factor`` (the polish stage: the
        ``anchor`` rows, minimum change).

        Only the residual rows change: the pose equations, the layout and the compiled model are
        shared, so the polish neither copies the model nor compiles it again (the weights are
        the ones a copy with ``weight *= factor`` would compile to, bit for bit)."""
        out = object.__new__(MotionProblem)
        out.__dict__.update(self.__dict__)
        f_inst = [replace(inst, weight=inst.weight * factor) if inst.kind.role == "soft" else inst
                  for inst in self.pf.instances]
        out.pf = problem_of(self.problem.layout, f_inst, [])
        out._last_F = out._last_lin = None       # those were of the other residual rows
        return out

    def assemble(self, q: np.ndarray, b: np.ndarray, lu: Any = None, tol: float = 1e-12,
                 max_iter: int = 12) -> tuple[np.ndarray, bool]:
        """Poses for design ``b`` from ``q``: chord iterations with the factorised pose Jacobian
        ``lu`` of a nearby point if given (cheap: the step from there is small), Newton else."""
        def residual(q: np.ndarray) -> np.ndarray:
            return self.pa.residual(np.concatenate([q, b]))

        def newton_step(q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, None]:
            return -self._pose_lu(np.concatenate([q, b]), design=False)[0].solve(r), None
        tol_abs = tol * self.scale**2
        res = None
        if lu is not None:  # chord too slow (|Φ| not halved by a step) or diverging: Newton
            res = newton(residual, q.copy(), lambda q, r: (-lu.solve(r), None), tol=tol_abs,
                         max_iter=3 * max_iter, stall=0.5)
            if res.solved:
                return res.x, True
        res = newton(residual, q.copy() if res is None else res.x, newton_step, tol=tol_abs,
                     max_iter=max_iter, r0=None if res is None else res.r)
        return res.x, res.solved

    def residual(self, q: np.ndarray, b: np.ndarray) -> np.ndarray:
        """F(q, b); the last one is kept, for :meth:`linearise` at the accepted trial point."""
        x = np.concatenate([q, b])
        F = self.pf.residual(x)
        self._last_F = (x.tobytes(), F)
        return F

    def _pose_lu(self, x: np.ndarray, design: bool = True) -> tuple[Any, np.ndarray | None]:
        """The factorised pose Jacobian A_q at ``x`` and dq/db = −A_q⁻¹ A_b.

        The pose equations of one precision point touch only its own poses, so A_q is block
        diagonal: per-point dense blocks, inverted in one batched call, replace a sparse matrix,
        its column slices and SuperLU (whose overhead, not arithmetic, was most of a motion-valid
        synthesis). A system without that structure keeps the sparse LU."""
        nq, bl = self.nq, self.blocks
        if bl is not None:
            Q, B = bl.split(self.pa.jacobian_values(x))
            lu = _BlockLU(Q, bl)
            if not design:                      # a Newton step of the assembly needs no dq/db
                return lu, None
            with np.errstate(all="ignore"):
                dq_db = -(lu.inv @ B).reshape(nq, bl.nd)
            return lu, dq_db
        import scipy.sparse.linalg as spla  # deferred: costly import

        A = self.pa.jacobian(x).tocsc()
        lu = spla.splu(A[:, :nq])
        return lu, -lu.solve(A[:, nq:].toarray()) if design else None

    def linearise(self, q: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, Any]:
        """F, G = dF/db, dq/db and the factorised pose Jacobian at exact poses ``q``.

        The line search has just evaluated F at the point it accepts, and the rank report asks
        for the linearisation Gauss-Newton ended on: both are kept (same point, same numbers)."""
        nq = self.nq
        x = np.concatenate([q, b])
        key = x.tobytes()
        if self._last_lin is not None and self._last_lin[0] == key:
            return self._last_lin[1]
        F = self._last_F[1] if self._last_F is not None and self._last_F[0] == key else self.pf.residual(x)
        lu, dq_db = self._pose_lu(x)
        if self.pf.m * self.pf.nx <= DENSE_F:   # small: sparse column slices cost more
            Fd = self.pf.jacobian_dense(x)
            G = Fd[:, nq:] + Fd[:, :nq] @ dq_db
        else:
            Fj = self.pf.jacobian(x)
            G = Fj[:, nq:].toarray() + Fj[:, :nq] @ dq_db
        self._last_lin = (key, (F, G, dq_db, lu))
        return F, G, dq_db, lu


class _PoseBlocks:
    """Where each nonzero of the pose Jacobian A (CSR order) goes in the dense per-precision-point
    blocks ``Q (N, nb, nb)`` (the poses) and ``B (N, nb, nd)`` (the design), when A is square
    block-diagonal in the poses: each pose equation touches one precision point's qⁱ (and b),
    nb equations per point. Else :meth:`of` returns None (the caller uses sparse LU)."""

    def __init__(self, N: int, nb: int, nd: int, rows: np.ndarray, kq: np.ndarray, tq: np.ndarray,
                 kb: np.ndarray, tb: np.ndarray) -> None:
        self.N, self.nb, self.nd = N, nb, nd
        self.rows = rows                # (N, nb) residual row of each block row
        self.kq, self.tq = kq, tq       # CSR value k → flat position in Q
        self.kb, self.tb = kb, tb       # CSR value k → flat position in B

    @classmethod
    def of(cls, pa: Problem, N: int, nq: int) -> _PoseBlocks | None:
        if N == 0 or nq == 0 or nq % N or pa.m != nq:
            return None
        nb, nd = nq // N, pa.nx - nq
        # the CSR pattern the compiled problem already holds (building a scipy.sparse matrix
        # for it would import scipy.sparse, a third of a second of every `natsynth run`)
        row, col, isq, lo, blk = row_points(pa, N, nb, nq)
        if (blk < 0).any() or (lo != blk).any() or (np.bincount(blk, minlength=N) != nb).any():
            return None
        order = np.argsort(blk, kind="stable")
        local = np.empty(pa.m, np.int64)
        local[order] = np.arange(pa.m) % nb
        rb, lr = blk[row], local[row]
        kq, kb = np.flatnonzero(isq), np.flatnonzero(~isq)
        tq = (rb[kq] * nb + lr[kq]) * nb + (col[kq] - rb[kq] * nb)
        tb = (rb[kb] * nb + lr[kb]) * nd + (col[kb] - nq)
        return cls(N, nb, nd, order.reshape(N, nb), kq, tq, kb, tb)

    def split(self, vals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``Q (N, nb, nb)`` and ``B (N, nb, nd)`` from the CSR values of A."""
        Q = np.zeros(self.N * self.nb * self.nb)
        Q[self.tq] = vals[self.kq]
        B = np.zeros(self.N * self.nb * self.nd)
        B[self.tb] = vals[self.kb]
        return Q.reshape(self.N, self.nb, self.nb), B.reshape(self.N, self.nb, self.nd)


class _BlockLU:
    """The inverse of every pose block Qⁱ (batched LAPACK): ``solve(r)`` answers A_q⁻¹ r for the
    stacked residual r, as the factorised pose Jacobian of a chord iteration."""

    __slots__ = ("inv", "blocks")

    def __init__(self, Q: np.ndarray, blocks: _PoseBlocks) -> None:
        self.blocks = blocks
        with np.errstate(all="ignore"):
            try:
                self.inv = np.linalg.inv(Q)
            except np.linalg.LinAlgError:   # singular block: no step (the callers test for nan)
                self.inv = np.full_like(Q, np.nan)

    def solve(self, r: np.ndarray) -> np.ndarray:
        bl = self.blocks
        rb = r[bl.rows]                                   # (N, nb)
        return (self.inv @ rb[:, :, None]).reshape(-1)


def _gauss_newton_on_motion(mp: MotionProblem, q: np.ndarray, b: np.ndarray, trace: Any, *,
                            max_iter: int, cost_tol: float, ftol: float, xtol: float,
                            rtol: float, jump_ratio: float) -> tuple:
    """Gauss-Newton on the design of ``mp`` from exact poses ``q`` (the iteration and its stopping
    rules: :func:`synth.solvers.newton.newton`; the step and search: :class:`_OnMotion`). Returns
    q, b, status, message, iterations."""
    rule = _OnMotion(mp, q, jump_ratio)
    res = newton(lambda b: mp.linearise(rule.q, b)[0], b, rule.step, search=rule.search,
                 measure=sum_squares, tol=cost_tol, max_iter=max_iter, ftol=ftol, xtol=xtol,
                 xnorm=norm_inf, stall=rtol, record=lambda b, f: trace.add(np.concatenate([rule.q, b]), f),
                 messages=MOTION_MESSAGES)
    # a relative decrease below rtol is the stationary end of this method (see solve_on_motion)
    status = 2 if res.stop == "stagnation" else res.status
    return rule.q, res.x, status, res.message, res.iterations


MOTION_MESSAGES = {"stationary": "stationary: the Gauss-Newton step predicts no decrease",
                   "small_step": "step below xtol",
                   "stagnation": "stationary: ΦᵀΦ decreased by a relative {ratio:.2g}"}


class _OnMotion:
    """The reduced step and its search: bounds kept by a bounded least-squares step
    (:func:`_newton_step`), Armijo backtracking. A step is refused when the poses do not follow the
    first-order prediction (``jump_ratio`` × the predicted pose change): the assembly would have
    jumped to another branch. ``q``: the exact poses of the current design."""

    def __init__(self, mp: MotionProblem, q: np.ndarray, jump_ratio: float) -> None:
        self.mp, self.q, self.jump_ratio = mp, q, jump_ratio
        self.pred, self.dq_db, self.lu = 0.0, None, None

    def step(self, b: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, float]:
        mp = self.mp
        _, G, self.dq_db, self.lu = mp.linearise(self.q, b)
        step, self.pred = _newton_step(G.T @ G, G.T @ F, mp.lower - b, mp.upper - b)
        # no step (no factor of GᵀG): its prediction 0 ends the iteration as stationary
        return (np.zeros(b.size) if step is None else step), self.pred

    def search(self, b: np.ndarray, F: np.ndarray, f: float, step: np.ndarray):
        mp, q, t = self.mp, self.q, 1.0
        for _ in range(30):
            s_t = t * step
            q_pred = q + self.dq_db @ s_t
            q_new, ok = mp.assemble(q_pred, b + s_t, self.lu)
            if ok and np.abs(q_new - q_pred).max() <= self.jump_ratio * np.abs(q_pred - q).max() + 1e-9:
                F_new = mp.residual(q_new, b + s_t)
                f_new = float(F_new @ F_new)
                if f_new <= f - 1e-4 * t * self.pred:
                    self.q = q_new
                    return b + s_t, F_new, f_new
            t *= 0.5
        return Stop("line_search_failed", "no step along the Gauss-Newton direction keeps the poses "
                    "on their branch and decreases ΦᵀΦ")


def solve_on_motion(model: Model, travel: dict[str, float], x0: np.ndarray | None = None, *,
                    max_iter: int = 100, cost_tol: float = 1e-20, ftol: float = 1e-10,
                    xtol: float = 1e-12, rtol: float = 1e-3, jump_ratio: float = 0.3,
                    polish: float = 0.1, polish_iter: int = 20, goal: str = "exact",
                    **_ignored: Any) -> SynthesisResult:
    """Synthesis with the precision poses solved by kinematic analysis (:class:`MotionProblem`).

    Gauss-Newton on the design variables until ΦᵀΦ decreases by less than ``rtol`` (relative) in
    an iteration — minimum-change terms make the last stretch of a least-squares optimum on a
    curved target manifold converge only linearly, and nothing there is worth waiting for — then,
    if ``polish`` > 0, the ``anchor`` rows are scaled by ``polish`` and Gauss-Newton continues:
    the design moves (little) onto the targets. Other keyword options are ignored (they belong to
    the simultaneous solvers)."""

    mp = MotionProblem(model, travel)
    orig = mp.original()
    x = orig.x0.copy() if x0 is None else np.asarray(x0, float).copy()
    nq = mp.nq
    q, b = x[:nq], np.clip(x[nq:], mp.lower, mp.upper)
    f_initial = orig.cost(np.concatenate([q, b]))
    q, ok = mp.assemble(q, b)
    trace = Trace()
    opts = dict(cost_tol=cost_tol, ftol=ftol, xtol=xtol, jump_ratio=jump_ratio)
    if not ok:
        status, message, it = -1, "the start poses do not assemble for the start design", 0
    else:
        q, b, status, message, it = _gauss_newton_on_motion(mp, q, b, trace, max_iter=max_iter,
                                                            rtol=rtol, **opts)
        if polish and status >= 0 and any(KINDS[c.kind].role == "soft" for c in model.constraints):
            q, b, st2, msg2, it2 = _gauss_newton_on_motion(mp.with_anchor_weights(polish), q, b, trace,
                                                           max_iter=polish_iter, rtol=rtol, **opts)
            # the polish only refines a converged design: its own status does not replace that one
            # a polish stopped by its iteration cap is no failure (the design above stands): said so
            msg2 = msg2 if st2 != 0 else f"{it2} refinement iterations (its cap; it does not decide the outcome)"
            message = f"{message}; polish (anchors x {polish:g}): {msg2}"
            it += it2
    x = np.concatenate([q, b])
    report = orig.report(x)
    n_inst = len(orig.instances)
    return SynthesisResult(
        x=x, status=status, message=message, method="motion-gn", iterations=it,
        objective_initial=f_initial, objective_final=orig.cost(x),
        design_initial=orig.design_values(orig.x0), design=orig.design_values(x),
        coordinates=orig.coordinates(x), constraints=[asdict(c) for c in report[:n_inst]],
        checks=[asdict(c) for c in report[n_inst:]], rank=_design_rank(mp, q, b),
        history=trace.x, cost_history=trace.cost, goal=goal,
        assessment=assess(orig, x, STOP_OF_STATUS.get(status, "failed"), goal))


def _design_rank(mp: MotionProblem, q: np.ndarray, b: np.ndarray) -> RankReport:
    """Rank of the reduced Jacobian G = dF/db (the pose equations hold exactly, so the question
    is only which design directions the residual rows fix)."""
    _, G, _, _ = mp.linearise(q, b)
    m, n = G.shape
    if n == 0 or m == 0:
        return RankReport(m, n, 0, m, n, note="empty problem")
    _, s, vt = np.linalg.svd(G, full_matrices=True)
    rank = int((s > max(s.max(), 1e-300) * 1e-9).sum())
    names = mp.problem.x_names[mp.nq:]
    und = [names[i] for i in range(n) if rank < n and np.abs(vt[rank:, i]).max() > 1e-3]
    return RankReport(m, n, rank, m - rank, n - rank, und,
                      note="reduced problem (poses by kinematic analysis): rows are the functional "
                           "rows, unknowns the free design variables; singular values below 1e-9 × "
                           "largest count as zero")


def _newton_step(H: np.ndarray, g: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray) -> tuple[np.ndarray | None, float]:
    """Minimise 2gᵀΔ + ΔᵀHΔ within lo ≤ Δ ≤ hi (H = GᵀG): a bounded linear least-squares problem
    through the Cholesky factor of H, in variables scaled by √diag H (the design mixes lengths,
    coefficients and m⁹ guard values) with a tiny Tikhonov floor in those units. Returns the step
    and the decrease of ΦᵀΦ the model predicts."""
    step = np.zeros(g.size)
    act = np.diag(H) > 0.0          # a variable no residual row depends on does not move
    H_a, g_a = H[np.ix_(act, act)], g[act]
    d = np.sqrt(np.diag(H_a))
    Hs = H_a / np.outer(d, d)
    floor = 1e-12
    for _ in range(12):
        try:
            L = np.linalg.cholesky(Hs + floor * np.eye(Hs.shape[0]))   # LAPACK potrf, lower
            break
        except np.linalg.LinAlgError:
            floor *= 100.0
    else:
        return None, 0.0
    # in u = dΔ: uᵀLLᵀu + 2(g/d)ᵀu = ‖Lᵀu + L⁻¹(g/d)‖² − const
    A, rhs, lb, ub = L.T, -np.linalg.solve(L, g_a / d), lo[act] * d, hi[act] * d
    # lsq_linear returns the unbounded least-squares solution (lstsq, rcond=-1) as it is when
    # that lies within the bounds: the usual case, taken here without its checks, its set-up and
    # the import of scipy.optimize (half a second of a `natsynth run`)
    u = np.linalg.lstsq(A, rhs, rcond=-1)[0] if np.all(lb < ub) else None
    if u is None or not np.all((u >= lb) & (u <= ub)):
        from scipy.optimize import lsq_linear  # deferred: only when a bound is reached

        u = lsq_linear(A, rhs, bounds=(lb, ub), method="bvls").x
    step[act] = u / d
    return step, float(-(2.0 * g @ step + step @ H @ step))
