"""Bertini 2 behind one small interface: build systems from :class:`Poly`, solve, track.

Bertini 2 (``pip install bertini2``, module ``bertini``) is GPL-3 and an optional extra
(``natsynth[homotopy]``): it is imported here, lazily, and nowhere else.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from .killable import run_killable
from .polynomial import Poly, PolySystem

INSTALL_HINT = ("the homotopy method needs Bertini 2 (GPL-3, optional extra): "
                "pip install 'natsynth[homotopy]'  (or: pip install 'bertini2>=4')")

#: start systems by our name → Bertini's
START_SYSTEMS = {"multihomogeneous": "mhom", "total_degree": "binomial", "linear_product": "linearproduct"}


class HomotopyUnavailable(ImportError):
    """Bertini 2 is not installed."""


def bertini() -> Any:
    """The ``bertini`` module with its solve records switched off (they would write
    ``./bertini_output`` next to the user's files)."""
    try:
        import bertini as b
    except ImportError:
        raise HomotopyUnavailable(INSTALL_HINT) from None
    b.recording(False)
    return b


def available() -> bool:
    try:
        bertini()
    except HomotopyUnavailable:
        return False
    return True


def _coef(b: Any, c: complex) -> Any:
    c = complex(c)
    if c.imag == 0.0:
        return b.coefficient(Fraction(c.real))  # the exact binary value of the double
    return b.coefficient(b.multiprec.complex_mp(repr(c.real), repr(c.imag)))


def _node(b: Any, p: Poly, var: dict[int, Any]) -> Any:
    out = None
    for mono, c in p.terms.items():
        term = _coef(b, c)
        for v, k in mono:
            term = term * (var[v] if k == 1 else var[v] ** k)
        out = term if out is None else out + term
    return out if out is not None else b.coefficient(0)


@dataclass
class Endpoints:
    """Endpoints of a solve / track: user coordinates and Bertini's flags."""

    x: np.ndarray            # (n, nx) complex, finite endpoints
    singular: np.ndarray     # (n,) bool
    n_paths: int
    at_infinity: int
    failed: int
    seconds: float
    src: np.ndarray | None = None   # index of the start (path) each finite endpoint came from


#: wall-clock budget of one path (s): a path that crawls (near a singular point, in double
#: precision) is abandoned and counted as failed instead of holding up the whole solve
PATH_SECONDS = 120.0

#: largest endpoint norm kept as finite. Bertini's defaults (security max_norm 1e4, truncation
#: 1e5) drop real solutions whose links are long: Example 1 has six real designs with
#: |x| from 2e3 to 3e6 (λ = L² of a 1750-unit link), all lost by the first monodromy run
MAX_NORM = 1e9


def _configure(solver: Any, workers: int | None) -> None:
    try:
        solver.set(num_threads=int(workers or 0), max_path_wall_clock_duration=PATH_SECONDS)
    except (AttributeError, TypeError, RuntimeError):  # older bindings: the environment decides
        if workers:
            os.environ["BERTINI_NUM_THREADS"] = str(int(workers))
    try:
        solver.set(max_norm=MAX_NORM, path_truncation_threshold=10 * MAX_NORM,
                   endpoint_finite_threshold=MAX_NORM)
    except (AttributeError, TypeError, RuntimeError, KeyError):  # pragma: no cover - older bindings
        pass


def _collect(solver: Any, n_paths: int, t0: float) -> Endpoints:
    """Finite endpoints; a path counts as at infinity only when Bertini says so (not finite, or
    going to infinity / security norm), as failed when it stopped for any other reason (e.g. the
    wall-clock budget on a busy machine), so a lost finite solution is never called infinite."""
    b = bertini()
    sc = b.SuccessCode
    infinite_codes = {sc.GoingToInfinity, sc.SecurityMaxNormReached}
    md = solver.solution_metadata()
    sols = solver.all_solutions()
    xs, sing, src, inf, fail = [], [], [], 0, 0
    for k, (m, s) in enumerate(zip(md, sols)):
        codes = {m.pre_endgame_success_code, m.endgame_success_code}
        stopped = codes - {sc.Success} - infinite_codes
        if stopped or m.is_nonsolution or m.crossing_unresolved:
            fail += 1
        elif not m.is_finite or codes & infinite_codes:
            inf += 1
        else:
            xs.append(np.array([complex(v) for v in s]))
            sing.append(bool(m.is_singular))
            src.append(k)
    fail += max(n_paths - len(md), 0)
    x = np.array(xs) if xs else np.zeros((0, 0), complex)
    return Endpoints(x, np.array(sing, bool), n_paths, inf, fail, time.perf_counter() - t0, np.array(src, int))


def solve_ab_initio(ps: PolySystem, start_system: str, seed: int, workers: int | None = None, mptype: str = "double",
                    params: np.ndarray | None = None) -> Endpoints:
    """All isolated solutions of the square system by a start system Bertini builds
    (multihomogeneous: one variable group per precision point and one for the design)."""
    b = bertini()
    b.random.set_random_seed(int(seed))
    sysm, _ = build_system(b, ps, ps.square, params, grouped=start_system == "multihomogeneous")
    from bertini.nag_algorithm import ZeroDimSolver

    t0 = time.perf_counter()
    solver = ZeroDimSolver(sysm, startsystem=START_SYSTEMS[start_system], mptype=mptype, endgame="cauchy")
    _configure(solver, workers)
    return run_killable(lambda: _solved_endpoints(solver, None, t0))


def _solved_endpoints(solver: Any, n_paths: int | None, t0: float) -> Endpoints:
    """Solve and collect (what the killable child runs: see :mod:`synth.homotopy.killable`)."""
    solver.solve()
    return _collect(solver, int(solver.num_paths()) if n_paths is None else n_paths, t0)


def build_system(b: Any, ps: PolySystem, polys: list[Poly], params: np.ndarray | None,
                 grouped: bool, t_params: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[Any, Any]:
    """A Bertini System of ``polys``; parameters are numbers (``params``) or, for a parameter
    homotopy, ``(1 − t)·target + t·start`` (``t_params`` = (start, target))."""
    xs = [b.Variable(f"x{i}") for i in range(ps.nx)]
    var: dict[int, Any] = dict(enumerate(xs))
    t = None
    if t_params is not None:
        t = b.Variable("t")
        one = b.coefficient(1)
        for j, s in enumerate(ps.params):
            var[s] = (one - t) * _coef(b, t_params[1][j]) + t * _coef(b, t_params[0][j])
        polys_use = polys
    else:
        if params is None:  # the model's own (real) parameter values
            vals = {s: float(ps.problem.consts[s - ps.nx]) for s in ps.params}
        else:
            vals = {s: complex(params[j]) for j, s in enumerate(ps.params)}
        polys_use = [p.substitute(vals) for p in polys] if vals else polys
    sysm = b.System()
    if grouped:
        for g in ps.groups:
            sysm.add_variable_group(b.VariableGroup([xs[i] for i in g]))
    else:
        sysm.add_variable_group(b.VariableGroup(xs))
    for p in polys_use:
        sysm.add_function(_node(b, p, var))
    if t is not None:
        sysm.add_path_variable(t)
    return sysm, xs


def scaled(ps: PolySystem, s: np.ndarray) -> PolySystem:
    """The square system in ξ = x / s (``s`` > 0 per unknown), each polynomial divided by its
    largest coefficient: a solution with links of hundreds of units (λ = L² ~ 1e6 beside
    coordinates ~ 1) is tracked at unit scale instead of failing on the conditioning."""
    import copy

    out = copy.copy(ps)
    sq = []
    for p in ps.square:
        t = {}
        for m, c in p.terms.items():
            for v, k in m:
                if v < ps.nx:
                    c = c * float(s[v]) ** k
            t[m] = c
        big = max((abs(c) for c in t.values()), default=1.0) or 1.0
        sq.append(Poly({m: c / big for m, c in t.items()}))
    out.square = sq
    return out


def _magnitude_groups(starts: np.ndarray) -> list[np.ndarray]:
    """Start indices grouped by the decade of their largest entry (each group gets one scale)."""
    dec = np.floor(np.log10(np.maximum(np.abs(starts).max(axis=1), 1.0))).astype(int)
    return [np.flatnonzero(dec == d) for d in np.unique(dec)]


def track(ps: PolySystem, starts: np.ndarray, p_start: np.ndarray, p_target: np.ndarray,
          workers: int | None = None, mptype: str = "double", scale: bool = True,
          retry: bool = True) -> Endpoints:
    """Parameter homotopy (see :func:`track_unscaled`); with ``scale`` the starts are tracked in
    groups of like magnitude, each in unknowns scaled by the group's own sizes (:func:`scaled`),
    and the endpoints come back in the order of the starts (finite ones). With ``retry``, a
    start whose double-precision path did not end finite is tracked once more in adaptive
    precision (Example 1: the long-link designs stop with MinStepSizeReached in double)."""
    starts = np.asarray(starts, complex)
    e = _track_scaled(ps, starts, p_start, p_target, workers, mptype, scale)
    if not retry or mptype != "double" or len(e.src) == len(starts):
        return e
    lost = np.setdiff1d(np.arange(len(starts)), e.src)
    r = _track_scaled(ps, starts[lost], p_start, p_target, workers, "adaptive", scale)
    src = np.concatenate([e.src, lost[r.src]])
    idx = np.argsort(src, kind="stable")
    x = np.concatenate([e.x.reshape(-1, ps.nx), r.x.reshape(-1, ps.nx)])[idx]
    sg = np.concatenate([e.singular, r.singular])[idx]
    return Endpoints(x, sg, len(starts), r.at_infinity, r.failed, e.seconds + r.seconds, src[idx])


def _track_scaled(ps: PolySystem, starts: np.ndarray, p_start: np.ndarray, p_target: np.ndarray,
                  workers: int | None, mptype: str, scale: bool) -> Endpoints:
    if not scale or len(starts) == 0:
        return track_unscaled(ps, starts, p_start, p_target, workers, mptype)
    groups = _magnitude_groups(starts)
    if len(groups) == 1 and np.abs(starts).max() <= 1e3:
        return track_unscaled(ps, starts, p_start, p_target, workers, mptype)
    t0 = time.perf_counter()
    xs, sing, order = [], [], []
    inf = fail = 0
    for g in groups:
        s = np.maximum(np.abs(starts[g]).max(axis=0), 1.0)
        e = track_unscaled(scaled(ps, s), starts[g] / s, p_start, p_target, workers, mptype)
        for y, sg, k in zip(e.x, e.singular, e.src):
            xs.append(y * s)
            sing.append(sg)
            order.append(g[k])
        inf += e.at_infinity
        fail += e.failed
    idx = np.argsort(order, kind="stable")
    x = np.array(xs)[idx] if xs else np.zeros((0, ps.nx), complex)
    return Endpoints(x, np.array(sing, bool)[idx] if sing else np.zeros(0, bool), len(starts), inf, fail,
                     time.perf_counter() - t0, np.array(order, int)[idx])


def track_unscaled(ps: PolySystem, starts: np.ndarray, p_start: np.ndarray, p_target: np.ndarray,
                   workers: int | None = None, mptype: str = "double") -> Endpoints:
    """Parameter homotopy: follow the solutions ``starts`` of the square system at parameters
    ``p_start`` along the straight parameter path to ``p_target`` (complex start parameters
    keep the path off the discriminant with probability one)."""
    b = bertini()
    from bertini.nag_algorithm import HomotopySolver

    hom, _ = build_system(b, ps, ps.square, None, grouped=False, t_params=(p_start, p_target))
    target, _ = build_system(b, ps, ps.square, p_target, grouped=False)
    t0 = time.perf_counter()
    if len(starts) == 0:
        return Endpoints(np.zeros((0, ps.nx), complex), np.zeros(0, bool), 0, 0, 0, 0.0, np.zeros(0, int))
    solver = HomotopySolver(hom, [list(map(complex, s)) for s in starts], target, mptype=mptype, endgame="cauchy")
    _configure(solver, workers)
    # the endgame from t = 0.1 (the default) cost 4x the whole path on Example 1; parameter
    # homotopy endpoints are mostly regular, and the Cauchy endgame still runs from 1e-3
    solver.set(endgame_boundary="0.001")
    return run_killable(lambda: _solved_endpoints(solver, len(starts), t0))
