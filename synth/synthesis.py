"""The public synthesis front: :func:`synthesize` (a model, by the strategy its spec chooses) and
:func:`load_spec` (a spec file, with ``from =`` references synthesised).

This is the top of ``synth``: it composes the least-squares front (:mod:`synth.solvers.front`,
with its characteristic-unit scaling), the motion strategy (:mod:`synth.strategies.motion`) and the
suspension's motion check (:mod:`synth.suspension.motion_check`), which the strategy takes as an
argument. Nothing below imports this module.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .core.errors import SpecError
from .core.model import Model, model_arg
from .core.problem import Problem
from .solvers import METHODS
from .solvers.result import SynthesisResult
from .spec import load as _load


def load_spec(path: str | Path) -> Model:
    """Build a :class:`Model` from a spec file (:func:`synth.spec.load.load_spec`); a design variable
    ``from = "other.toml"`` takes the value of ``other.toml``'s synthesis (each referenced spec
    synthesised once per load)."""
    return _load.load_spec(path, solve_stage=_stage_design)


def _stage_design(model: Model, spec: str) -> dict[str, float]:
    """The design of a stage a ``from`` names; SpecError when its synthesis is not solved."""
    res = synthesize(model)
    if not res.accepted:
        raise SpecError("from", f"synthesis of {spec} is not solved ({res.stop_reason}): {res.message}")
    return res.design


def synthesize(model: Model | Problem, method: str | None = None, **options: Any) -> SynthesisResult:
    """The one entry point: compile ``model`` and solve it with the strategy its spec chooses.

    ``method``: ``None`` takes ``[solver] method`` from the spec, else ``"motion"`` when the spec
    switches the motion strategy on (``[analysis] start = "kinematic"``, ``poses = "analysis"``,
    ``motion_check``, ``[solver] continuation``; see :mod:`synth.strategies.motion`), else ``"gn"``. A
    simultaneous method (gn, lm, trf) on a spec with motion switches, or ``"motion"`` on one
    without, is refused (it would silently drop sections of the spec). ``options`` override the
    spec's ``[solver]`` options. gn, lm and trf solve a spec with units in characteristic units
    (:mod:`synth.solvers.scaling`); the result is in the model's own units either way. ``model`` may be a
    compiled :class:`Problem` (``Problem.from_model(model)``) to solve it again without rebuilding it.
    """
    compiled = model if isinstance(model, Problem) else None
    if compiled is None:
        model_arg(model, "synthesize.model")
    model = compiled.model if compiled is not None else model
    chosen, opts, kept = _resolved(compiled, model, method, options)
    if chosen is None:  # the motion strategy
        from .strategies.motion import synthesize_on_motion

        return synthesize_on_motion(model, motion_check=motion_check, **opts)
    lean = kept[-1] if kept is not None else None
    if lean:  # this problem solved with these options twice before: its lean path
        res = lean(compiled)
        if res is not None:
            return res
    # solved in characteristic units (lengths ÷ the mechanism's size), answered in the model's own
    return _solve_model()(model, method=chosen, problem=compiled, keep_lean=kept, **opts)


def _solve_model():
    """:func:`synth.solvers.scaling.solve_model`, imported on the first synthesis (not by
    ``load_spec`` alone) and kept: an import statement per call costs its package look-up."""
    fn = _SOLVE_MODEL.get("fn")
    if fn is None:
        from .solvers.scaling import solve_model as fn

        _SOLVE_MODEL["fn"] = fn
    return fn


_SOLVE_MODEL: dict = {}


def _resolved(compiled: Problem | None, model: Model, method: str | None,
              options: dict[str, Any]) -> tuple[str | None, dict[str, Any], list | None]:
    """(the method, None for the motion strategy; the options it gets: the spec's ``[solver]``
    with the call's over them, checked; the kept entry of this resolution, whose last item is the
    call's lean path once one is built (:class:`synth.solvers.scaling.Lean`), or None). Depends
    only on the call and on the model's ``[solver]`` and ``[analysis]`` switches, so it is kept on
    an already compiled problem per call, and served again only while those sections are what
    they were (a changed option or section is resolved anew, with no lean path yet)."""
    try:  # 1, 1.0, True differ: the types are part of the key
        key = (method, tuple(options.items()), tuple(map(type, options.values())))
        hash(key)
    except TypeError:  # an unhashable option value: resolved every time (and refused below)
        key = None
    if compiled is not None and key is not None:
        seen = _sections(model)
        kept = getattr(compiled, "_synthesize_calls", None)
        hit = kept.get(key) if kept is not None else None
        if hit is not None and hit[0] is model and hit[1] == seen:
            return hit[2], hit[3], hit  # the kept options, not a copy: the callers unpack them (**)
    out = _resolve(model, method, options)
    if compiled is None or key is None:
        return out[0], out[1], None
    if kept is None or len(kept) > 64:
        kept = compiled._synthesize_calls = {}
    entry = kept[key] = [model, seen, out[0], dict(out[1]), None]
    return out[0], out[1], entry


def _sections(model: Model) -> tuple:
    """What :func:`_resolve` reads of the model, as a value to compare."""
    a = model.meta.get("analysis", {})
    return (repr(model.meta.get("solver", {})), a.get("start"), a.get("poses"), bool(a.get("motion_check")))


def _resolve(model: Model, method: str | None, options: dict[str, Any]) -> tuple[str | None, dict[str, Any]]:
    """:func:`_resolved` computed: the checks and the choice of :func:`synthesize`'s docstring."""
    from .spec.options import SOLVER_KEYS, solver_values
    from .strategies.motion import METHOD, switches

    # the API's options get the spec's checks (max_iter="10" was a TypeError deep in the solver)
    options = {**options, **solver_values({k: v for k, v in options.items() if k in SOLVER_KEYS},
                                          "synthesize.")}
    spec_opts = dict(model.meta.get("solver", {}))
    spec_opts.pop("continuation", None)
    where = "--method" if method is not None else "solver.method"
    chosen = method or spec_opts.pop("method", None)
    spec_opts.pop("method", None)
    on = switches(model)
    chosen = chosen or (METHOD if on else "gn")
    if chosen == METHOD:
        if not on:
            raise SpecError(where, "'motion' needs a motion-strategy switch ([analysis] start = "
                            "\"kinematic\", poses = \"analysis\", motion_check, or [solver] "
                            "continuation) and a coordinate drive")
        return None, {**spec_opts, **options}
    if chosen not in METHODS:
        raise SpecError(where, f"unknown method {chosen!r}; known: {', '.join([*METHODS, METHOD])}")
    if on:
        raise SpecError(where, f"{chosen!r} would ignore {', '.join(on)}: this spec is solved by the "
                        f"motion strategy (method \"motion\")")
    return chosen, {**spec_opts, **options}


def motion_check(model: Model, result: SynthesisResult, baseline: Model | None = None,
                 step: float | None = None) -> Any:
    """The motion strategy's check (``[analysis] motion_check``): the suspension's sweep of the
    synthesised design (:func:`synth.suspension.motion_check.motion_check`), imported when it runs."""
    from .suspension.motion_check import motion_check as check

    return check(model, result, baseline=baseline, step=step)
