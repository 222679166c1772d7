"""One Newton / Gauss-Newton core (issue 24): every Newton-type loop of synth is
:func:`natsynth.synth.solvers.newton.newton` (or its batched twin), its callers are the documented
list below, and its stopping rules do what its docstring says.

A *Newton-type loop* is a ``for``/``while`` whose body (not counting nested functions) solves a
linear system or takes a step rule's step: a call to one of :data:`SOLVES`, ``*.linalg.solve`` or a
factorisation's one-argument ``.solve(r)``. A new private loop of that kind fails
:func:`test_the_only_newton_loops_are_the_cores`: make it a caller of the core (its step rule and,
if it has one, its search), or, if it is no iteration on a residual, list it in :data:`NOT_NEWTON`
with the reason.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.solvers.newton import Stop, newton, newton_batch, sum_squares

SYNTH = Path(__file__).resolve().parent.parent / "synth"

#: calls that solve a linear system (or are a step rule's step)
SOLVES = {"lu_solve", "normal_step", "dense_solve", "lstsq", "spsolve", "splu", "cho_solve",
          "solve_triangular", "inv", "pinv", "cholesky", "step", "_newton_step", "_steps",
          "onto_constraints", "newton_step", "step_into"}

#: the core's own loops; _kernels.gn_loop is newton() with the Gauss-Newton step rule and Fig. 7
#: search compiled as one numba function (issue 28): tests/test_kernel.py holds it to the same
#: iterates, iteration counts, stop reasons and messages as newton() on every GN example
#: _sweep_kernels.solve / newton_point are newton() (Analysis._solve's Newton) and newton_batch's
#: rules for one point (batched_newton.newton_many) compiled for the sweep (issue 28):
#: tests/test_sweep_kernel.py holds the compiled sweep to the numpy one's points and verdicts;
#: _block_loop.gn_blocks is newton() with the block-arrow Gauss-Newton step and the Fig. 7 search
#: along a polynomial compiled as one call (issue 28, item 2): tests/test_block_loop.py holds it to
#: newton()'s iterations, stops and messages and its steps to the per-call kernels' to the bit
CORE = {"solvers/newton.py:newton", "solvers/newton.py:newton_batch", "solvers/_kernels.py:gn_loop",
        "solvers/_block_loop.py:gn_blocks",
        "solvers/_sweep_kernels.py:solve", "solvers/_sweep_kernels.py:newton_point"}

#: loops that solve linear systems but iterate on no residual
NOT_NEWTON = {
    "solvers/common.py:lu_solve": "a failed batch solved again one matrix at a time",
    "solvers/batched_newton.py:_steps": "the least-squares step of each point LU did not trust",
    "solvers/motion.py:_newton_step": "the Cholesky factor retried with a larger floor",
    "homotopy/burmester.py:burmester_classical": "one start per root of the resultant",
    "suspension/metrics.py:screw_axis": "one least-squares solve per station",
    "homotopy/stepping.py:_solve": "a batch with an exactly singular matrix solved again one by one",
}

#: every function that runs the core, and the loop it replaced
CALL_SITES = {
    "solvers/gauss_newton.py:gauss_newton": "the paper's Gauss-Newton (step cap, Fig. 7 line search)",
    "solvers/levenberg_marquardt.py:levenberg_marquardt": "Levenberg-Marquardt (damping: its search)",
    "solvers/constrained.py:Constrained._settled": "least-norm steps onto the geometric rows",
    "solvers/motion.py:MotionProblem.assemble": "the precision poses: chord, then Newton",
    "solvers/motion.py:_gauss_newton_on_motion": "Gauss-Newton on the design over exact poses",
    "solvers/batched_newton.py:_newton_chunk": "Newton for a chunk of sweep stations (batched)",
    "solvers/batched_newton.py:_chord_chunk": "chord steps (anchor inverses) for a chunk of stations",
    "analysis/kinematics.py:Analysis._solve": "one configuration of a kinematic analysis",
    "analysis/kinematics.py:Analysis._least_squares_tol": "the least-squares assembly of redundant rows",
    "analysis/assembly.py:assemble": "all precision points of a design at once",
    "analysis/circuits.py:_Augmented.correct": "the circuit trace's pseudo-arclength corrector",
    "analysis/branches.py:_member": "precision points placed on a traced circuit (batched chord)",
    "homotopy/burmester.py:_newton": "the polish of a classical Burmester root",
    "homotopy/parameter.py:_min_norm_newton": "the complex start pair of monodromy",
    "homotopy/stepping.py:_newton_h": "the vectorised tracker's corrector and endpoint polish (batched)",
    "homotopy/tracker.py:_min_norm_point": "a family's complex start pair (minimum-norm, x and p together)",
    "suspension/table_sensitivity.py:_realigned": "a table's toe / camber re-alignment at design",
}


def _functions() -> dict[str, ast.FunctionDef]:
    """Every function and method of synth by "file:Class.name"."""
    out = {}

    def collect(node: ast.AST, prefix: str, path: str) -> None:
        for ch in ast.iter_child_nodes(node):
            if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out[f"{path}:{prefix}{ch.name}"] = ch
                collect(ch, f"{prefix}{ch.name}.", path)
            elif isinstance(ch, ast.ClassDef):
                collect(ch, f"{prefix}{ch.name}.", path)
            else:
                collect(ch, prefix, path)

    for p in sorted(SYNTH.rglob("*.py")):
        collect(ast.parse(p.read_text()), "", p.relative_to(SYNTH).as_posix())
    return out


def _own_nodes(node: ast.AST):
    """The nodes below ``node``, not entering nested functions, lambdas or classes."""
    for ch in ast.iter_child_nodes(node):
        if not isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            yield ch
            yield from _own_nodes(ch)


def _name(call: ast.Call) -> str | None:
    f = call.func
    return f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None


def _solves(call: ast.Call) -> bool:
    name, f = _name(call), call.func
    if name in SOLVES:
        return True
    if name == "solve" and isinstance(f, ast.Attribute):
        v = f.value
        linalg = (isinstance(v, ast.Attribute) and v.attr == "linalg") or (isinstance(v, ast.Name) and v.id == "linalg")
        return linalg or (len(call.args) == 1 and not call.keywords)  # lu.solve(r): a factorisation's
    return False


FUNCTIONS = _functions()


def test_the_only_newton_loops_are_the_cores():
    loops = {name for name, fn in FUNCTIONS.items()
             if any(isinstance(node, (ast.For, ast.While))
                    and any(isinstance(c, ast.Call) and _solves(c) for c in _own_nodes(node))
                    for node in _own_nodes(fn))}
    assert loops == CORE | set(NOT_NEWTON), (
        f"Newton-type loops outside the core: {sorted(loops - CORE - set(NOT_NEWTON))}; "
        f"listed but gone: {sorted((CORE | set(NOT_NEWTON)) - loops)}")


def test_the_call_sites_are_the_documented_ones():
    callers = set()
    for name, fn in FUNCTIONS.items():
        if name.startswith("solvers/newton.py:"):
            continue
        own = [n for n in ast.walk(fn) if isinstance(n, ast.Call) and _name(n) in ("newton", "newton_batch")]
        # a call inside a nested step rule belongs to that rule's own entry: count the outer one only
        nested = {id(n) for sub in ast.walk(fn) if sub is not fn and isinstance(sub, (ast.FunctionDef, ast.Lambda))
                  for n in ast.walk(sub)}
        if any(id(n) not in nested for n in own):
            callers.add(name)
    assert callers == set(CALL_SITES)


# --- the stopping rules -----------------------------------------------------------------------
def _sqrt2(x, r):
    return np.array([-r[0] / (2 * x[0])]), None


def _square(x):
    return np.array([x[0] ** 2 - 2.0])


def test_solved_and_iteration_count():
    res = newton(_square, np.array([1.0]), _sqrt2, tol=1e-14, max_iter=30)
    assert res.solved and res.status == 1 and res.iterations == 5
    assert res.x[0] == pytest.approx(math.sqrt(2), abs=1e-15) and res.measure <= 1e-14


def test_max_iter_tests_the_iterate_after_the_last_step():
    assert newton(_square, np.array([1.0]), _sqrt2, tol=1e-14, max_iter=5).solved
    res = newton(_square, np.array([1.0]), _sqrt2, tol=1e-14, max_iter=4)
    assert res.stop == "max_iter" and res.status == 0 and res.iterations == 4
    assert res.message == "not converged in 4 iterations"


def test_min_iter_steps_even_when_the_start_meets_tol():
    res = newton(_square, np.array([1.5]), _sqrt2, tol=1.0, min_iter=2)
    assert res.solved and res.iterations == 2


def test_diverged_singular_and_a_search_stop():
    res = newton(lambda x: np.array([np.nan]), np.array([1.0]), _sqrt2)
    assert res.stop == "diverged" and res.iterations == 0

    def singular(x, r):
        raise np.linalg.LinAlgError("normal equations are singular")
    res = newton(_square, np.array([1.0]), singular)
    assert (res.stop, res.iterations, res.message) == ("singular", 1, "iteration 1: normal equations are singular")
    with np.errstate(divide="ignore"):   # a division by zero: the step is not finite
        res = newton(_square, np.array([0.0]), _sqrt2)
    assert res.stop == "diverged" and res.x[0] == 0.0
    res = newton(_square, np.array([1.0]), _sqrt2, search=lambda x, r, f, dx: Stop("line_search_failed", "no"))
    assert (res.stop, res.status, res.message) == ("line_search_failed", -1, "iteration 1: no")


def test_stationary_small_step_stagnation_and_a_refused_step():
    # least squares of two inconsistent rows: x = 1 and x = 3, minimum at 2 with rᵀr = 2
    def residual(x):
        return np.array([x[0] - 1.0, x[0] - 3.0])

    def gn(x, r):
        dx = np.array([-(r[0] + r[1]) / 2.0])
        return dx, -(2.0 * (r[0] + r[1]) * dx[0] + 2.0 * dx[0] ** 2)
    res = newton(residual, np.array([0.0]), gn, measure=sum_squares, ftol=1e-12)
    assert res.stop == "stationary" and res.status == 2 and res.iterations == 1 and res.x[0] == 2.0
    res = newton(residual, np.array([0.0]), lambda x, r: (gn(x, r)[0], None), measure=sum_squares, xtol=1e-12)
    assert res.stop == "small_step" and res.status == 3 and res.iterations == 2
    res = newton(residual, np.array([0.0]), lambda x, r: (0.1 * gn(x, r)[0], None), measure=sum_squares, stall=0.5)
    assert res.stop == "stagnation" and res.iterations == 1
    refused = []

    def search(x, r, f, dx):  # the first trial refused (a damped method raises its damping)
        if not refused:
            refused.append(1)
            return None
        return x + dx, residual(x + dx), sum_squares(residual(x + dx))
    res = newton(residual, np.array([0.0]), gn, search=search, measure=sum_squares, ftol=1e-12)
    assert res.stop == "stationary" and res.iterations == 2


def test_newton_batch_solves_each_point_and_flags_the_diverged():
    X = np.array([[1.0, 2.0], [3.0, 2.0], [0.0, 2.0], [1.0, -1.0]])   # unknown x, constant c: x² = c

    def residuals(idx):
        return X[idx, :1] ** 2 - X[idx, 1:]

    def step(idx, R, rm):
        with np.errstate(divide="ignore", invalid="ignore"):
            return -R / (2 * X[idx, :1])
    with np.errstate(invalid="ignore"):
        ok, rmax = newton_batch(residuals, step, X, n=1, tol=1e-14, max_iter=30, extra=1)
    assert ok.tolist() == [True, True, False, False]   # x = 0: a step not finite; c < 0: no root
    np.testing.assert_allclose(X[:2, 0], math.sqrt(2), atol=1e-15)
    assert (rmax[:2] <= 1e-14).all() and (X[:, 1] == [2.0, 2.0, 2.0, -1.0]).all()


def test_newton_batch_together_and_a_runaway_step():
    X = np.array([[1.4], [1.0], [100.0]])
    counts = np.zeros(3, int)

    def residuals(idx):
        return X[idx] ** 2 - 2.0

    def step(idx, R, rm):
        counts[idx] += 1
        dx = -R / (2 * X[idx])
        dx[idx == 2] = 1e3                       # the third point runs away
        return dx
    ok, _ = newton_batch(residuals, step, X, tol=1e-12, max_iter=30, together=True, max_step=10.0)
    assert ok.tolist() == [True, True, False] and X[2, 0] == 100.0
    assert counts[0] == counts[1]            # the one nearer kept stepping until the other was solved


# --- the acceptance numbers: iteration counts and designs of the paper's examples ---------------
#: recorded before the loops became callers of the core (every design value was bit-identical)
@pytest.mark.parametrize("spec, method, iterations, design", [
    ("fourbar_path.toml", "gn", 26, {"L1A": 9.225140590308465, "L12": 2.501714487102085, "L2B": 8.844407442965508}),
    ("fourbar_path.toml", "lm", 29, {"L1A": 9.225140590429556, "L12": 2.5017144869861307}),
    ("wiper_linkage1.toml", "gn", 5, {"LA": 3.575260777782625, "L2B": 4.667171480581233}),
    ("wiper_linkage2.toml", "gn", 4, {"L23": 57.28891645149044, "LC": 5.873245011813931}),
    ("five_link.toml", "gn", 12, {"L1_6": 0.4138183561029884, "L4_9": 0.3476361279843401}),
])
def test_paper_examples_keep_their_iteration_counts(spec, method, iterations, design):
    from natsynth.synth.spec.load import solver_options
    from natsynth.synth.synthesis import load_spec, synthesize

    m = load_spec(SYNTH.parent / "examples" / spec)
    r = synthesize(m, **{**solver_options(m), "method": method})
    assert r.solved and r.iterations == iterations
    for k, v in design.items():
        assert r.design[k] == pytest.approx(v, rel=1e-12), k
