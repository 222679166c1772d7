"""The one Newton / Gauss-Newton iteration: every Newton-type loop of synth runs through here.

:func:`newton` evaluates the residual, asks a *step rule* for a step, optionally caps it, lets a
*search* (line search, damping acceptance, branch check) turn it into the next iterate, and decides
when to stop. The stopping rules live only in :func:`newton` (and, for many independent points at
once, :func:`newton_batch`, which applies the root-finding ones per point):

* ``diverged``   — the start's measure, a step or an accepted iterate's measure is not finite;
* ``solved``     — measure(r) ≤ ``tol`` (once ``min_iter`` steps are made);
* ``stationary`` — the step's predicted decrease ≤ ``ftol`` × measure (a least-squares minimum);
* ``small_step`` — ‖Δx‖ ≤ ``xtol`` (``xtol`` + ‖x‖) after an accepted step (≤ ``xtol`` · ``xref``
  when the caller gives the problem's size ``xref``);
* ``stagnation`` — an accepted step decreased the measure by a relative ``stall`` or less;
* ``singular``   — the step rule raised :class:`numpy.linalg.LinAlgError`;
* ``max_iter``   — ``max_iter`` steps made (the iterate after the last one is still tested);
* a search's own :class:`Stop` (``line_search_failed``, ``damping_limit``, ...).

A step rule is ``step(x, r) -> (dx, pred)``: the step and the decrease of the measure its linear
model predicts (``None``: no stationarity test). A rule whose step costs more than its prediction
(Levenberg-Marquardt's damped solve after the Gauss-Newton test) may return ``dx`` as a function
of nothing, called only once the stationarity test has passed. A search is
``search(x, r, f, dx) -> (x, r, f)`` (accepted), ``None`` (refused: the iteration counts, x stays;
the rule adapts, e.g. its damping) or a :class:`Stop`. Without one the full step is taken.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


def max_abs(r: np.ndarray) -> float:
    """max |rᵢ| (0 for no rows): the measure of a root-finding Newton iteration."""
    return float(np.abs(r).max()) if r.size else 0.0


def sum_squares(r: np.ndarray) -> float:
    """ΦᵀΦ = rᵀr: the measure of a least-squares (Gauss-Newton) iteration."""
    return float(r @ r)


def norm2(v: np.ndarray) -> float:
    """‖v‖₂ as numpy.linalg.norm computes it for a real vector (√(v·v)), without its dispatch."""
    return math.sqrt(float(v @ v))


def norm_inf(v: np.ndarray) -> float:
    """max |vᵢ| (0 for an empty vector): the step size of the motion method's xtol test."""
    return float(np.abs(v).max()) if v.size else 0.0


#: status codes of :class:`synth.solvers.result.RawResult` by stop reason (others: -1, failed)
STATUS = {"max_iter": 0, "solved": 1, "stationary": 2, "small_step": 3}

#: the message of each stop; a caller may replace any (``messages``). Fields: it, max_iter,
#: detail (the exception's or the search's text), ratio, step, measure. A stop not named here
#: (diverged, a search's) reads "iteration {it}: {detail}"
MESSAGES = {
    "solved": "ΦᵀΦ ≤ cost_tol",
    "max_iter": "not converged in {max_iter} iterations",
    "stationary": "stationary: Gauss-Newton step predicts a relative decrease of {ratio:.2g}",
    "small_step": "step {step:.2g} below xtol",
    "stagnation": "stagnation: the measure decreased by a relative {ratio:.2g}",
    "start": "ΦᵀΦ = {measure} at the start",  # diverged at iteration 0
}


@dataclass
class Stop:
    """A search's (or a rule's) reason to end the iteration, and its text."""

    reason: str
    detail: str = ""


@dataclass
class NewtonResult:
    """Where :func:`newton` stopped: the iterate, its residual and measure, the steps made."""

    x: np.ndarray
    r: np.ndarray
    measure: float
    iterations: int
    stop: str
    message: str

    @property
    def solved(self) -> bool:
        return self.stop == "solved"

    @property
    def status(self) -> int:
        """The code :class:`synth.solvers.result.RawResult` carries for this stop."""
        return STATUS.get(self.stop, -1)


def stop_text(msgs: dict[str, str], reason: str, it: int, max_iter: int, measure: float,
              template: str | None = None, **fields: Any) -> str:
    """The message of a stop (:data:`MESSAGES`; the compiled twin of the Gauss-Newton loop,
    :mod:`synth.solvers.compiled`, words its stops through here too)."""
    text = template or msgs.get(reason, "iteration {it}: {detail}")
    return text.format(it=it, max_iter=max_iter, measure=measure, **fields)


def _full_step(residual: Callable, measure: Callable) -> Callable:
    def search(x: np.ndarray, r: np.ndarray, f: float, dx: np.ndarray):
        xt = x + dx
        rt = residual(xt)
        return xt, rt, measure(rt)
    return search


def newton(residual: Callable[[np.ndarray], np.ndarray], x0: np.ndarray,
           step: Callable[[np.ndarray, np.ndarray], tuple[Any, float | None]], *,
           search: Callable | None = None, measure: Callable[[np.ndarray], float] = max_abs,
           tol: float = 0.0, max_iter: int = 30, min_iter: int = 0, ftol: float | None = None,
           xtol: float | None = None, xnorm: Callable[[np.ndarray], float] = norm2, xref: float | None = None,
           stall: float | None = None, cap: float = math.inf, r0: np.ndarray | None = None,
           record: Callable[[np.ndarray, float], None] | None = None,
           messages: dict[str, str] | None = None) -> NewtonResult:
    """Iterate ``step`` (and ``search``) from ``x0`` until a stopping rule of this module holds.

    ``r0``: the residual at ``x0`` when the caller has it. ``record(x, f)``: called at the start
    and at every accepted iterate (a method's trace). ``cap``: the largest ‖Δx‖₂ taken (a longer
    step is scaled down, in place). ``tol`` 0 with no other rule: exactly ``max_iter`` steps."""
    msgs = MESSAGES if messages is None else {**MESSAGES, **messages}
    search = search or _full_step(residual, measure)
    x = x0
    r = residual(x) if r0 is None else r0
    f = measure(r)
    if record is not None:
        record(x, f)

    def end(reason: str, it: int, template: str | None = None, **fields: Any) -> NewtonResult:
        return NewtonResult(x, r, f, it, reason, stop_text(msgs, reason, it, max_iter, f, template, **fields))

    if not math.isfinite(f):
        return end("diverged", 0, msgs["start"])
    for it in range(1, max_iter + 2):
        if f <= tol and it > min_iter:
            return end("solved", it - 1)
        if it > max_iter:
            break
        try:
            dx, pred = step(x, r)
            if pred is not None and ftol is not None and pred <= ftol * f:
                return end("stationary", it - 1, ratio=pred / f if f else 0.0)
            if callable(dx):
                dx = dx()
        except np.linalg.LinAlgError as e:
            return end("singular", it, detail=str(e))
        if not np.all(np.isfinite(dx)):
            return end("diverged", it, detail="the step is not finite")
        if cap < math.inf:
            n = norm2(dx)
            if n > cap:
                dx *= cap / n
        trial = search(x, r, f, dx)
        if trial is None:           # refused: the rule has adapted (damping); x stays
            continue
        if isinstance(trial, Stop):
            return end(trial.reason, it, detail=trial.detail)
        x_old, f_old = x, f
        x, r, f = trial
        if record is not None:
            record(x, f)
        if not math.isfinite(f):
            return end("diverged", it, detail="the residual is not finite")
        if xtol is not None:
            size = xnorm(x - x_old)
            if size <= xtol * (xtol + xnorm(x) if xref is None else xref):
                return end("small_step", it, step=size)
        if stall is not None:
            rel = (f_old - f) / max(f_old, 1e-300)
            if rel <= stall:
                return end("stagnation", it, ratio=rel)
    return end("max_iter", max_iter)


def _row_max_abs(R: np.ndarray) -> np.ndarray:
    return np.abs(R).max(axis=1) if R.shape[1] else np.zeros(R.shape[0])


def newton_batch(residuals: Callable[[np.ndarray], np.ndarray],
                 step: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                 X: np.ndarray, *, tol: float, max_iter: int, n: int | None = None, extra: int = 0,
                 xtol: float | None = None, max_step: float | None = None, together: bool = False,
                 measure: Callable[[np.ndarray], np.ndarray] = _row_max_abs) -> tuple[np.ndarray, np.ndarray]:
    """:func:`newton` for many independent points at once, vectorised: the rows of ``X``, whose
    first ``n`` columns (all by default) are the unknowns, updated in place (the rest: constants
    the callbacks read along). Only the unfinished points are evaluated and stepped:
    ``residuals(idx) -> R`` for the rows ``idx`` of ``X`` as they are, ``step(idx, R, measure per
    row) -> ΔX (len(idx), n)``.

    The root-finding rules of :func:`newton`, per point: solved when ``measure`` (max |r| by
    default) ≤ ``tol``; diverged when its residual or a step is not finite, or a step is longer
    (‖Δx‖₂) than ``max_step`` (it runs away: not taken); at most ``max_iter`` steps. ``extra``:
    steps still taken by a point once solved (a batch starts farther away than a sequential
    corrector and would stop just below ``tol``; one more step puts it at round-off), ended early
    by a step at round-off, |Δx|∞ ≤ ``xtol`` (1 + |x|∞), when ``xtol`` is given (then without
    evaluating r). ``together``: the points end on one iteration, when every one still running is
    solved (until then the solved ones keep stepping: a set of points placed as one).
    Returns (solved (T,), the measure at the returned X (T,))."""
    T, n = X.shape[0], X.shape[1] if n is None else n
    ok = np.zeros(T, bool)
    diverged = np.zeros(T, bool)
    rmax = np.full(T, np.inf)
    active = np.arange(T)
    more = np.zeros(T, int)  # extra steps still owed to a solved point
    for k in range(max_iter + extra + 1):
        R = residuals(active)
        rm = measure(R)
        rmax[active] = rm
        conv = rm <= tol
        ok[active[conv]] = True
        finite = np.isfinite(rm)
        diverged[active[~finite]] = True
        finish = conv & (more[active] >= extra)
        if together and not conv[finite].all():
            finish[:] = False
        keep = finite & ~finish
        more[active[conv]] += 1
        if k == max_iter + extra or not keep.any():
            break
        if not keep.all():
            active, R, rm, conv = active[keep], R[keep], rm[keep], conv[keep]
        dX = step(active, R, rm)
        if max_step is not None:
            away = np.linalg.norm(dX, axis=1) > max_step
            diverged[active[away]] = True
            active, dX, conv = active[~away], dX[~away], conv[~away]
        if active.size == T:  # the common case: no scatter, no gather
            X[:, :n] += dX
            x = X[:, :n]
        else:
            X[active, :n] += dX
            x = X[active, :n]
        done = ~np.all(np.isfinite(x), axis=1)
        diverged[active[done]] = True
        if xtol is not None:  # solved and at round-off: done, without another evaluation
            done |= conv & (np.abs(dX).max(axis=1) <= xtol * (1.0 + np.abs(x).max(axis=1)))
        active = active[~done]
        if not active.size:
            break
    return ok & ~diverged, rmax
