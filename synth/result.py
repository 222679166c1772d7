"""Honest result objects: what the solver reached, not what we hoped for."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

STATUS = {
    -1: "failed",
    0: "max_iterations",
    1: "solved",      # ΦᵀΦ ≤ cost_tol
    2: "stationary",  # a least-squares minimum (ΦᵀΦ may be > 0)
    3: "small_step",
}


@dataclass
class RawResult:
    """What a method returns to the front."""

    x: np.ndarray
    status: int
    message: str
    iterations: int
    trace: Any
    method: str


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
    """Outcome of a synthesis. ``converged`` is True only for status 1-3."""

    x: np.ndarray
    status: int
    message: str
    method: str
    iterations: int
    objective_initial: float
    objective_final: float
    design_initial: dict[str, float]
    design: dict[str, float]
    coordinates: dict[str, dict[str, list[float]]]
    constraints: list[dict[str, Any]]
    checks: list[dict[str, Any]]
    rank: RankReport
    history: list[np.ndarray]
    cost_history: list[float]
    #: what a strategy did besides the final solve (the motion strategy: stages, motion check)
    strategy: Any = None

    @property
    def converged(self) -> bool:
        return self.status in (1, 2, 3)

    @property
    def status_name(self) -> str:
        return STATUS.get(self.status, str(self.status))

    def to_dict(self) -> dict[str, Any]:
        r = self.rank
        return {
            "converged": self.converged,
            "status": self.status_name,
            "message": self.message,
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
            "strategy": None if self.strategy is None else self.strategy.to_dict(),
        }


def rank_report(problem, x: np.ndarray, max_dense: int = 2500, dense_limit: int = 300,
                max_block: int = 5000) -> RankReport:
    """Rank of J(x) by SVD; skipped (``rank`` None, with a note) for very large problems.

    Up to ``dense_limit`` unknowns (or, when J has no block-arrow structure, up to ``max_dense``):
    dense SVD of J. Block-arrow problems up to ``max_block`` unknowns: per precision point the
    SVD of its own block and one SVD of the design columns projected off their ranges
    (:meth:`synth.solvers.blockarrow.BlockArrow.rank`), linear in the number of precision points,
    with the same tolerance (1e-9 × the largest singular value of J).
    """
    m, n = problem.m, problem.nx
    if n == 0 or m == 0:
        return RankReport(m, n, 0, m, n, note="empty problem")
    structure = getattr(problem, "block_structure", None) if n > dense_limit else None
    if structure is not None:
        if n > max_block:
            return RankReport(m, n, None, None, None,
                              note=f"rank not computed: {n} unknowns exceed the block SVD limit "
                                   f"{max_block}")
        return _rank_block(problem, x, structure)
    if n > max_dense or m > 4 * max_dense:
        return RankReport(m, n, None, None, None,
                          note=f"rank not computed: {n} unknowns exceed the dense SVD limit "
                               f"{max_dense}")
    J = problem.jacobian(x).toarray()
    # the right singular vectors span R^n already when m >= n: no need for the m x m U
    _, s, vt = np.linalg.svd(J, full_matrices=m < n)
    tol = max(s.max(), 1e-300) * 1e-9
    rank = int((s > tol).sum())
    null = vt[rank:]
    und = []
    if null.size:
        for name, i in problem.layout.design_index.items():
            if i < n and np.abs(null[:, i]).max() > 1e-3:
                und.append(name)
    return RankReport(m, n, rank, m - rank, n - rank, und,
                      note="singular values below 1e-9 × largest count as zero")


def _rank_block(problem, x: np.ndarray, structure) -> RankReport:
    import scipy.sparse.linalg as spla

    m, n = problem.m, problem.nx
    J = problem.jacobian(x)
    try:
        smax = float(spla.svds(J, k=1, tol=1e-6, return_singular_vectors=False)[0])
    except Exception:  # ARPACK did not converge: the Frobenius norm bounds it from above
        smax = float(np.sqrt(J.multiply(J).sum()))
    rank, design_null = structure.rank(J.data, smax)
    und = []
    if design_null.size:
        n_q = structure.n_q
        for name, i in problem.layout.design_index.items():
            if n_q <= i < n and np.abs(design_null[i - n_q]).max() > 1e-3:
                und.append(name)
    return RankReport(m, n, rank, m - rank, n - rank, und,
                      note="singular values below 1e-9 × largest count as zero (block SVD "
                           "per precision point + design Schur part)")
