"""All isolated solutions of a model's polynomial system by homotopy continuation (Bertini 2;
known families on natsynth's own vectorised tracker).

:func:`homotopy_solutions` is the one entry point: export the model as polynomials
(:mod:`synth.homotopy.polynomial`), solve the square system ab initio from a start system (total degree,
linear product, multihomogeneous) or, when the root count is too large to track, by monodromy
and a parameter homotopy (:mod:`synth.homotopy.parameter`), then sort the endpoints: finite /
real / singular / at infinity, whether each satisfies the *full* (non-randomised) system, and
the real ones polished by the project's own Gauss-Newton and classified (branch, circuit and
order defects, Grashof, transmission angle). Bertini is optional and imported lazily.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.model import Model
from ..core.problem import Problem
from . import bounds
from .engine import INSTALL_HINT, START_SYSTEMS, HomotopyUnavailable, available

METHODS = ("auto", *START_SYSTEMS, "monodromy", "family")

__all__ = ["INSTALL_HINT", "METHODS", "HomotopyReport", "HomotopyUnavailable", "Solution", "available",
           "homotopy_solutions"]


def _solved(result: Any) -> bool:
    """The one adapter to the solver's result object (``solved`` replaces ``converged``)."""
    if hasattr(result, "solved"):
        return bool(result.solved)
    return bool(result.converged) and result.status == 1


@dataclass
class Solution:
    """One finite endpoint at the target."""

    x: np.ndarray                  # complex, as tracked
    real: bool
    singular: bool
    full_residual: float           # max |Φ(x)| of the full system, relative to the scale of x
    satisfies_full: bool           # False: an artefact of the random square-down
    polished: bool = False         # the project's Gauss-Newton converged from Re x, and stayed
    design: dict[str, float] | None = None
    coordinates: dict[str, dict[str, list[float]]] | None = None
    flags: dict[str, Any] = field(default_factory=dict)
    x_poly: np.ndarray | None = None  # the tracked endpoint (λ = L² for squared-only lengths)


@dataclass
class HomotopyReport:
    method: str
    names: list[str]
    design_names: list[str]
    solutions: list[Solution]
    n_paths: int
    at_infinity: int
    failed: int
    total_degree: int
    mhom_count: int | None
    seconds: float
    seed: int
    kept: dict[tuple[int, ...], int]
    note: str = ""
    start: Any = None              # the StartSet of a monodromy run
    complete: bool | None = None   # a family run: every stored path accounted for (None: not claimed)
    certificate: str | None = None  # a family that accounts for every path itself: its verdict line

    @property
    def finite(self) -> int:
        return sum(s.satisfies_full for s in self.solutions)

    @property
    def extraneous(self) -> int:
        return sum(not s.satisfies_full for s in self.solutions)

    @property
    def real(self) -> list[Solution]:
        return [s for s in self.solutions if s.real and s.satisfies_full]

    @property
    def singular(self) -> int:
        return sum(s.singular for s in self.solutions if s.satisfies_full)

    @property
    def paths_per_second(self) -> float:
        return self.n_paths / self.seconds if self.seconds > 0 else float("nan")

    def summary(self) -> list[str]:
        mh = "not computed (too many groups)" if self.mhom_count is None else f"{self.mhom_count:,}"
        lines = [f"  root counts: total degree {self.total_degree:,}, multihomogeneous {mh}",
                 f"  method {self.method} (seed {self.seed}): {self.n_paths:,} paths in {self.seconds:.1f} s "
                 f"({self.paths_per_second:.1f} paths/s)",
                 f"  finite {self.finite}, real {len(self.real)}, singular {self.singular}, "
                 f"at infinity {self.at_infinity}, failed {self.failed}, "
                 f"square-down artefacts {self.extraneous}"]
        if self.note:
            lines.append(f"  note: {self.note}")
        return lines


def _distinct(xs: np.ndarray, sing: np.ndarray, tol: float = 1e-6) -> list[tuple[np.ndarray, bool]]:
    out: list[tuple[np.ndarray, bool]] = []
    for x, s in zip(xs, sing):
        if all(np.abs(x - y).max() > tol * max(1.0, np.abs(y).max()) for y, _ in out):
            out.append((x, bool(s)))
    return out


def homotopy_solutions(model: Model, *, gamma_seed: int = 0, start_system: str = "auto",
                       workers: int | None = None, max_paths: int = 20_000,
                       x_ref: np.ndarray | None = None, start: Any = None, classify: bool = True,
                       log: Callable[[str], None] | None = None,
                       checkpoint: str | Path | None = None, certify: bool = True,
                       max_memory: int | None = None,
                       progress: Callable[[int, int], None] | None = None) -> HomotopyReport:
    """All finite solutions of ``model`` (see the module doc).

    start_system
        ``multihomogeneous`` / ``total_degree`` / ``linear_product`` (ab initio), ``monodromy``
        (parameter homotopy from a monodromy start set), or ``auto``: the smaller start system
        when it has at most ``max_paths`` paths, else monodromy.
    gamma_seed
        Seeds the random square-down, the start system's γ and the monodromy loops; a second
        seed is an independent run (how a count is checked).
    x_ref
        A real solution of the full system; it reveals the redundant rows (default: the project's
        Gauss-Newton from the spec's initial values).
    certify
        Monodromy: track the fibre to the target a second time through a random complex
        intermediate point and say in ``note`` whether the finite endpoints agree.
    start
        A stored :class:`~synth.homotopy.parameter.StartSet` (or its ``.npz`` path): track from it.
        Without one, ``auto`` (or ``family``) solves a model of a known family
        (:mod:`synth.homotopy.families`) from the family's stored start set on the vectorised
        tracker (:mod:`synth.homotopy.certified`); ``progress(done, total)`` sees its paths.
    max_paths, max_memory, workers
        Limits checked before any path is tracked (:mod:`synth.homotopy.bounds`): at most
        ``MAX_PATHS_CAP`` paths, path state within ``max_memory`` bytes (default half the memory
        available), at most ``max_threads()`` threads; a run beyond them raises
        :class:`~synth.homotopy.bounds.HomotopyLimit` (a ValueError) naming the root count.
    """
    from ..core.model import model_arg
    from ..solvers.front import solve
    from . import parameter
    from .engine import solve_ab_initio

    model_arg(model, "homotopy.model")
    if not isinstance(start_system, str) or start_system not in METHODS:
        raise ValueError(f"unknown start system {start_system!r}; known: {', '.join(METHODS)}")
    max_paths = bounds.check_max_paths(max_paths)
    workers = bounds.check_workers(workers)
    gamma_seed = bounds.check_whole(gamma_seed, "gamma_seed", 0, 2**32 - 1)
    t0 = time.perf_counter()
    problem = Problem.from_model(model)
    fam = _family(model, start_system, start)
    if x_ref is None:
        r = solve(problem, method="gn")
        x_ref = r.x if _solved(r) else None
    ps = parameter.parametric_system(problem, x_ref, seed=gamma_seed)
    td, mh = ps.total_degree(), ps.multihomogeneous_count()
    counts = f"total degree {td:,}, multihomogeneous {'not computed' if mh is None else f'{mh:,}'}"
    if max_paths > bounds.MAX_PATHS_CAP:
        raise bounds.HomotopyLimit("max_paths", f"{max_paths:,} is more than {bounds.MAX_PATHS_CAP:,} "
                                   f"(root counts of this system: {counts})")
    if fam is not None:
        return _by_family(model, problem, ps, fam, gamma_seed, classify, log, progress, td, mh, t0, workers)
    method = _method(start_system, start, td, mh, max_paths)
    _announce(method, ps.nx, td, mh, counts, max_paths, max_memory, log)
    start_set, note = None, ""
    if method == "monodromy":
        end, n_paths, start_set, note = _by_monodromy(ps, start, gamma_seed, x_ref, workers, log, checkpoint,
                                                      certify)
    else:
        end = solve_ab_initio(ps, method, gamma_seed, workers)
        n_paths = end.n_paths
    sols = _solutions(model, problem, ps, end, classify)
    return HomotopyReport(method, list(problem.x_names), list(problem.layout.design_index), sols,
                          n_paths, end.at_infinity, end.failed, td, mh, time.perf_counter() - t0,
                          gamma_seed, dict(ps.kept), "; ".join(n for n in (ps.note, note) if n), start_set)


def _family(model: Model, start_system: str, start: Any):
    """The family that solves ``model`` (``auto`` / ``family`` without a ``start``), or None."""
    if start is not None or start_system not in ("auto", "family"):
        return None
    from .families import family_of

    fam = family_of(model)
    if fam is None and start_system == "family":
        raise ValueError("start_system='family': no family matches this model (synth.homotopy.families)")
    return fam


def _by_family(model, problem, ps, fam, gamma_seed, classify, log, progress, td, mh, t0,
               workers: int | None = None) -> HomotopyReport:
    if getattr(fam, "solves_itself", False):   # e.g. a start set of orbit representatives (families/ninepoint.py)
        return fam.solve_model(model, gamma_seed=gamma_seed, classify=classify, workers=workers, log=log)
    from .certified import family_endpoints, solve_family

    run = solve_family(fam, fam.parameters(model), gamma_seed=gamma_seed, log=log, progress=progress)
    end = family_endpoints(fam, problem, ps, run)
    sols = _solutions(model, problem, ps, end, classify)
    note = f"{fam.describe}; start set from the {run.source}; {run.note}"
    return HomotopyReport(f"family {fam.key}", list(problem.x_names), list(problem.layout.design_index), sols,
                          run.n_paths, run.at_infinity, run.failed, td, mh, time.perf_counter() - t0,
                          gamma_seed, dict(ps.kept), note, None, complete=run.failed == 0)


def _method(start_system: str, start: Any, td: int, mh: int | None, max_paths: int) -> str:
    """The start system tracked: ``start_system``, or what ``auto`` (the smaller start system when
    it has at most ``max_paths`` paths, else monodromy) and a stored ``start`` make of it."""
    if start is not None:
        return "monodromy"
    if start_system == "auto":
        best = min(("total_degree", td), ("multihomogeneous", mh if mh is not None else td + 1),
                   key=lambda kv: kv[1])
        return best[0] if best[1] <= max_paths else "monodromy"
    if start_system != "monodromy":
        count = mh if start_system == "multihomogeneous" and mh is not None else td
        if count > max_paths:
            raise ValueError(f"{start_system}: {count:,} paths exceed max_paths={max_paths:,}; "
                             f"use start_system='monodromy'")
    return start_system


def _announce(method: str, nx: int, td: int, mh: int | None, counts: str, max_paths: int,
              max_memory: int | None, log: Callable[[str], None] | None) -> None:
    """The path state checked against ``max_memory`` (ab initio), and the root counts logged."""
    if method in START_SYSTEMS:
        count = mh if method == "multihomogeneous" and mh is not None else td
        need = bounds.check_memory(method, count, nx, max_memory)
        log and log(f"  root counts: {counts}; tracking {count:,} paths ({method}), "
                    f"≈ {bounds.gb(need)} of path state")
    else:
        log and log(f"  root counts: {counts}; monodromy (more than max_paths={max_paths:,})")


def _by_monodromy(ps: Any, start: Any, gamma_seed: int, x_ref: np.ndarray | None, workers: int | None,
                  log: Callable[[str], None] | None, checkpoint: str | Path | None,
                  certify: bool) -> tuple[Any, int, Any, str]:
    """The target's endpoints tracked from a monodromy start set (found now, or ``start``):
    (endpoints, paths tracked, the start set, the second route's note)."""
    from . import parameter

    if start is None:
        start_set = parameter.monodromy(ps, seed=gamma_seed, x_ref=x_ref, workers=workers, log=log,
                                        checkpoint=checkpoint)
    else:
        start_set = parameter.StartSet.load(start) if isinstance(start, (str, Path)) else start
        if not isinstance(start_set, parameter.StartSet):
            from ..core.errors import SpecError

            raise SpecError("start", f"expected a StartSet or the path of its .npz, got "
                                     f"{type(start).__name__}")
        start_set.check_fits(ps)
    end = parameter.track_to(ps, start_set, workers=workers)
    n_paths = end.n_paths + (start_set.n_paths if start is None else 0)
    note = ""
    if certify:  # the same fibre by another route (the parameter-homotopy analogue of a new γ)
        other, extra = parameter.track_via(ps, start_set, np.random.default_rng(gamma_seed + 1), workers)
        n_paths += extra
        note = _compare(end.x, other.x)
        log and log(f"  second route: {note}")
        # a path lost on one route (Example 1: the 3e6-norm design, direct route) is kept
        # from the other: the solutions are the union, the note says whether they agreed
        end = _union(end, other)
    return end, n_paths, start_set, note


def _solutions(model: Model, problem: Any, ps: Any, end: Any, classify: bool) -> list[Solution]:
    """The distinct endpoints sorted (finite, real, singular, on the full system); the real ones
    polished and, with ``classify``, given their atlas flags."""
    with np.errstate(over="ignore", invalid="ignore"):   # a far endpoint's residual may overflow: it fails the check
        sols = [_sort(problem, ps, y, s) for y, s in _distinct(end.x, end.singular)]
    for s in sols:
        if s.real and s.satisfies_full:
            _polish(problem, s)
            if classify and s.polished:
                from .classify import atlas_flags

                s.flags = atlas_flags(model, s.design, s.coordinates)
    return sols


def _union(a, b, tol: float = 1e-6):
    """Endpoints of route ``a`` plus those of route ``b`` that ``a`` lacks (failed: ``a``'s minus
    the recovered ones)."""
    from dataclasses import replace

    extra = [k for k, y in enumerate(b.x)
             if all(np.abs(y - x).max() > tol * max(1.0, np.abs(x).max()) for x in a.x)]
    if not extra:
        return a
    x = np.concatenate([a.x.reshape(-1, b.x.shape[1]), b.x[extra]])
    sg = np.concatenate([a.singular, b.singular[extra]])
    return replace(a, x=x, singular=sg, failed=max(a.failed - len(extra), 0), src=None)


def _compare(a: np.ndarray, b: np.ndarray, tol: float = 1e-6) -> str:
    """Whether two sets of finite endpoints are the same set."""
    def missing(u, v):
        return sum(all(np.abs(x - y).max() > tol * max(1.0, np.abs(y).max()) for y in v) for x in u)
    ma, mb = missing(a, b), missing(b, a)
    if ma == mb == 0:
        return f"second route to the target: the same {len(a)} finite endpoints"
    return (f"second route to the target DISAGREES: {len(a)} vs {len(b)} finite endpoints "
            f"({ma} only on the first route, {mb} only on the second)")


def _sort(problem, ps, y: np.ndarray, singular: bool) -> Solution:
    x = ps.from_poly_x(y)
    scale = max(1.0, float(np.abs(x).max()))
    real = float(np.abs(x.imag).max()) <= 1e-8 * scale
    res = float(np.abs(problem.residual(x)).max()) / scale**2
    return Solution(x, real, singular, res, res <= 1e-8, x_poly=y)


def _polish(problem, s: Solution) -> None:
    """Gauss-Newton from Re x; it reports |L| for a length that only appears squared, so a sign
    flip of such a design variable is the same solution (it is undone to keep the row's x)."""
    from ..solvers.front import solve

    xr = s.x.real.copy()
    r = solve(problem, x0=xr, method="gn")
    scale = max(1.0, float(np.abs(s.x).max()))
    tol = 1e-6 * scale
    flipped = np.zeros(problem.nx, bool)
    flipped[problem.layout.n_q:] = np.abs(r.x + xr)[problem.layout.n_q:] <= tol
    x = np.where(flipped, -r.x, r.x)
    # a start that is already exact can end "small step" with ΦᵀΦ ~ 1e-30 and a relative cost
    # tolerance below it: accept a residual at rounding level too
    exact = r.objective_final <= (1e-10 * scale**2) ** 2
    s.polished = (_solved(r) or exact) and float(np.abs(x - xr).max()) <= tol
    x = x if s.polished else xr
    s.design = problem.design_values(x)
    s.coordinates = problem.coordinates(x)
