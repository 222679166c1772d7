"""Honest result objects: what the solver reached, not what we hoped for."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import compiled
from ._lapack import _qr_r, _singular_values, _triangular_inverse, _wide_inverse
from .history import what_kept
from .outcome import Assessment, Deferred, _OnFirstRead, assess_from_report

__all__ = ["Deferred", "RankOnRead", "RankReport", "RawResult", "SynthesisResult", "rank_of_dense", "rank_report"]

STATUS = {
    -1: "failed",
    0: "max_iterations",
    1: "solved",      # ΦᵀΦ ≤ cost_tol
    2: "stationary",  # a least-squares minimum (ΦᵀΦ may be > 0)
    3: "small_step",
}
#: the stop reason a bare status stands for (methods report a finer one, e.g. "singular")
STOP_OF_STATUS = {-1: "failed", 0: "max_iter", 1: "solved", 2: "stationary", 3: "small_step"}


@dataclass
class RawResult:
    """What a method returns to the front."""

    x: np.ndarray
    status: int
    message: str
    iterations: int
    trace: Any
    method: str
    #: what the method saw when it stopped: solved, stationary, small_step, max_iter, singular,
    #: line_search_failed, damping_limit, diverged, failed
    stop_reason: str = ""
    #: which evaluation ran the iteration: "numpy" or "compiled" (synth/solvers/compiled.py)
    kernel: str = "numpy"


@dataclass
class RankReport:
    """Numerical rank of J at the solution (paper §4: redundant constraints are normal)."""

    n_equations: int
    n_unknowns: int
    rank: int | None
    redundant_equations: int | None
    undetermined_directions: int | None
    undetermined_design: list[str] = field(default_factory=list)
    note: str = ""


@dataclass
class SynthesisResult:
    """Outcome of a synthesis.

    ``status`` / ``stop_reason`` say why the method stopped; ``solved`` / ``outcome`` say what
    was reached, judged by :func:`synth.solvers.outcome.assess` on the equations (``assessment``). A
    result made without an assessment (e.g. by another strategy) is judged from its
    per-constraint report (:func:`synth.solvers.outcome.assess_from_report`, coarser).
    """

    x: np.ndarray
    status: int
    #: the stop's sentence; may be given as a :class:`Deferred` (the compiled lean path: built on
    #: first read, from the stop's numbers)
    message: str = _OnFirstRead()
    method: str
    iterations: int
    objective_initial: float
    objective_final: float
    #: the designs may be given as a :class:`Deferred` (the compiled path: built on first read)
    design_initial: dict[str, float] = _OnFirstRead()
    design: dict[str, float] = _OnFirstRead()
    #: the presentation below (coordinates, per-constraint reports) may be given as a
    #: :class:`Deferred`: computed on first read, from numbers fixed when the result was made
    coordinates: dict[str, dict[str, list[float]]] = _OnFirstRead()
    constraints: list[dict[str, Any]] = _OnFirstRead()
    checks: list[dict[str, Any]] = _OnFirstRead()
    #: may be given as a :class:`Deferred` (the compiled path: the report of the J it kept, made on
    #: first read; nothing of the verdict but a warning reads it)
    rank: RankReport = _OnFirstRead()
    #: every iterate (a list), or beyond the history budget a PartialHistory (:attr:`history_kept`)
    history: list[np.ndarray]
    cost_history: list[float]
    stop_reason: str = ""
    goal: str = "exact"
    assessment: Assessment | None = None
    #: what a strategy did besides the final solve (the motion strategy: stages, motion check)
    strategy: Any = None
    #: which evaluation ran the method's iteration: "numpy" or "compiled" (synth/solvers/compiled.py)
    kernel: str = "numpy"

    def __post_init__(self) -> None:
        if not self.stop_reason:
            self.stop_reason = STOP_OF_STATUS.get(self.status, "failed")
        if self.assessment is None:
            self.assessment = assess_from_report(self.constraints, self.coordinates, self.status,
                                                 self.stop_reason, self.goal)

    def __getstate__(self) -> dict[str, Any]:
        """The state with every deferred value computed (a pickle, a copy, a worker's answer
        carries numbers, not the closure that makes them)."""
        for name in ("message", "design_initial", "design", "coordinates", "constraints", "checks", "rank"):
            getattr(self, name)
        return dict(self.__dict__)

    @property
    def solved(self) -> bool:
        """Every hard equation holds to the stated tolerance and every target is met."""
        return self.assessment.solved

    @property
    def outcome(self) -> str:
        """``"solved"``, ``"least_squares_minimum"`` or ``"not_solved"``."""
        return self.assessment.outcome

    @property
    def accepted(self) -> bool:
        """Solved, or a least-squares minimum that the spec asked for, that assembles and that meets
        every tolerance the spec gives (:attr:`synth.solvers.outcome.Assessment.acceptable`) — and, where a
        strategy checked the design on its motion (the motion strategy's motion check), that check
        passed."""
        return self.assessment.acceptable and (
            self.strategy is None or bool(self.strategy.ok))

    @property
    def warnings(self) -> list[str]:
        return self.assessment.warnings

    @property
    def history_kept(self) -> str:
        """What :attr:`history` holds: ``"full"`` (every iterate) or ``"ends"`` (beyond the budget
        of :mod:`synth.solvers.history`: the first and last iterates in full, the design variables of
        each, ΦᵀΦ in :attr:`cost_history`; ``keep_history="full"`` keeps them all)."""
        return what_kept(self.history)

    @property
    def status_name(self) -> str:
        return STATUS.get(self.status, str(self.status))

    def to_dict(self) -> dict[str, Any]:
        r = self.rank
        a = self.assessment.to_dict()
        return {
            "solved": self.solved,
            "goal": self.goal,
            "outcome": self.outcome,
            "accepted": self.accepted,
            "stop_reason": self.stop_reason,
            "message": self.message,
            "tolerance": a["tolerance"],
            "hard": {"ok": a["hard_ok"], "worst": a["worst_hard"], "basis": a["basis"]},
            "targets": a["targets"],
            "targets_met": a["targets_met"],
            "soft": a["soft"],
            "warnings": a["warnings"],
            "method": self.method,
            "iterations": self.iterations,
            "objective": {"initial": self.objective_initial, "final": self.objective_final,
                          "definition": "plain sum of squares of the (weighted) residuals"},
            "design_initial": self.design_initial,
            "design": self.design,
            "coordinates": self.coordinates,
            "constraints": self.constraints,
            "target_checks": self.checks,
            "rank": {
                "n_equations": r.n_equations, "n_unknowns": r.n_unknowns, "rank": r.rank,
                "redundant_equations": r.redundant_equations,
                "undetermined_directions": r.undetermined_directions,
                "undetermined_design": r.undetermined_design, "note": r.note,
            },
            "objective_history": self.cost_history,
            "history_kept": self.history_kept,
            "strategy": None if self.strategy is None else self.strategy.to_dict(),
        }


def rank_report(problem, x: np.ndarray, max_dense: int = 2500, dense_limit: int = 300,
                max_block: int = 5000) -> RankReport:
    """Rank of J(x) by SVD; skipped (``rank`` None, with a note) for very large problems.

    Up to ``dense_limit`` unknowns (or, when J has no block-arrow structure, up to ``max_dense``):
    dense SVD of J. Block-arrow problems up to ``max_block`` unknowns: per precision point the
    SVD of its own block and one SVD of the design columns projected off their ranges
    (:meth:`synth.core.blockarrow.BlockArrow.rank`), linear in the number of precision points,
    with the same tolerance (1e-9 × the largest singular value of J); up to
    :data:`COMPILED_MAX_BLOCK` when the compiled block kernel is selected and loaded
    (:func:`_rank_block`).
    """
    m, n = problem.m, problem.nx
    if n == 0 or m == 0:
        return RankReport(m, n, 0, m, n, note="empty problem")
    structure = getattr(problem, "block_structure", None) if n > dense_limit else None
    if structure is not None:
        if n > max_block and not (n <= COMPILED_MAX_BLOCK and _compiled_rank(problem) is not None):
            return RankReport(m, n, None, None, None,
                              note=f"rank not computed: {n} unknowns exceed the block SVD limit "
                                   f"{max_block}")
        return _rank_block(problem, x, structure)
    if n > max_dense or m > 4 * max_dense:
        return RankReport(m, n, None, None, None,
                          note=f"rank not computed: {n} unknowns exceed the dense SVD limit "
                               f"{max_dense}")
    # the dense assembly equals jacobian(x).toarray() without building the sparse matrix
    J = compiled.dense_jacobian(problem, x)  # None unless the compiled kernel is loaded and takes it
    if J is None:
        J = problem.jacobian_dense(x) if hasattr(problem, "jacobian_dense") else problem.jacobian(x).toarray()
    return rank_of_dense(problem, J)


def rank_of_dense(problem, J: np.ndarray, proven: bool = False) -> RankReport:
    """The dense rank report of ``J`` (m, n): singular values below 1e-9 × the largest count as
    zero, and the design variables with a component in the null space (rank < n).

    More unknowns than equations (the paper five-link: 57 × 64): the rank is below n whatever J
    is, and the null space is read from Jᵀ = QR (:func:`_undetermined`). That R also decides the
    rank when it proves it full: sᵢ(J) = sᵢ(R), s_max ≤ ‖R‖_F and s_min ≥ 1/‖R⁻¹‖_F, so
    ‖R‖_F·‖R⁻¹‖_F ≤ 1e6 means s_min > 1e-6 s_max — a thousand times above the threshold, far
    beyond QR's rounding (≈ 1e-15 s_max) — and the rank is m, as the SVD would count it. One
    factorisation then, no SVD (:func:`synth.solvers._lapack._wide_inverse`: one copy of Jᵀ, R
    inverted where dgeqrf left it); otherwise (not proven) the SVD decides as before.

    ``proven``: the caller proved full column rank (m ≥ n; the compiled verdict pass,
    :func:`synth.solvers._verdict_kernels.full_rank_proven`): rank n, as the SVD would count it."""
    m, n = J.shape
    if proven and m >= n:
        return RankReport(m, n, n, m - n, 0, [], note="singular values below 1e-9 × largest count as zero")
    if m < n:
        Ri, fro = _wide_inverse(J) or _public_inverse(J)
        if Ri is not None and float(np.sqrt(fro * (Ri * Ri).sum())) <= 1e6:  # NaN: not proven
            return RankReport(m, n, m, 0, n - m, _undetermined(problem, J, m, Ri),
                              note="singular values below 1e-9 × largest count as zero")
        # not proven full: the SVD with its vectors, once (rank < n certainly: the null space too)
        s, vt = np.linalg.svd(J, full_matrices=True)[1:]
        rank = _rank(s)
        und = _undetermined(problem, J, rank, vt=vt)
    else:
        rank = _rank(_singular_values(J))
        und = _undetermined(problem, J, rank) if rank < n else []
    return RankReport(m, n, rank, m - rank, n - rank, und,
                      note="singular values below 1e-9 × largest count as zero")




class RankOnRead:
    """:func:`rank_of_dense` of a kept J (``args``: the problem, J, proven), made on first read and
    kept (the compiled path: a result's ``rank`` is ``Deferred(r.value)``, and the assessment's
    deferred warnings read the same report through its attributes). No ``__init__`` (one Python
    call less per compiled result, tests/test_lean.py counts them): ``r = RankOnRead();
    r.args = (problem, J, proven)``."""

    __slots__ = ("args", "_value")

    def value(self) -> RankReport:
        try:
            return self._value
        except AttributeError:
            self._value = rank_of_dense(*self.args)
            return self._value

    def __getattr__(self, name: str):
        if name in ("args", "_value"):  # an unset slot (a copy): no report to forward to
            raise AttributeError(name)
        return getattr(self.value(), name)


def _public_inverse(J: np.ndarray) -> tuple[np.ndarray | None, float]:
    """(R⁻¹ or None, ‖R‖_F²) of Jᵀ = QR by the public routes (what :func:`_wide_inverse` does
    not take: a J that is not finite, a numpy without the gufunc or the bundled dtrtri)."""
    R = _qr_r(J.T)
    return _triangular_inverse(R), float((R * R).sum())


def _rank(s: np.ndarray) -> int:
    return int((s > max(s.max(), 1e-300) * 1e-9).sum())


def _design_columns(problem, n: int) -> list[tuple[str, int]]:
    """(name, column) of every free design variable (structure: kept on the problem)."""
    kept = getattr(problem, "_design_columns", None)
    if kept is None or kept[0] != n:
        names = [(name, i) for name, i in problem.layout.design_index.items() if i < n]
        kept = (n, names, np.array([i for _, i in names], np.int64))
        try:
            problem._design_columns = kept
        except AttributeError:
            pass
    return kept[1]


def _undetermined(problem, J: np.ndarray, rank: int, Ri: np.ndarray | None = None,
                  vt: np.ndarray | None = None) -> list[str]:
    """The design variables with a component in the null space of J (rank < n): the length of
    the unknown's projection on it, the same for every orthonormal basis of it (a largest component
    is not, so the dense and the block report, with different bases, could name different
    variables). With full row rank the row space is range(Q) of Jᵀ = QR, and row i of Q is
    R⁻ᵀ J[:, i]: only R is formed (``Ri``: R⁻¹ when the caller has it), and only the design
    variables' rows of Q. Otherwise the last n − rank rows of the SVD's Vᵀ (``vt``: the caller's
    full SVD) span the null space."""
    m, n = J.shape
    names = _design_columns(problem, n)
    if not names:
        return []
    cols = problem._design_columns[2] if hasattr(problem, "_design_columns") else [i for _, i in names]
    if rank == m and vt is None:
        if Ri is not None:
            Y = Ri.T @ J[:, cols]
        else:
            R = _qr_r(J.T)
            Y = np.linalg.solve(R.T, J[:, cols])
        null_sq = 1.0 - np.einsum("ij,ij->j", Y, Y)  # |projection on the null space|²
    else:
        vt = np.linalg.svd(J, full_matrices=True)[2] if vt is None else vt
        null_sq = np.einsum("ij,ij->j", vt[rank:, cols], vt[rank:, cols])
    return [name for (name, _), v in zip(names, null_sq.tolist()) if v > 1e-6]


#: the block rank report's limit in unknowns when the compiled block kernel computes it (per-block
#: QR/SVD and a Lanczos smax, linear in N: benchmarks/run.py group_scaling measures it at 10,000
#: precision points); numpy's batched SVDs keep ``max_block``
COMPILED_MAX_BLOCK = 1_000_000


def _compiled_rank(problem):
    """The problem's block structure with the compiled rank (:class:`synth.solvers.blocks.
    KernelStructure`) when NATSYNTH_KERNEL selects the kernels and they are loaded, else None."""
    from . import blocks

    s = blocks.structure_for(problem)
    return s if isinstance(s, blocks.KernelStructure) else None


def _rank_block(problem, x: np.ndarray, structure) -> RankReport:
    m, n = problem.m, problem.nx
    fast = _compiled_rank(problem)
    if fast is not None and _certified(problem, x):
        return RankReport(m, n, n, m - n, 0, [], note=_CERTIFIED)
    if fast is not None:  # per-block QR/SVD compiled, smax by Lanczos (svds' tolerance), both
        structure = fast  # from the CSR values alone (no sparse matrix: its index copies)
        data = problem.jacobian_values(x) if hasattr(problem, "jacobian_values") else problem.jacobian(x).data
        smax = fast.smax(data)
    else:
        J = problem.jacobian(x)
        data, smax = J.data, _smax(J)
    rank, design_null = structure.rank(data, smax)
    und = []
    if design_null.size:
        n_q = structure.n_q
        for name, i in problem.layout.design_index.items():
            if n_q <= i < n and float(np.linalg.norm(design_null[i - n_q])) > 1e-3:  # basis-free
                und.append(name)
    return RankReport(m, n, rank, m - rank, n - rank, und,
                      note="singular values below 1e-9 × largest count as zero (block SVD "
                           "per precision point + design Schur part)")


_CERTIFIED = ("singular values below 1e-9 × largest count as zero (certified above 2e-9 × ‖J‖_F ≥ that "
              "threshold from one block Cholesky elimination: full column rank)")


def _certified(problem, x: np.ndarray) -> bool:
    """Whether the compiled view of ``problem`` certifies J(x) of full column rank at the
    threshold (:meth:`synth.solvers.blocks.CompiledView.certified_rank`); False when it cannot
    say (no such view, or not certified: then the SVDs decide)."""
    from . import blocks

    v = blocks.view(problem)
    return isinstance(v, blocks.CompiledView) and v.certified_rank(x)


def _smax(J) -> float:
    """The largest singular value of the sparse J by ARPACK (numpy's block rank report)."""
    import scipy.sparse.linalg as spla

    try:
        return float(spla.svds(J, k=1, tol=1e-6, return_singular_vectors=False)[0])
    except Exception:  # ARPACK did not converge: the Frobenius norm bounds it from above
        return float(np.sqrt(J.multiply(J).sum()))
