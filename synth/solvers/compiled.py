"""The compiled kernel of the paper's Gauss-Newton method (issue 28): numba, optional.

A problem whose every row is fused (:class:`synth.core.fused.FusedKernel`, no unfused kind) and
that the dense normal equations solve (``nx`` ≤ DENSE_LIMIT) is iterated by one compiled call
(:func:`synth.solvers._kernels.gn_loop`): Φ and J from the kernel's arrays, the normal equations
and their LU solve, the step cap, Fig. 7's line search (its polynomial in t when the kernel is
polynomial and unbounded) and the stopping rules of :func:`synth.solvers.newton.newton` — the
same rules, the same iterates (tests/test_kernel.py: every GN example, designs to 1e-12 relative,
same iterations and stop). Every other problem keeps the numpy path.

Selection: ``NATSYNTH_KERNEL`` unset or ``numpy``: numpy, always — a process's numbers do not
depend on when a background load happened to finish, and no thread is running when a process
forks its workers. ``compiled``: wait for the load, then the kernel. ``auto``: the kernel once it
is loaded, numpy until then. The load costs numba's import (about a second), its first-ever
compile (about a minute on a loaded 2-core machine), cached afterwards (measured:
benchmarks/kernel.json, "startup"). Under ``auto`` a one-shot run, which solves in milliseconds,
does not load numba: the load starts in a background thread once this process has spent
:data:`AUTO_AFTER` seconds in numpy Gauss-Newton solves (or numba is imported already), and the
solves go on in numpy until it is done. ``python -m natsynth.build_kernel`` builds numba's cache ahead
of time. The result says which ran (``RawResult.kernel``); ``gauss_newton(..., kernel=...)``
overrides per call.
"""

from __future__ import annotations

import os
import sys
import threading

import numpy as np

from .common import DENSE_LIMIT, Trace
from .newton import MESSAGES, STATUS, stop_text

__all__ = ["arrays", "dense_jacobian", "eligible", "ready", "history_costs", "run_gn", "selected", "spent", "wanted"]

#: numpy Gauss-Newton seconds after which ``auto`` starts loading the kernel (a process that
#: solves this much will solve more: a sweep, explore, tune, the motion strategy, a benchmark)
AUTO_AFTER = 0.25

_lock = threading.Lock()
_state: dict = {"thread": None, "module": None, "error": None, "numpy_s": 0.0}

_STOPS = ("max_iter", "solved", "stationary", "small_step", "diverged", "singular", "diverged",
          "line_search_failed")
#: the line search's trial fractions t = k/n per n (one array per n, read-only in the kernel)
_TS: dict[int, np.ndarray] = {}
_DETAIL = {5: "normal equations are singular", 6: "the residual is not finite",
           7: "no trial point along the increment decreased ΦᵀΦ"}


def _load() -> None:
    """Import (and so compile, or load from numba's cache) the kernels, then run them once on a
    tiny problem so that every specialisation the solver uses is built."""
    try:
        from . import _kernels as k

        K = _tiny()
        k.gn_loop(np.array([1.0]), K, np.zeros(0), np.full(1, -np.inf), np.full(1, np.inf),
                  np.arange(1, 11) / 10.0, True, 1e-24, 3, 1e-12, 1e-12, 1.0, 1e-12)
        k.gn_loop(np.array([1.0]), K, np.zeros(0), np.full(1, -np.inf), np.full(1, np.inf),
                  np.arange(1, 11) / 10.0, False, 1e-24, 3, 1e-12, 1e-12, 1.0, 1e-12)
        k.costs(np.ones((2, 1)), K, np.zeros(0))
        _state["module"] = k
    except Exception as e:  # numba absent or broken: numpy, and say why
        _state["error"] = f"{type(e).__name__}: {e}"


def _tiny() -> tuple:
    """The arrays of Φ(x) = x² − 2 (one form, one term of two factors) in :func:`arrays`' types."""
    i, f = (lambda *a: np.array(a, np.int64)), (lambda *a: np.array(a, float))
    return (i(0), f(1.0), i(0), f(0.0), i(), i(), np.zeros((2, 1), np.int64), f(1.0), i(0), 1,
            i(0, 1), f(1.0, 1.0), i(), i(0, 0), True, i(0), i(0), f(1.0))


def start() -> None:
    """Begin loading the kernels in a background thread (once)."""
    with _lock:
        if _state["thread"] is None:
            _state["thread"] = threading.Thread(target=_load, name="natsynth-kernel", daemon=True)
            _state["thread"].start()


def ready(wait: bool = False) -> bool:
    """Whether the compiled kernels are loaded (``wait``: block until the load has ended)."""
    if _state["module"] is None and _state["error"] is None:
        start()
        if wait:
            _state["thread"].join()
    return _state["module"] is not None


def load_error() -> str | None:
    """Why the kernels did not load (None: loaded, or not tried yet)."""
    return _state["error"]


def spent(seconds: float) -> None:
    """Count ``seconds`` of a numpy Gauss-Newton solve an ``auto`` selection let run."""
    _state["numpy_s"] += seconds


def wanted(choice: str) -> bool:
    """Whether to use the kernel for a solve under ``choice`` (loading it if that is due)."""
    if choice == "numpy":
        return False
    if choice == "compiled":
        return ready(wait=True)
    if _state["module"] is not None:
        return True
    if _state["thread"] is None and (_state["numpy_s"] >= AUTO_AFTER or "numba" in sys.modules):
        start()
    return False


def selected(kernel: str | None = None) -> str:
    """``"numpy"``, ``"compiled"`` or ``"auto"``: the per-call choice, else ``NATSYNTH_KERNEL``,
    else ``"numpy"`` (deterministic: see the module docstring)."""
    choice = kernel or os.environ.get("NATSYNTH_KERNEL", "numpy")
    if choice not in ("numpy", "compiled", "auto"):
        raise ValueError(f"NATSYNTH_KERNEL / kernel must be numpy, compiled or auto, not {choice!r}")
    return choice


def eligible(problem) -> bool:
    """Whether the kernel takes ``problem``: a plain compiled problem, every row fused, dense."""
    fk = getattr(problem, "kernel", None)
    return (fk is not None and fk.all_rows and not getattr(problem, "_rest", True)
            and 0 < problem.nx <= DENSE_LIMIT and fk.e_q.size > 0
            and getattr(problem, "hard_rows", None) is None
            and not hasattr(problem, "predicted_reduction") and hasattr(problem, "residuals"))


def _i64(a) -> np.ndarray:
    return np.ascontiguousarray(a, np.int64)


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(a, float)


def arrays(fk) -> tuple:
    """The flat arrays of a FusedKernel, int64 and contiguous (one compiled specialisation),
    kept on the kernel."""
    K = getattr(fk, "_compiled_arrays", None)
    if K is None:
        sp_func = np.concatenate([np.full(src.size, f, np.int64) for f, src in fk.special]) \
            if fk.special else np.zeros(0, np.int64)
        sp_src = np.concatenate([src for _, src in fk.special]) if fk.special else np.zeros(0, np.int64)
        e_fac = np.zeros(0, np.int64) if fk.e_factor is None else fk.e_factor
        moving = fk.form_cols < fk.nx
        K = (_i64(fk.form_cols), _f64(fk.form_vals), _i64(fk.form_id), _f64(fk.form_const), _i64(sp_func),
             _i64(sp_src), _i64(np.stack(fk.F)), _f64(fk.coef), _i64(fk.term_row), int(fk.rows.size),
             _i64(fk.e_q), _f64(fk.e_u), _i64(e_fac), _i64(fk.jac_key[fk.e_entry]), bool(fk.polynomial),
             _i64(fk.form_id[moving]), _i64(fk.form_cols[moving]), _f64(fk.form_vals[moving]))
        fk._compiled_arrays = K
    return K


def run_gn(problem, x: np.ndarray, *, max_iter: int, line_search_points: int, cost_tol: float,
           ftol: float | None, xtol: float | None, cap: float):
    """The compiled Gauss-Newton from the projected start ``x``: (x, status, message, iterations,
    trace, stop) as gauss_newton's newton() would return them, or None when the compiled solve
    raised (numba's LU on an exactly singular matrix): the caller then runs numpy."""
    k = _state["module"]
    K = arrays(problem.kernel)
    n = max(int(line_search_points), 1)
    ts = _TS.get(n)
    if ts is None:
        ts = _TS[n] = np.arange(1, n + 1) / n
    try:  # the kernel tests the bounds itself (a finite one: no expansion in t, projection)
        xf, r, f, it, code, val, X, Fs, nt = k.gn_loop(
            np.ascontiguousarray(x, float), K, np.ascontiguousarray(problem.consts, float),
            np.asarray(problem.lower, float), np.asarray(problem.upper, float), ts, K[14], float(cost_tol),
            int(max_iter), -1.0 if ftol is None else float(ftol), -1.0 if xtol is None else float(xtol),
            float(cap), 1e-12)
    except Exception:
        return None
    reason = _STOPS[code]
    if code == k.STATIONARY:
        text = stop_text(MESSAGES, reason, it, max_iter, f, None, detail="", ratio=val)
    elif code == k.SMALL_STEP:
        text = stop_text(MESSAGES, reason, it, max_iter, f, None, detail="", step=val)
    else:
        text = stop_text(MESSAGES, reason, it, max_iter, f, MESSAGES["start"] if code == k.DIVERGED_START
                         else None, detail=_DETAIL.get(code, ""))
    return xf, STATUS.get(reason, -1), text, it, Trace(x=list(X[:nt]), cost=Fs[:nt].tolist()), reason


def history_costs(problem, X: list) -> list[float] | None:
    """ΦᵀΦ of ``problem`` along the iterates ``X`` in one compiled call (the numbers of
    ``problem.residuals``, row by row), or None when the kernel is not loaded or does not take it."""
    k = _state["module"]
    if k is None or not X or not eligible(problem):
        return None
    c = k.costs(np.ascontiguousarray(np.array(X), float), arrays(problem.kernel),
                np.ascontiguousarray(problem.consts, float))
    return c.tolist()


def dense_jacobian(problem, x: np.ndarray) -> np.ndarray | None:
    """``problem.jacobian_dense(x)`` from the compiled kernel (the same sums in the same order),
    or None when it is not loaded or does not take the problem."""
    k = _state["module"]
    if k is None or not eligible(problem):
        return None
    z = np.ascontiguousarray(problem.z(np.asarray(x, float)), float)
    return k.jacobian(z, arrays(problem.kernel), problem.nx)
