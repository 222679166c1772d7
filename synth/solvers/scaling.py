"""Synthesis in nondimensional form: the same answer whatever the size or the unit of a mechanism.

Why. A residual row has a length dimension k (its kind's ``row_powers()``): distance rows are
length², dot / cross rows length^(segments), positions length, angle2d and unit rows
dimensionless. Solved as written, a four-bar of 700 m (a 0.7 m one ×1000, in metres) weighs its
distance rows 10⁶ times more than its angle rows and its Jacobian columns of lengths 10³ times more
than those of angles: Gauss-Newton, Levenberg-Marquardt and trf then take different paths, their
rank tests (relative to the largest singular value) see spurious rank loss, and a least-squares
compromise between rows of different k moves with the unit. Nothing about the mechanism changed.

The scaling. Every synthesis by :func:`synth.synthesis.synthesize` with gn, lm or trf is solved on a
*scaled copy* of the model, in which every length is divided by the **characteristic length**

    L = diagonal of the bounding box of every point (fixed, moving, prescribed; not the unit
        vectors) at its initial value, over all precision points (a fixed coordinate that is a
        design variable counts with its start value); L = 1 when the points coincide.

Dividing each length by L divides each row of length power k by L^k (the rows are homogeneous
polynomials of their lengths), so the scaled problem is the nondimensional one: distance, angle
and position rows are comparable, and a mechanism scaled by any factor, or written in mm instead
of m, gives the same scaled problem to rounding, hence the same iterates, the same iteration
count and the same verdicts with every method. Row weights are kept as written (they are the
spec's own relative importances, now of dimensionless rows). Solver tolerances (``cost_tol``,
``ftol``, ``xtol``) apply to the nondimensional problem, which is what makes them scale-free.

What is scaled (each kind's ``field_powers``, read by :class:`synth.spec.units.Scaler` as the mm → m
conversion reads them):
point coordinates (power 1; unit vectors 0); every scalar field of every kind to its length
power (distance and angle2d lengths 1; local2d ξ η 0, they are in units of the axis length;
dot / triple / cross2d / coordinate / position / linedet values the row's power; lincomb
coefficients the point's power less their basis operand's; anchor references the power of what
they anchor; angles 0, never scaled); target tolerances (degrees stay degrees); a design
variable's value, bounds and held value to the power of the fields that use it; the length
options of ``[drive]``, ``[analysis]``, ``[wheel]``, ``[validate]``.

What comes back. The solver's iterate is mapped back slot by slot (a point coordinate × L, a
design variable × L^p) and the result is then built on the model as written: design,
coordinates, per-constraint residuals, objective (ΦᵀΦ of the model as written, also along the
history), targets in their own units and the verdict (which is scale-free: tol · size^k). The
rank report is the scaled problem's: its singular-value threshold (1e-9 × the largest) is only
meaningful when the columns are comparable.

Rounding of the start. The same mechanism in mm and in m (or ×1000) gives scaled numbers that
differ in their last bit or two (x·10⁻³ / L is not bitwise x / L); trf's stopping tests (ftol,
xtol at 1e-14) on a least-squares minimum's slow tail amplify such differences into different
iteration counts. The *start* (moving coordinates, free design variables' initial values) is
therefore rounded to :data:`SIGNIFICANT_BITS` (36) significant bits (a relative change below
1.5e-11 of where the search begins, which no verdict depends on). The constants (fixed and
prescribed coordinates, lengths, targets, bounds, held values) are scaled exactly: they define
the problem, and rounding them would leave residuals of 1e-11 relative in the model as written.

Which models. Every spec, with a length unit or without one (the paper's examples, in the
paper's own numbers, are scaled too: a unitless four-bar ×1000 is then the same problem, which
solved as written it was not: trf stopped at a = 572 instead of 693.3, gn and lm did not converge;
tests/test_units.py). Scaling moves the paper's exact designs at the rounding level (wiper: L12 =
36 exactly instead of 35.99999999999922, an equally exact solution; Example 1 takes 26
Gauss-Newton iterations instead of 22, design within 2e-12). What it does change is the balance
of rows of different length powers, which is the point: a soft ``anchor`` (length¹) against
distance rows (length²) weighs L times more than it did unscaled, so a unitless spec tuned on
unscaled rows divides its anchor weights by L (examples/fourbar_path_free_pivots.toml: 1e-4 →
5e-6, the same design). :data:`UNITLESS` False restores the unscaled solve of unitless specs.

Not scaled: a model whose design variables are used with two different length powers (not a
dimensionally consistent spec: nothing to scale it by) is solved as written; so is the motion
strategy (method ``"motion"``), whose stages and motion check are solved in the model's own units.
:data:`ENABLED` switches the scaling off (tests use it to show what it changes).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.errors import SpecError
from ..core.model import Model
from ..core.problem import Problem
from ..core.reuse import compile_model
from ..spec.units import Scaler, converted_last
from . import compiled, history
from .common import project
from .front import (
    _canonical_signs,
    _consts,
    _options_for,
    _plan,
    _squared_only,
    check_method,
    finish,
    finish_compiled,
    kernels,
    result_of,
    run,
    solve,
)
from .newton import norm2
from .outcome import DEFAULT_TOL
from .result import Deferred, SynthesisResult, rank_report
from .verdict import flat_errors

#: False: solve every model as written (the behaviour before this module)
ENABLED = True
#: True: scale unitless specs too; False: solve them as written ("Which models" above)
UNITLESS = True
#: significant bits of every scaled number (the rest rounded off; see the module docstring)
SIGNIFICANT_BITS = 36


@dataclass
class Scaled:
    """A model in characteristic units: ``model`` is the original with every length ÷ ``length``;
    ``design_power`` the length power of each design variable."""

    length: float
    model: Model
    design_power: dict[str, int]

    def x_factor(self, problem: Any) -> np.ndarray:
        """Per unknown of ``problem`` (compiled from :attr:`model`): the factor from characteristic
        units back to the model's own (L for a point coordinate, L^p for a design variable).
        Structure and L only: kept for the last problem asked (a repeated solve reuses it)."""
        kept = getattr(self, "_x_factor", None)
        if kept is not None and kept[0] is problem:
            return kept[1]
        f = np.ones(problem.nx)
        lay = problem.layout
        for name, e in self.model.entities.items():
            if e.kind == "moving" and not e.vector:
                f[lay.entity_index[name].ravel()] = self.length
        for name, i in lay.design_index.items():
            p = self.design_power.get(name, 0)
            if i < problem.nx and p:
                f[i] = self.length ** p
        f.flags.writeable = False  # shared by every solve of the problem
        self._x_factor = (problem, f)
        return f


def characteristic_length(model: Model) -> float:
    """Bounding-box diagonal of every point of ``model`` at its initial value, over all precision
    points (1 when there is none or they coincide)."""
    pts: list[np.ndarray] = []
    for e in model.entities.values():
        if e.vector:
            continue
        if e.kind == "fixed":
            vals = [model.design[c].value if isinstance(c, str) and c in model.design else c
                    for c in (e.value or [])]
            if all(isinstance(v, (int, float)) for v in vals):
                pts.append(np.asarray(vals, float)[None, :])
        elif e.initial:
            pts.append(np.asarray(list(e.initial.values()), float))
    if not pts:
        return 1.0
    a = np.concatenate(pts)
    d = float(np.linalg.norm(a.max(axis=0) - a.min(axis=0)))
    return d if d > 0 and math.isfinite(d) else 1.0


def scale_model(model: Model, s: float) -> tuple[Model, dict[str, int]]:
    """A copy of ``model`` with every length multiplied by ``s`` (see the module docstring for
    the fields); also the length power of each design variable. Raises SpecError when a design
    variable is used with two powers."""
    m = model.copy()
    sc = Scaler(s, m.design, [n for n, e in m.entities.items() if e.vector])
    # the start is rounded (see the module docstring); the constants, which define the problem, not
    start = Scaler(s, m.design, (), bits=SIGNIFICANT_BITS)
    for name, e in m.entities.items():
        where = f"{'vectors' if e.vector else 'points'}.{name}"
        p = 0 if e.vector else 1
        if e.kind == "fixed":
            e.value = sc.value(list(e.value or []), p, f"{where}.fixed")  # also notes design variables
        elif p:
            e.initial = {k: (start if e.kind == "moving" else sc).value(np.asarray(v, float), 1, where)
                         for k, v in e.initial.items()}
    # anchors last: an anchored design variable's power comes from the constraints that use it
    order = sorted(range(len(m.constraints)), key=lambda i: converted_last(m.constraints[i].kind))
    for i in order:
        d = m.constraints[i]
        d.tolerance = sc.constraint(d.kind, d.fields, f"constraint[{i}]", d.tolerance)
    powers = {name: sc.power_of(name) for name in m.design}
    for name, dv in m.design.items():
        p = powers[name]
        dv.value = (sc if dv.fixed else start).value(dv.value, p, f"design.{name}")
        dv.lower, dv.upper = (sc.value(v, p, f"design.{name}") if math.isfinite(v) else v
                              for v in (dv.lower, dv.upper))
    sc.sections(m.meta)
    m.meta["characteristic_length"] = 1.0 / s
    return m, powers


def scaled(model: Model) -> Scaled | None:
    """``model`` in characteristic units, or None when it is not scaled (switched off, a unitless
    spec while :data:`UNITLESS` is False, L = 1, or a design variable with two length powers)."""
    if not ENABLED or not (UNITLESS or model.meta.get("spec_units")):
        return None
    L = characteristic_length(model)
    if L == 1.0:
        return None
    try:
        m, powers = scale_model(model, 1.0 / L)
    except SpecError:  # dimensionally inconsistent: there is no one length to divide by
        return None
    return Scaled(L, m, powers)


def _scaled_problem(model: Model, problem: Problem | None) -> tuple[Scaled | None, Problem | None]:
    """The scaled model and its compiled problem. Kept on ``problem`` when one is given, so a
    synthesis of an already compiled problem scales and compiles nothing again; otherwise compiled
    through the set-up reuse of :mod:`synth.core.reuse` (the same numbers as a fresh compile)."""
    kept = getattr(problem, "_scaled", None) if problem is not None else None
    if kept is None or kept[0] is not model:  # kept for this model only
        sc = scaled(model)
        # the given problem's fusing choice carries over (Problem(fuse=False) stays unfused)
        fuse = problem.fuse if problem is not None else None
        kept = (model, sc, compile_model(sc.model, fuse=fuse) if sc is not None else None)
        if problem is not None:
            problem._scaled = kept
    return kept[1], kept[2]


def solve_model(model: Model, method: str = "gn", goal: str = "exact", tol: float = DEFAULT_TOL,
                problem: Problem | None = None, keep_lean: list | None = None, **options: Any) -> SynthesisResult:
    """Compile ``model`` and solve it with ``method`` in characteristic units; the result is in the
    model's own units (see the module docstring). ``problem``: ``model`` already compiled (reused
    for the unscaled solve and for judging the answer). ``options`` go to the method.
    ``keep_lean``: a list whose last item receives the :class:`Lean` path of this call (None when
    the call does not take it; False after the first such call), for the caller to keep
    (:func:`synth.synthesis.synthesize` keeps it with the call's resolved options)."""
    sc, ps = _scaled_problem(model, problem)
    if sc is None:
        return solve(problem or compile_model(model), method=method, goal=goal, tol=tol, **options)
    check_method(method, goal)
    keep = history.check_keep(options.pop("keep_history", "auto"))
    raw = run(ps, ps.x0, method, options, goal)
    f = sc.x_factor(ps)
    xs = _canonical_signs(ps, raw.x)
    po = problem or compile_model(model)
    if raw.kernel == "compiled":  # the verdict's numbers from one compiled pass, when it takes po
        res = finish_compiled(po, ps, raw, xs, f, goal, tol, keep)
        if res is not None:
            if keep_lean is not None and problem is not None:  # built on the second such call:
                # a problem solved once (explore's starts) does not pay for it
                keep_lean[-1] = False if keep_lean[-1] is None else Lean.of(problem, ps, f, method, goal, tol,
                                                                            options, keep)
            return res
    return finish_numpy(po, ps, raw, xs, f, goal, tol, keep)


def finish_numpy(po: Problem, ps: Problem, raw: Any, xs: np.ndarray, f: np.ndarray, goal: str,
                 tol: float, keep_history: str = "auto") -> SynthesisResult:
    """The result of ``raw`` (a solve of ``ps``, ``po``'s model in characteristic units; ``xs``
    its iterate with canonical signs, ``f`` the factor back) on ``po``, by numpy: the rank report
    on ``ps``, the history and everything else on the model as written. ``raw`` is changed (its
    iterates into the model's units, and beyond the history's budget only the ones kept)."""
    n = len(raw.trace.x)
    if history.drops(po, n, keep_history):
        _history_by_row(po, raw, f)  # no stack of every iterate, nor of their residuals
    else:
        # the history in the model's units: one product of the stacked iterates (the numbers of
        # x_t * f, each a row of its own array)
        X = np.array(raw.trace.x, float).reshape(n, f.size) * f
        raw.trace.x = list(X)
        # ΦᵀΦ of the model as written along the history, once: one batched evaluation (row t is
        # residual(x_t) bit for bit), each summed as cost() does
        costs = compiled.history_costs(po, raw.trace.x) if getattr(raw, "kernel", "") == "compiled" else None
        if costs is None:
            R = po.residuals(X) if raw.trace.x else np.zeros((0, po.m))
            costs = [float(c @ c) for c in map(np.copy, R)]  # a fresh row: the same dot as cost()
        raw.trace.cost = costs
        del X
    rank = rank_report(ps, xs)
    raw.x = xs * f
    return finish(po, po.x0, raw, goal, tol, rank, keep_history)


def _history_by_row(po: Problem, raw: Any, f: np.ndarray) -> None:
    """:func:`finish_numpy`'s history beyond its budget, one iterate at a time: x_t * f (the
    numbers of the stacked product), its ΦᵀΦ on the model as written (``residual(x_t)``: the row
    the batched evaluation gives, summed as cost() does), the design of each, the first and last
    whole (:class:`synth.solvers.history.PartialHistory`); each iterate is dropped once read."""
    xs, costs, design, ends = raw.trace.x, [], [], []
    n = len(xs)
    for t in range(n):
        x = np.asarray(xs[t], float) * f
        xs[t] = None
        r = po.residual(x)
        costs.append(float(r @ r))
        design.append(po.design_values(x))
        if t in (0, n - 1):
            ends.append(x)
    raw.trace.x = history.PartialHistory(ends[0], ends[-1], design, n * po.nx * 8, history.BUDGET)
    raw.trace.stack = None
    raw.trace.cost = costs


class Lean:
    """One compiled problem's repeated Gauss-Newton synthesis with one set of options, everything
    that does not depend on the iterate prepared once (issue 28: a small problem's call was ~70 %
    Python around its two compiled calls): the options resolved into the loop's arguments, the
    kernel arrays, the trial fractions, the scaled problem and its factor back, the verdict's plan
    and its compiled pass, the eligibility of both problems decided. A call is then the loop's
    compiled call, which also makes the canonical signs and the verdict's numbers that need no
    error vector (:func:`synth.solvers._verdict_kernels.solve_post`), the errors, their judge
    (:func:`synth.solvers._verdict_kernels.judge`) and the result
    (:func:`synth.solvers.front.result_of`, its presentation, its rank report and its stop's
    sentence deferred): the same numbers as
    the full path (tests/test_lean.py), which it leaves to whenever the kernel is not selected for
    the call (``NATSYNTH_KERNEL`` read each call) or the loop raises. Read-only once built: threads
    solving the same problem share it (the loop allocates its work arrays per call)."""

    __slots__ = ("problem", "ps", "po", "f", "K", "ts", "vk", "plan", "kernel", "step_fraction", "max_iter",
                 "cost_tol", "ftol", "xtol", "goal", "tol", "start", "signs", "args", "pix", "judge", "keep", "full")

    @classmethod
    def of(cls, problem: Problem, ps: Problem, f: np.ndarray, method: str, goal: str, tol: float,
           options: dict[str, Any], keep_history: str = "auto") -> Lean | None:
        """The lean path of a call that the full path just solved with the compiled loop and
        finished with the compiled verdict pass, or None when such a call may take another road
        (another method; a least-squares goal, which may split the rows; the kernel not loaded)."""
        from .gauss_newton import gauss_newton

        if method != "gn" or goal != "exact" or kernels() is None or not compiled.eligible(ps):
            return None
        kw = {k: p.default for k, p in _gn_parameters(gauss_newton).items()}
        kw.update(_options_for(method, options))
        if kw["kernel"] not in (None, "compiled", "auto"):
            return None
        self = cls()
        self.problem, self.ps, self.po, self.f = problem, ps, problem, f
        self.K, self.vk, self.plan = compiled.arrays(ps.kernel), kernels(), _plan(problem)
        self.ts = compiled.trial_fractions(kw["line_search_points"])
        self.kernel, self.step_fraction, self.max_iter = kw["kernel"], kw["step_fraction"], kw["max_iter"]
        self.cost_tol, self.ftol, self.xtol = kw["cost_tol"], kw["ftol"], kw["xtol"]
        self.goal, self.tol, self.start, self.keep = goal, tol, None, keep_history
        self.full = history.full_rows(problem.nx, keep_history)  # the history kept as a list up to this length
        # the design variables _canonical_signs may flip, of each problem (structure)
        self.signs = tuple(np.array(_squared_only(q), np.int64) for q in (ps, problem))
        plan = self.plan
        self.pix = plan.point_ix
        self.judge = (plan.powers, plan.power_of, plan.hard, plan.joint, float(tol), plan.t_el, plan.t_ptr)
        return self

    def _start(self, ps: Problem) -> tuple:
        """(the loop's arguments but the start's, gauss_newton's projected start and its step cap),
        kept while the scaled problem's start, bounds and constants are the arrays they were."""
        kept = self.start
        if kept is None or kept[0] is not ps.x0 or kept[1] is not ps.lower or kept[2] is not ps.upper \
                or kept[3] is not ps.consts:
            x = project(np.asarray(ps.x0, float), ps.lower, ps.upper)
            cap = self.step_fraction * max(norm2(x), 1e-300) if self.step_fraction else np.inf
            args = compiled.loop_args(ps, self.K, self.ts, max_iter=self.max_iter, cost_tol=self.cost_tol,
                                      ftol=self.ftol, xtol=self.xtol, cap=cap)
            kept = self.start = (ps.x0, ps.lower, ps.upper, ps.consts, np.ascontiguousarray(x, float), args)
        return kept

    def __call__(self, problem: Problem) -> SynthesisResult | None:
        """The synthesis of ``problem`` (the one this was built on), or None: take the full path."""
        ps, po = self.ps, self.po
        kept = getattr(problem, "_scaled", None)
        if problem is not self.problem or kept is None or kept[2] is not ps or not self._selected():
            return None
        start = self._start(ps)
        co = _consts(po)
        vk = self.vk
        try:  # one compiled call: the loop (its arguments prepared once), the signs, J, the costs, size
            it, code, val, fc, xs, x, X, J, proven, costs, size = vk.solve_post(
                start[4], *start[5], *self.signs, np.asarray(po.lower, float), np.asarray(po.upper, float),
                self.f, co, self.pix)
            errs = flat_errors(po, x)
            numbers = (J, proven, costs, size, *vk.judge(errs[0], size, *self.judge))
        except Exception:  # the full path, which says what it was (or answers by numpy)
            return None
        status, reason = compiled.stop_head(code)
        max_iter = self.max_iter
        message = Deferred(lambda: compiled.stop_message(code, it, max_iter, fc, val))
        return result_of(po, ps, self.plan, (status, message, "gn", it, reason), X, x, errs, numbers,
                         self.goal, self.tol, self.keep, self.full)

    def _selected(self) -> bool:
        """Whether this call's kernel choice is the compiled loop (compiled.wanted(selected(...))
        without their calls where the answer is fixed: an explicit ``compiled`` once loaded, an
        ``auto`` the process decided for the kernel; ``NATSYNTH_KERNEL`` read every call)."""
        choice = self.kernel
        if choice is None:
            choice = os.environ.get("NATSYNTH_KERNEL", "numpy")
        return choice == "compiled" or (choice == "auto" and compiled._state["auto"] is True)


_GN_PARAMETERS: dict = {}


def _gn_parameters(fn) -> dict:
    """``fn``'s keyword parameters (inspect.signature once)."""
    if not _GN_PARAMETERS:
        import inspect

        _GN_PARAMETERS.update({k: p for k, p in inspect.signature(fn).parameters.items()
                               if p.kind is p.KEYWORD_ONLY})
    return _GN_PARAMETERS
