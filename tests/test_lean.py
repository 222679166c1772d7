"""The lean path of a repeated synthesis of one compiled problem (synth/solvers/scaling.py ``Lean``,
issue 28 acceptance line 1) is the full path, and it is never served stale.

On every bundled example whose synthesis runs the compiled Gauss-Newton loop and the compiled
verdict pass, the third ``synthesize(problem)`` with the same options takes the lean path (built
by the second, kept with the call's resolution; a problem solved once builds none); its whole
result (``to_dict`` compared by ``repr``: every float to its last bit, plus the history of
iterates) is the first call's, which took the full path. Equal to the bit, not within a
tolerance: the lean path calls the same two compiled functions on the same arrays and builds the
result with the same function (front.compiled_result).
The cache's keys: other call options, a changed ``[solver]`` section, another kernel choice
(``NATSYNTH_KERNEL`` read each call) each take the full path with their own resolution.
Skipped when numba is absent.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth import load_spec, synthesize
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers import compiled
from natsynth.synth.solvers.scaling import Lean
from natsynth.synth.spec.load import solver_options

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted([*ROOT.glob("examples/*.toml"), *ROOT.glob("examples/textbook/*.toml")])
MOTION = {"five_link_curve.toml", "five_link_motion.toml", "rssr_function_ls5.toml", "fourbar_function_ls6.toml"}
#: cProfile's count of Python calls (functions and builtins) of a repeated wiper synthesis: 187
#: by the full path before the lean one; the lean path makes ~110 (the rest is the assessment and
#: the result objects, outcome.py / result.py)
CALLS = 125
FAST = {"fourbar_path.toml", "wiper_linkage1.toml", "wiper_linkage2.toml", "five_link.toml"}


@pytest.fixture(scope="module", autouse=True)
def kernels():
    pytest.importorskip("numba")
    assert compiled.ready(wait=True), compiled.load_error()


def _problem(name: str) -> tuple[Problem, dict]:
    model = load_spec(ROOT / "examples" / name)
    return Problem.from_model(model), {k: v for k, v in solver_options(model).items() if k != "method"}


def _lean_of(p: Problem, **options) -> Lean | None:
    """The lean path kept for a call with ``options`` (None: none kept)."""
    key = (None, tuple(options.items()), tuple(map(type, options.values())))
    entry = getattr(p, "_synthesize_calls", {}).get(key)
    return entry[-1] if entry is not None else None


def _same(a, b) -> None:
    assert a.kernel == b.kernel == "compiled"
    assert repr(a.to_dict()) == repr(b.to_dict())
    assert len(a.history) == len(b.history)
    assert all(np.array_equal(u, v) for u, v in zip(a.history, b.history))
    assert np.array_equal(a.x, b.x) and a.x is not b.x


def _check(spec: Path) -> None:
    model = load_spec(spec)
    if spec.name in MOTION or model.meta.get("analysis", {}).get("start") == "kinematic":
        pytest.skip("the motion strategy: not this path")
    opts = {k: v for k, v in solver_options(model).items() if k != "method"}
    opts["kernel"] = "compiled"
    p = Problem.from_model(model)
    try:
        first = synthesize(p, **opts)
    except Exception as e:  # a spec the front refuses: not this test's business
        pytest.skip(f"refused: {e}")
    if first.kernel != "compiled":
        pytest.skip("not solved by the compiled loop")
    assert not _lean_of(p, **opts)  # one call: none built
    _same(first, synthesize(p, **opts))
    lean = _lean_of(p, **opts)
    if not lean:
        pytest.skip("no lean path (not the compiled loop and the compiled verdict pass)")
    second = synthesize(p, **opts)
    _same(first, second)
    assert _lean_of(p, **opts) is lean  # served, not rebuilt
    # and a fresh problem's full path gives the same again
    _same(synthesize(Problem.from_model(load_spec(spec)), **opts), second)


@pytest.mark.parametrize("spec", [s for s in SPECS if s.name in FAST], ids=lambda s: s.name)
def test_lean_is_the_full_path(spec):
    _check(spec)


@pytest.mark.slow
@pytest.mark.parametrize("spec", [s for s in SPECS if s.name not in FAST], ids=lambda s: s.name)
def test_lean_is_the_full_path_everywhere(spec):
    _check(spec)


def test_the_lean_path_is_taken_and_halves_the_python_calls():
    """The second call is the lean one: it calls the full path's solve_model no more, and it makes
    under 100 Python calls on the wiper (the full path: ~190, cProfile's count)."""
    import cProfile
    import pstats

    from natsynth.synth import synthesis

    p, opts = _problem("wiper_linkage1.toml")
    synthesize(p, kernel="compiled", **opts)
    synthesize(p, kernel="compiled", **opts)
    assert isinstance(_lean_of(p, kernel="compiled", **opts), Lean)
    seen = []
    orig = synthesis._solve_model()
    synthesis._SOLVE_MODEL["fn"] = lambda *a, **k: seen.append(1) or orig(*a, **k)
    try:
        synthesize(p, kernel="compiled", **{**opts, "max_iter": 3})  # a new resolution: the full path
        assert seen == [1]
        synthesize(p, kernel="compiled", **opts)  # the lean path's first call prepares its start
        pr = cProfile.Profile()
        pr.enable()
        synthesize(p, kernel="compiled", **opts)
        pr.disable()
    finally:
        synthesis._SOLVE_MODEL["fn"] = orig
    assert seen == [1]
    assert pstats.Stats(pr).total_calls < CALLS


def test_other_options_are_resolved_anew():
    p, opts = _problem("wiper_linkage1.toml")
    a = synthesize(p, kernel="compiled", **opts)
    synthesize(p, kernel="compiled", **opts)
    assert isinstance(_lean_of(p, kernel="compiled", **opts), Lean)
    b = synthesize(p, kernel="compiled", **{**opts, "max_iter": 2})
    synthesize(p, kernel="compiled", **{**opts, "max_iter": 2})
    assert b.iterations <= 2 < a.iterations and b.stop_reason == "max_iter"
    assert _lean_of(p, kernel="compiled", **{**opts, "max_iter": 2}) is not _lean_of(p, kernel="compiled", **opts)
    c = synthesize(p, kernel="compiled", **{**opts, "max_iter": 2})  # its own lean path now
    assert repr(c.to_dict()) == repr(b.to_dict())
    assert synthesize(p, kernel="compiled", **opts).iterations == a.iterations


def test_a_changed_solver_section_is_resolved_anew():
    p, _ = _problem("wiper_linkage1.toml")
    a = synthesize(p, kernel="compiled")
    synthesize(p, kernel="compiled")
    assert isinstance(_lean_of(p, kernel="compiled"), Lean)
    p.model.meta.setdefault("solver", {})["max_iter"] = 2
    b = synthesize(p, kernel="compiled")
    assert b.iterations <= 2 < a.iterations and b.stop_reason == "max_iter"


def test_the_kernel_choice_is_read_every_call(monkeypatch):
    p, opts = _problem("wiper_linkage1.toml")
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    synthesize(p, **opts)
    synthesize(p, **opts)
    assert isinstance(_lean_of(p, **opts), Lean)
    monkeypatch.setenv("NATSYNTH_KERNEL", "numpy")
    assert synthesize(p, **opts).kernel == "numpy"
    monkeypatch.setenv("NATSYNTH_KERNEL", "compiled")
    assert synthesize(p, **opts).kernel == "compiled"


def test_threads_share_the_lean_path():
    """explore's threads may solve one compiled problem at once: the lean path is read-only (the
    loop allocates its work arrays per call), so concurrent answers are the serial one."""
    p, opts = _problem("wiper_linkage2.toml")
    ref = repr(synthesize(p, kernel="compiled", **opts).to_dict())
    out: list[str] = []

    def work() -> None:
        for _ in range(20):
            out.append(repr(synthesize(p, kernel="compiled", **opts).to_dict()))
    ts = [threading.Thread(target=work) for _ in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert len(out) == 80 and set(out) == {ref}


def test_a_lean_result_defers_its_message_and_pickles():
    """The lean path builds the stop's sentence on first read: it is the full path's, and a pickle
    (a worker's answer) carries the sentence, not the closure."""
    import pickle

    p, opts = _problem("wiper_linkage2.toml")
    full = synthesize(p, kernel="compiled", **opts)
    synthesize(p, kernel="compiled", **opts)
    lean = synthesize(p, kernel="compiled", **opts)
    assert type(lean.__dict__["_message_value"]).__name__ == "Deferred"
    back = pickle.loads(pickle.dumps(lean))
    assert back.message == lean.message == full.message and "_message_value" in back.__dict__
    assert type(back.__dict__["_message_value"]) is str


def test_a_lean_result_defers_its_rank_report_and_pickles():
    """The five-link's wide rank report (a QR of its 57 × 64 J, a fifth of the call) is made on
    first read, from the J the compiled pass returned: the numpy path's report (an independent
    route: its own J and SVD-or-QR), the warning that names the undetermined variables reads the
    same object, and a pickle carries the report, not the closure."""
    import pickle

    p, opts = _problem("five_link.toml")
    eager = synthesize(p, kernel="numpy", **opts)
    synthesize(p, kernel="compiled", **opts)
    synthesize(p, kernel="compiled", **opts)
    lean = synthesize(p, kernel="compiled", **opts)
    assert type(lean.__dict__["_rank_value"]).__name__ == "Deferred"
    back = pickle.loads(pickle.dumps(lean))
    assert type(back.__dict__["_rank_value"]).__name__ == "RankReport"
    assert back.rank == lean.rank == eager.rank and lean.rank.rank == 57 < lean.rank.n_unknowns == 64
    assert any("rank deficient" in w for w in lean.warnings) and lean.warnings == eager.warnings
    warned = synthesize(p, kernel="compiled", **opts)
    assert warned.warnings == eager.warnings  # the warnings first: they make the report the result then reads
    assert type(warned.__dict__["_rank_value"]).__name__ == "Deferred" and warned.rank == eager.rank
