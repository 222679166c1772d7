# ruff: noqa: B023  (the timed closures are called at once inside measure(), in the loop body)
"""The strongest scipy baselines a user could write for a compiled natsynth problem.

Every baseline is ``scipy.optimize.least_squares`` on natsynth's own *vectorised* residual
(``problem.residual``, one NumPy call per constraint kind), with ``trf``, ``dogbox`` and ``lm``,
each with

* ``2-point``: dense finite differences,
* ``analytic dense``: natsynth's exact Jacobian as a dense array (``problem.jacobian_dense``),
  trust-region subproblem solved exactly (``tr_solver="exact"``),
* ``analytic sparse``: the exact Jacobian as CSR (``problem.jacobian``), ``tr_solver="lsmr"``
  (trf and dogbox; lm is dense only).

A baseline **converged** when its ΦᵀΦ ≤ :data:`CONVERGED_COST` and, when the problem has at least
as many equations as unknowns (a unique solution is expected), its design matches natsynth's to
:data:`SAME_DESIGN` (lengths as |L|: they appear squared). On an underdetermined problem (the
paper five-link, 57 × 64) the designs legitimately differ; the difference is reported, not used.
Only converged baselines enter a ratio.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: ΦᵀΦ a baseline must reach to count as converged (natsynth's paper examples reach 1e-24..1e-29)
CONVERGED_COST = 1e-16
#: max |Δ design| between a converged baseline and natsynth on a problem with m ≥ n
SAME_DESIGN = 1e-6
TOL = 1e-12


def variants(problem) -> list[tuple[str, str, dict[str, Any]]]:
    """(method, Jacobian label, least_squares keywords) of every baseline that applies."""
    out = []
    m, n = problem.m, problem.nx
    for method in ("trf", "dogbox", "lm"):
        if method == "lm" and m < n:
            continue  # scipy's lm (MINPACK) refuses fewer residuals than unknowns
        out.append((method, "2-point", {"jac": "2-point"}))
        kw = {"jac": problem.jacobian_dense}
        if method != "lm":
            kw["tr_solver"] = "exact"
        out.append((method, "analytic dense", kw))
        if method != "lm":
            out.append((method, "analytic sparse", {"jac": problem.jacobian, "tr_solver": "lsmr"}))
    return out


def run_baselines(problem, natsynth_design: np.ndarray, measure, reps: int,
                  max_nfev: int = 2000) -> list[dict[str, Any]]:
    """Time every baseline of :func:`variants`; one dict per baseline (time, nfev, converged)."""
    from scipy.optimize import least_squares

    x0 = problem.x0.copy()
    nq = problem.layout.n_q
    determined = problem.m >= problem.nx
    rows = []
    for method, jlabel, kw in variants(problem):
        def run():
            return least_squares(problem.residual, x0, method=method, ftol=TOL, xtol=TOL, gtol=TOL,
                                 max_nfev=max_nfev, **kw)
        try:
            t, sol = measure(run, reps, warmup=0)
        except Exception as e:  # a baseline that raises is reported, never used
            rows.append({"method": method, "jac": jlabel, "error": f"{type(e).__name__}: {e}",
                         "converged": False})
            continue
        cost = float(sol.fun @ sol.fun)
        ddiff = float(np.max(np.abs(np.abs(sol.x[nq:]) - np.abs(natsynth_design)))) \
            if natsynth_design.size else 0.0
        converged = bool(np.isfinite(cost) and cost <= CONVERGED_COST
                         and (not determined or ddiff <= SAME_DESIGN))
        label = "converged" if converged else (
            "NOT CONVERGED" if not cost <= CONVERGED_COST else "other design")
        if converged and not determined:
            label = "converged (other design: underdetermined)"
        rows.append({"method": method, "jac": jlabel, "time": t, "nfev": int(sol.nfev),
                     "njev": None if sol.njev is None else int(sol.njev), "objective": cost,
                     "status": int(sol.status), "design_max_abs_diff": ddiff,
                     "converged": converged, "label": label})
    return rows


def best(rows: list[dict[str, Any]], analytic_only: bool = False,
         method: str | None = None) -> dict[str, Any] | None:
    """The fastest converged baseline (optionally only analytic-Jacobian ones, or one method)."""
    ok = [r for r in rows if r.get("converged") and (not analytic_only or r["jac"] != "2-point")
          and (method is None or r["method"] == method)]
    return min(ok, key=lambda r: r["time"]["median_s"]) if ok else None


def interleaved(fa, fb, pairs: int = 7) -> dict[str, float]:
    """Time ``fa`` and ``fb`` in turn (A B A B …) and return the median of the per-pair ratios
    B/A with both medians: on a shared, drifting machine a ratio of neighbouring runs holds
    where two separate medians do not."""
    import time

    fa(), fb()  # warm-up
    ta, tb, ratio = [], [], []
    for _ in range(pairs):
        t = time.perf_counter()
        fa()
        a = time.perf_counter() - t
        t = time.perf_counter()
        fb()
        b = time.perf_counter() - t
        ta.append(a)
        tb.append(b)
        ratio.append(b / a)
    return {"a_median_s": float(np.median(ta)), "b_median_s": float(np.median(tb)),
            "ratio_median": float(np.median(ratio)), "ratio_min": float(min(ratio)),
            "ratio_max": float(max(ratio)), "pairs": pairs}


def rerun(problem, row: dict[str, Any], max_nfev: int = 2000):
    """A callable that runs the baseline ``row`` (from :func:`run_baselines`) once more."""
    from scipy.optimize import least_squares

    kw = next(k for meth, jl, k in variants(problem) if meth == row["method"] and jl == row["jac"])
    x0 = problem.x0.copy()
    return lambda: least_squares(problem.residual, x0, method=row["method"], ftol=TOL, xtol=TOL,
                                 gtol=TOL, max_nfev=max_nfev, **kw)
