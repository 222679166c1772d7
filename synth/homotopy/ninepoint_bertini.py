"""Bertini 2 as the fallback for nine-point paths the vectorised tracker and the Cauchy endgame
could not settle (synth.homotopy.pathcheck): each such stored start tracked by Bertini's own
parameter homotopy (straight line from the stored complex parameters to the instance's, adaptive
precision, Bertini's Cauchy endgame) on the family's equations f_j = n n̄ + d (n + n̄)
(:mod:`synth.homotopy.ninepoint`), written as Bertini expressions.

Bertini is optional (GPL-3, ``natsynth[homotopy]``): without it :func:`fallback` says so and
offers nothing, and the paths stay unresolved (the run is then not certified complete). Bertini's
route differs from ours (no γ), so its endpoint for a start may be another path's on our route;
the check then keeps the path unresolved rather than count one orbit twice.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from . import ninepoint as nine
from .engine import _coef, _collect, _configure, available, bertini
from .killable import run_killable


def _equations(b: Any, xs: list, par: list) -> list:
    """The eight f_j of unknowns ``xs`` (Bertini variables) and parameters ``par`` (16 nodes)."""
    X, Xb, a, ab, Y, Yb, bv, bb = xs
    out = []
    for j in range(8):
        dj, ej = par[j], par[8 + j]
        A, Ab = a * (ej - Xb), ab * (dj - X)
        B, Bb = bv * (ej - Yb), bb * (dj - Y)
        C = (a - X) * ej + (ab - Xb) * dj + dj * ej
        D = (bv - Y) * ej + (bb - Yb) * dj + dj * ej
        n, nb, d = Ab * D - C * Bb, B * C - A * D, A * Bb - Ab * B
        out.append(n * nb + d * (n + nb))
    return out


def _system(b: Any, p_start: np.ndarray | None, p_target: np.ndarray) -> Any:
    xs = [b.Variable(name) for name in nine.NAMES]
    sysm = b.System()
    sysm.add_variable_group(b.VariableGroup(xs))
    if p_start is None:
        par = [_coef(b, v) for v in p_target]
    else:
        t, one = b.Variable("t"), b.coefficient(1)
        par = [(one - t) * _coef(b, u) + t * _coef(b, v) for u, v in zip(p_target, p_start)]
    for f in _equations(b, xs, par):
        sysm.add_function(f)
    if p_start is not None:
        sysm.add_path_variable(t)
    return sysm


def track(starts: np.ndarray, p_start: np.ndarray, p_target: np.ndarray):
    """Bertini's endpoints (engine.Endpoints: finite ones with the index of their start) of the
    stored starts (k, 8) at ``p_start`` tracked to ``p_target``."""
    b = bertini()
    from bertini.nag_algorithm import HomotopySolver

    t0 = time.perf_counter()
    solver = HomotopySolver(_system(b, p_start, p_target), [list(map(complex, s)) for s in starts],
                            _system(b, None, p_target), mptype="adaptive", endgame="cauchy")
    _configure(solver, 1)

    def go():
        solver.solve()
        return _collect(solver, len(starts), t0)
    return run_killable(go)


def fallback(g, p: np.ndarray, idx: np.ndarray):
    """pathcheck's fallback: (x (k, 8), ok (k,), note) for the stored starts ``idx`` of the
    generic set ``g``, or the reason it offers nothing (Bertini 2 not installed)."""
    if not available():
        return "Bertini 2 fallback not available (not installed: pip install 'natsynth[homotopy]')"
    e = track(g.x[idx], g.p, p)
    x = np.full((len(idx), nine.NX), np.nan + 0j)
    ok = np.zeros(len(idx), bool)
    if len(e.src):
        keep = ~e.singular
        x[e.src[keep]], ok[e.src[keep]] = e.x[keep], True
    return x, ok, (f"Bertini 2 fallback: {len(idx)} paths, {int(ok.sum())} regular endpoints, "
                   f"{e.at_infinity} at infinity, {e.failed} failed, {int(e.singular.sum())} singular")
