"""The compiled kernel of the paper's Gauss-Newton method (issue 28): numba, optional.

A problem whose every row is fused (:class:`synth.core.fused.FusedKernel`, no unfused kind) and
that the dense normal equations solve (``nx`` ≤ DENSE_LIMIT) is iterated by one compiled call
(:func:`synth.solvers._kernels.gn_loop`): Φ and J from the kernel's arrays, the normal equations
and their LU solve, the step cap, Fig. 7's line search (its polynomial in t when the kernel is
polynomial and unbounded) and the stopping rules of :func:`synth.solvers.newton.newton` — the
same rules, the same iterates (tests/test_kernel.py: every GN example, designs to 1e-12 relative,
same iterations and stop). Every other problem keeps the numpy path.

Selection, one rule, decided per process and never by a background thread's progress:
``NATSYNTH_KERNEL`` unset or ``numpy``: numpy, always. A one-shot run (``natsynth synthesize``,
``natsynth run``) solves in milliseconds and would pay numba's import and the kernels' cached load
(measured: benchmarks/kernel.json, "startup") for nothing. ``compiled``: load the kernels
(compiling them the first time ever, seconds to a minute), wait, then the kernel. ``auto``:
decided at the process's first eligible solve: when numba is installed and its cache of the
kernels is warm (:func:`warm`: the marker ``python -m natsynth.build_kernel`` writes, checked by a
few stat calls without importing numba) the kernels are loaded then and every eligible solve of
the process is compiled; otherwise the whole process runs numpy and starts one detached, silent
``python -m natsynth.build_kernel`` (:func:`build_in_background`, a lock file against a second),
so that the first-ever use after ``pip install natsynth[fast]`` costs no compile and the next
process has the kernel. A process that solves a lot (explore, tune, sweeps, benchmarks) calls
:func:`bulk`: unset then means ``auto`` there and in its workers. The result says which ran
(``RawResult.kernel``); ``gauss_newton(..., kernel=...)`` overrides per call.

After a compiled solve the verdict's numbers (J for the rank report, ΦᵀΦ along the history, the
size, the scaled errors, the worst hard row) come from one more compiled call
(:mod:`synth.solvers._verdict_kernels`, through :func:`synth.solvers.front.finish_compiled`): the
same result as the numpy finish, to the last bit (tests/test_compiled_verdict.py). A repeated
solve of one compiled problem (the lean path, :class:`synth.solvers.scaling.Lean`) makes one
compiled call for the loop and every number of that pass that needs no error vector
(:func:`synth.solvers._verdict_kernels.solve_post`), then a small one that judges the errors
(:func:`synth.solvers._verdict_kernels.judge`): the same numbers (tests/test_lean.py).
"""

from __future__ import annotations

import os
import sys
import threading
import zlib

import numpy as np

from .common import DENSE_LIMIT, Trace
from .newton import MESSAGES, STATUS, stop_text

__all__ = ["arrays", "build_in_background", "built", "bulk", "dense_jacobian", "eligible", "history_costs", "loop",
           "ready", "run_gn", "stop_head", "stop_message", "stop_of", "trial_fractions", "selected", "wanted", "warm"]

_lock = threading.Lock()
_state: dict = {"thread": None, "module": None, "error": None, "auto": None}
#: the kernels' source (its stat is part of the warm-cache marker) and the marker's file name
_SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_kernels.py")
#: every compiled module's source (the block-arrow and sweep kernels too): one warm marker says
#: numba's cache holds all of them, so a process decided for the kernels compiles none
_SOURCES = tuple(os.path.join(os.path.dirname(_SOURCE), f) for f in ("_kernels.py", "_block_kernels.py",
                                                                     "_block_loop.py", "_rank_kernels.py",
                                                                     "_sweep_kernels.py", "_sweep_linalg.py",
                                                                     "_verdict_kernels.py",
                                                                     # (INDEX: the types its arrays pass)
                                                                     "compiled.py"))
_MARKER = "natsynth-kernel.warm"


def _marker(cache_dir: str | None = None) -> str:
    """The marker's file name: one per numba cache directory (``NUMBA_CACHE_DIR``)."""
    d = os.environ.get("NUMBA_CACHE_DIR", "") if cache_dir is None else cache_dir
    return _MARKER if not d else f"{_MARKER[:-5]}-{zlib.crc32(d.encode()):08x}.warm"

_STOPS = ("max_iter", "solved", "stationary", "small_step", "diverged", "singular", "diverged",
          "line_search_failed")
#: the line search's trial fractions t = k/n per n (one array per n, read-only in the kernel)
_TS: dict[int, np.ndarray] = {}
_DETAIL = {5: "normal equations are singular", 6: "the residual is not finite",
           7: "no trial point along the increment decreased ΦᵀΦ"}


def _load() -> None:
    """Import the kernels and call each entry point once on a tiny problem: numba compiles it, or
    (warm cache) loads it — most of that is numba's own first-call set-up (its target context,
    which imports scipy.linalg), not the kernels' code (benchmarks/kernel.json, "startup" parts)."""
    try:
        from . import _kernels as k

        K = _tiny()
        k.gn_loop(np.array([1.0]), K, np.zeros(0), np.full(1, -np.inf), np.full(1, np.inf),
                  np.arange(1, 11) / 10.0, True, 1e-24, 3, 1e-12, 1e-12, 1.0, 1e-12)
        k.costs(np.ones((2, 1)), K, np.zeros(0))
        k.jacobian(np.ones(1), K, 1)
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


def wanted(choice: str) -> bool:
    """Whether to use the kernel for a solve under ``choice`` (loading it if that is due).
    ``auto`` decides once per process, at its first call: the kernel (loaded now, waited for)
    when numba's cache of it is warm (:func:`warm`), else numpy for the whole process and one
    detached background build (:func:`build_in_background`) for the next process."""
    if choice == "numpy":
        return False
    if choice == "compiled":
        return ready(wait=True)
    if _state["auto"] is None:
        _state["auto"] = warm() and ready(wait=True)
        if not _state["auto"] and _state["error"] is None and _numba_spec() is not None:
            build_in_background()
    return _state["auto"]


def bulk() -> None:
    """Declare this process one that solves a lot (explore, tune, a sweep of thousands, a
    benchmark): ``NATSYNTH_KERNEL`` unset then means ``auto`` here and in the worker processes
    it starts (an explicit ``NATSYNTH_KERNEL`` is kept)."""
    os.environ.setdefault("NATSYNTH_KERNEL", "auto")


def _numba_spec():
    import importlib.util

    try:
        return importlib.util.find_spec("numba")
    except (ImportError, ValueError):
        return None


def _stamp() -> str | None:
    """What a warm cache was built for: the kernels' source, numba's install, Python, numba's
    cache directory (a source or numba changed since: numba compiles again, a minute)."""
    spec = _numba_spec()
    if spec is None or not spec.origin:
        return None
    nb = os.stat(spec.origin)
    srcs = " ".join(f"{st.st_mtime_ns} {st.st_size}" for st in (os.stat(f) for f in _SOURCES if os.path.exists(f)))
    return (f"{srcs} {nb.st_mtime_ns} {sys.version_info[0]}.{sys.version_info[1]} "
            f"{os.environ.get('NUMBA_CACHE_DIR', '')}")


def _marker_dirs() -> list[str]:
    """Where :func:`built` writes its marker: beside the kernels (numba's cache is there when it
    is writable), else the user's cache directory."""
    user = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return [os.path.join(os.path.dirname(_SOURCE), "__pycache__"), os.path.join(user, "natsynth")]


def warm() -> bool:
    """Whether numba is installed and :func:`built` has marked its cache of the kernels warm for
    the present source, numba and Python (a few stat calls; numba is not imported)."""
    stamp = _stamp()
    if stamp is None:
        return False
    from natsynth.base.files import FileRefused, read_text

    for d in _marker_dirs():
        try:
            if read_text(os.path.join(d, _marker()), limit=4096) == stamp:
                return True
        except (OSError, FileRefused):
            continue
    return False


def built(loaders=()) -> bool:
    """Load the kernels and each of ``loaders``' (the other compiled modules' load functions,
    given by the caller: they import this module), compiling them into numba's cache if it is
    cold, and mark the cache warm for :func:`warm`; False (and :func:`load_error` says why) when
    one cannot load."""
    if not ready(wait=True):
        return False
    for load in loaders:
        if not load():
            _state["error"] = _state["error"] or f"{getattr(load, '__module__', load)} did not load"
            return False
    from natsynth.base.files import atomic_write_text

    stamp = _stamp()
    for d in _marker_dirs():
        try:
            atomic_write_text(os.path.join(d, _marker()), stamp or "")
            return True
        except OSError:
            continue
    return True


def build_in_background() -> bool:
    """Start ``python -m natsynth.build_kernel --quiet`` detached (its own session, no output to
    this terminal), unless one started in the last half hour still holds the lock file or
    ``NATSYNTH_BACKGROUND_BUILD=0`` (a test session, a read-only or metered install: ``auto``
    then stays numpy until ``python -m natsynth.build_kernel`` is run by hand); True when it was
    started. Two at once are harmless: numba writes its cache files atomically."""
    import subprocess
    import time

    from natsynth.base.files import atomic_write_text

    if os.environ.get("NATSYNTH_BACKGROUND_BUILD", "1").strip() == "0":
        return False

    for d in _marker_dirs():
        lock = os.path.join(d, _marker() + ".lock")
        try:
            if os.path.exists(lock) and time.time() - os.stat(lock).st_mtime < 1800:
                return False
            atomic_write_text(lock, str(os.getpid()))
        except OSError:
            continue
        try:
            subprocess.Popen([sys.executable, "-m", "natsynth.build_kernel", "--quiet", "--lock", lock],
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True, close_fds=True)
        except OSError:
            return False
        return True
    return False


def selected(kernel: str | None = None) -> str:
    """``"numpy"``, ``"compiled"`` or ``"auto"``: the per-call choice, else ``NATSYNTH_KERNEL``,
    else ``"numpy"`` (deterministic: see the module docstring; :func:`bulk` sets ``auto``)."""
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


#: the index type of a large problem's kernel arrays (nx > DENSE_LIMIT: the block-arrow kernels'
#: problems) but form_id and term_row (int64, as the fused kernel keeps them for numpy's bincount):
#: the fused kernel's own index arrays are int32 (synth.core.fused), so K holds views of them, not
#: int64 copies (62 MiB at 10,000 precision points). A problem the dense kernels take keeps int64
#: throughout, their one specialisation (int32 measured 1.5-4 % slower on the wipers' loop); a
#: large problem whose indices overflow int32 gets int64 too (numba compiles that specialisation
#: of the block kernels at its first use, once per machine). ``python -m natsynth.build_kernel``
#: builds both: the dense kernels' warm-up passes int64 arrays (:func:`_tiny`), the block kernels'
#: INDEX ones (``blocks._warm``).
INDEX = np.int32
_INDEX_LIMIT = 2**31 - 1


def _i64(a) -> np.ndarray:
    return np.ascontiguousarray(a, np.int64)


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(a, float)


def _index_type(fk) -> type:
    """int64 for a problem the dense kernels may take (``nx`` ≤ DENSE_LIMIT), else :data:`INDEX`
    when every index of ``fk``'s arrays fits it, else int64."""
    if fk.nx <= DENSE_LIMIT:
        return np.int64
    tops = [fk.nz, fk.nforms + sum(src.size for _, src in fk.special), fk.e_q.size, fk.rows.size,
            len(fk.F) * fk.nterms]
    return INDEX if max(tops) < _INDEX_LIMIT else np.int64


def arrays(fk, index: type | None = None) -> tuple:
    """The flat arrays of a FusedKernel, contiguous: float, the form and term rows int64, every
    other index in ``index`` (default :func:`_index_type`'s, and then kept on the kernel); views
    of the kernel's own arrays where their type is that already. The dense J's positions (K[13])
    only when ``fk.nx`` ≤ DENSE_LIMIT: every compiled path that forms a dense J takes only such
    problems (:func:`eligible`); a larger one gets an empty array (at 10,000 precision points they
    were 9.5 MiB that nothing read)."""
    K = getattr(fk, "_compiled_arrays", None) if index is None else None
    if K is None:
        idx = _index_type(fk) if index is None else index
        ix = lambda a: np.ascontiguousarray(a, idx)  # noqa: E731
        sp_func = np.concatenate([np.full(src.size, f, idx) for f, src in fk.special]) \
            if fk.special else np.zeros(0, idx)
        sp_src = np.concatenate([src for _, src in fk.special]) if fk.special else np.zeros(0, idx)
        e_fac = np.zeros(0, idx) if fk.e_factor is None else fk.e_factor
        e_dense = fk.jac_key[fk.e_entry] if fk.nx <= DENSE_LIMIT else np.zeros(0, idx)
        F = getattr(fk, "F_stack", None)
        moving = fk.form_cols < fk.nx
        K = (ix(fk.form_cols), _f64(fk.form_vals), _i64(fk.form_id), _f64(fk.form_const), ix(sp_func),
             ix(sp_src), ix(np.stack(fk.F) if F is None else F), _f64(fk.coef), _i64(fk.term_row), int(fk.rows.size),
             ix(fk.e_q), _f64(fk.e_u), ix(e_fac), ix(e_dense), bool(fk.polynomial),
             ix(fk.form_id[moving]), ix(fk.form_cols[moving]), _f64(fk.form_vals[moving]))
        if index is None:
            fk._compiled_arrays = K
    return K


def run_gn(problem, x: np.ndarray, *, max_iter: int, line_search_points: int, cost_tol: float,
           ftol: float | None, xtol: float | None, cap: float):
    """The compiled Gauss-Newton from the projected start ``x``: (x, status, message, iterations,
    trace, stop) as gauss_newton's newton() would return them, or None when the compiled solve
    raised (numba's LU on an exactly singular matrix): the caller then runs numpy."""
    out = loop(problem, arrays(problem.kernel), x, trial_fractions(line_search_points), max_iter=max_iter,
               cost_tol=cost_tol, ftol=ftol, xtol=xtol, cap=cap)
    if out is None:
        return None
    xf, status, text, reason, it, X, Fs = out
    return xf, status, text, it, Trace(x=list(X), cost=Fs.tolist(), stack=X), reason


def trial_fractions(line_search_points: int) -> np.ndarray:
    """The line search's t = k/n, one read-only array per n."""
    n = max(int(line_search_points), 1)
    ts = _TS.get(n)
    if ts is None:
        ts = _TS[n] = np.arange(1, n + 1) / n
    return ts


def loop(problem, K: tuple, x: np.ndarray, ts: np.ndarray, *, max_iter: int, cost_tol: float,
         ftol: float | None, xtol: float | None, cap: float):
    """:func:`run_gn`'s one compiled call on ``K`` (:func:`arrays` of the problem's kernel) and
    ``ts`` (:func:`trial_fractions`): (x, status, message, stop, iterations, the iterates stacked,
    their ΦᵀΦ), or None when the compiled solve raised."""
    k = _state["module"]
    args = loop_args(problem, K, ts, max_iter=max_iter, cost_tol=cost_tol, ftol=ftol, xtol=xtol, cap=cap)
    try:  # the kernel tests the bounds itself (a finite one: no expansion in t, projection)
        xf, r, f, it, code, val, X, Fs, nt = k.gn_loop(np.ascontiguousarray(x, float), *args)
    except Exception:
        return None
    return (xf, *stop_of(code, it, max_iter, f, val), it, X[:nt], Fs[:nt])


def loop_args(problem, K: tuple, ts: np.ndarray, *, max_iter: int, cost_tol: float, ftol: float | None,
              xtol: float | None, cap: float) -> tuple:
    """``gn_loop``'s arguments after the start, in its types (a missing ftol/xtol is -1; the
    regularisation floor 1e-12): :func:`loop` builds them per call, the lean path once."""
    return (K, np.ascontiguousarray(problem.consts, float), np.asarray(problem.lower, float),
            np.asarray(problem.upper, float), ts, K[14], float(cost_tol), int(max_iter),
            -1.0 if ftol is None else float(ftol), -1.0 if xtol is None else float(xtol), float(cap), 1e-12)


def stop_of(code: int, it: int, max_iter: int, f: float, val: float) -> tuple[int, str, str]:
    """(status, message, stop reason) of the loop's stop ``code`` (newton()'s words)."""
    reason = _STOPS[code]
    return STATUS.get(reason, -1), stop_message(code, it, max_iter, f, val), reason


def stop_head(code: int) -> tuple[int, str]:
    """(status, stop reason) of the loop's stop ``code``: :func:`stop_of` without its sentence."""
    reason = _STOPS[code]
    return STATUS.get(reason, -1), reason


def stop_message(code: int, it: int, max_iter: int, f: float, val: float) -> str:
    """The sentence of the loop's stop ``code`` (newton()'s words): :func:`stop_of`'s message."""
    k = _state["module"]
    reason = _STOPS[code]
    if code == k.STATIONARY:
        return stop_text(MESSAGES, reason, it, max_iter, f, None, detail="", ratio=val)
    if code == k.SMALL_STEP:
        return stop_text(MESSAGES, reason, it, max_iter, f, None, detail="", step=val)
    return stop_text(MESSAGES, reason, it, max_iter, f, MESSAGES["start"] if code == k.DIVERGED_START
                     else None, detail=_DETAIL.get(code, ""))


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
