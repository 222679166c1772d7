"""Outcome, not a flag (issue 8): ``solved`` is judged on the equations, a least-squares
compromise must be asked for, every miss is reported in the target's own unit, and the warnings
(bounds, degenerate links, unseen design variables, rank) are printed and written."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from natsynth.synth import Model, solve
from natsynth.synth.core.constraints import KINDS, describes_configuration
from natsynth.synth.core.constraints.angle2d import Angle2D
from natsynth.synth.core.model import _has_at
from natsynth.synth.core.problem import Problem
from natsynth.synth.solvers import METHODS
from natsynth.synth.solvers.outcome import outcome_of
from natsynth.synth.synthesis import load_spec, synthesize

from natsynth.cli_synthesize import main

HERE = Path(__file__).resolve().parent
SPECS = HERE / "specs"
EX = HERE.parent / "examples"
INCONSISTENT = SPECS / "inconsistent_3eq_1unknown.toml"
COLLAPSING = SPECS / "fourbar_collapsing_links.toml"


def _with_solver(tmp_path: Path, spec: Path, extra: str, replace: tuple[str, str] | None = None) -> Path:
    text = spec.read_text()
    if replace:
        assert replace[0] in text
        text = text.replace(*replace)
    if "\n[solver]\n" in text:
        text = text.replace("\n[solver]\n", "\n[solver]\n" + extra)
    else:
        text += "\n[solver]\n" + extra
    out = tmp_path / spec.name
    out.write_text(text)
    return out


# -- (a) the 3-equation, 1-unknown inconsistent spec -------------------------------------------
@pytest.mark.parametrize("method", ["gn", "lm", "trf"])
def test_inconsistent_spec_is_not_solved(tmp_path, capsys, method):
    out = tmp_path / "r.json"
    rc = main(["synthesize", str(INCONSISTENT), "--method", method, "-o", str(out)])
    text = capsys.readouterr().out
    assert rc == 1
    assert "status: NOT SOLVED (stop reason stationary" in text
    assert "CONVERGED" not in text and "status: SOLVED" not in text
    # the least-squares s = 16/3 misses the targets 2, 5, 9 by 10/3, 1/3, 11/3 (computed by hand)
    assert "P1: slider S off by 3.333" in text and "P3: slider S off by 3.667" in text
    assert not out.exists()
    d = json.loads((tmp_path / "r.failed.json").read_text())
    assert "converged" not in d
    assert (d["solved"], d["outcome"], d["accepted"], d["goal"]) == (False, "not_solved", False, "exact")
    assert d["stop_reason"] == "stationary"
    offs = {t["row"]: t["off"] for t in d["targets"]}
    assert offs == pytest.approx({"P1": 10 / 3, "P2": 1 / 3, "P3": 11 / 3}, abs=1e-5)
    assert all(not t["met"] for t in d["targets"])


@pytest.mark.parametrize("method", ["gn", "lm", "trf"])
def test_inconsistent_spec_as_least_squares_is_accepted(tmp_path, capsys, method):
    spec = _with_solver(tmp_path, INCONSISTENT, 'goal = "least_squares"\n')
    out = tmp_path / "r.json"
    assert main(["synthesize", str(spec), "--method", method, "-o", str(out)]) == 0
    text = capsys.readouterr().out
    # no tolerance of their own: fitted rows, not misses (nothing in an accepted run reads as a failure)
    assert "status: LEAST-SQUARES MINIMUM (3 of 3 target rows fitted, without a tolerance of their own;" in text
    assert "P2: slider S off by 0.3333 (6.25 % of size) — fitted" in text and "MISSED" not in text
    d = json.loads(out.read_text())
    assert (d["solved"], d["outcome"], d["accepted"]) == (False, "least_squares_minimum", True)
    assert d["design"]["s"] == pytest.approx(16 / 3, rel=1e-6)


def test_target_tolerance_decides_per_target(tmp_path, capsys):
    """tolerance 3.5 (length unit): P1 (3.33) and P2 (0.33) are met, P3 (3.67) is not."""
    spec = _with_solver(tmp_path, INCONSISTENT, 'goal = "least_squares"\n',
                        ('label = "slider S"', 'label = "slider S"\ntolerance = 3.5'))
    # a least-squares minimum that misses a tolerance the spec gives is not accepted: exit 1
    # (issue 22 item 6: it exited 0 for a fit 8 × outside its 3 deg)
    assert main(["synthesize", str(spec)]) == 1
    text = capsys.readouterr().out
    assert "P3: slider S off by 3.667" in text and "tolerance 3.5 — MISSED" in text
    assert "P1: slider S off by 3.333 (62.5 % of size), tolerance 3.5 — met" in text
    assert "status: NOT ACCEPTED (1 of 3 target rows with a tolerance outside it;" in text
    # every target within a wider tolerance: solved, whatever the goal
    spec = _with_solver(tmp_path, INCONSISTENT, "",
                        ('label = "slider S"', 'label = "slider S"\ntolerance = 3.7'))
    assert main(["synthesize", str(spec)]) == 0
    assert "status: SOLVED (" in capsys.readouterr().out


def test_bad_tolerance_is_a_spec_error(tmp_path, capsys):
    spec = _with_solver(tmp_path, INCONSISTENT, "",
                        ('label = "slider S"', 'label = "slider S"\ntolerance = -1.0'))
    assert main(["synthesize", str(spec)]) == 2
    assert "constraint[0].tolerance: must be positive" in capsys.readouterr().err
    spec = _with_solver(tmp_path, INCONSISTENT, 'goal = "approximately"\n')
    assert main(["synthesize", str(spec)]) == 2
    assert "solver.goal" in capsys.readouterr().err


# -- (b) a function-generation four-bar whose links collapse onto their bounds ------------------
def test_collapsing_fourbar_exact_goal_exits_1(capsys):
    assert main(["synthesize", str(COLLAPSING)]) == 1
    text = capsys.readouterr().out
    assert "warning: design variable a = 0.05 is at its lower bound 0.05" in text
    assert "status: NOT SOLVED" in text
    assert "geometric row coupler (distance)" in text


@pytest.mark.parametrize("c_lower,at_bound", [("0.064", {"a"}), ("0.3", {"c"})])
def test_collapsing_fourbar_least_squares_names_each_variable_at_its_bound(tmp_path, capsys, c_lower,
                                                                           at_bound):
    spec = _with_solver(tmp_path, COLLAPSING, 'goal = "least_squares"\n',
                        ("lower = 0.064", f"lower = {c_lower}"))
    out = tmp_path / "r.json"
    assert main(["synthesize", str(spec), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "status: LEAST-SQUARES MINIMUM" in text
    named = {n for n in "abc" if f"warning: design variable {n} = " in text and "bound" in text}
    assert named == at_bound
    d = json.loads(out.read_text())
    assert sum("is at its lower bound" in w for w in d["warnings"]) == len(at_bound)
    # the least squares fits the angles only: the coupler (a geometric row) closes exactly at every
    # precision point, however far the fit is from the targets (issue 22 item 6)
    assert not any("does not assemble exactly" in w for w in d["warnings"])
    assert d["hard"]["ok"] and d["hard"]["worst"]["label"] == "coupler"
    assert d["hard"]["worst"]["scaled"] < 1e-3
    # angle targets in degrees, per precision point
    assert {t["unit"] for t in d["targets"]} == {"deg"} and len(d["targets"]) == 10


def test_degenerate_link_is_warned():
    m = Model(2, ["1"], name="short")
    m.point("A", fixed=[0.0, 0.0])
    m.point("B", fixed=[1.0, 0.0])
    m.point("P", initial=[0.003, 0.001])
    m.design_variable("L", 0.004)
    m.add("distance", points=["A", "P"], length="L", label="tiny")
    m.add("position", point="P", target=[0.003, 0.004])
    r = synthesize(m)
    assert r.solved and r.design["L"] == pytest.approx(0.005)
    assert "degenerate link tiny (A-P): design variable L = 0.005 is 0.5 % of the mechanism size 1" in r.warnings


# -- (c) a design variable no equation sees ----------------------------------------------------
def test_unseen_design_variable_is_warned():
    m = load_spec(EX / "fourbar_path.toml")
    m.design_variable("UNUSED", 1.0)
    r = synthesize(m)
    assert "design variable UNUSED is used by no equation: the result does not determine it" in r.warnings
    assert any(w.startswith("rank deficient: rank of J 26 < 27 unknowns") and "UNUSED" in w
               for w in r.warnings)
    assert r.to_dict()["warnings"] == r.warnings


# -- (d) the examples keep or lose their verdict -------------------------------------------------
@pytest.mark.parametrize("name", ["fourbar_path", "wiper_linkage1", "wiper_linkage2", "five_link",
                                  "five_link_paper"])
def test_example_is_solved(capsys, name):
    assert main(["synthesize", str(EX / f"{name}.toml")]) == 0
    assert "status: SOLVED (" in capsys.readouterr().out


def test_guarded_fourbar_is_not_solved(capsys):
    assert main(["synthesize", str(EX / "fourbar_path_guarded.toml")]) == 1
    text = capsys.readouterr().out
    assert "status: NOT SOLVED (stop reason stationary" in text
    # regression pin: ΦᵀΦ 0.433218 copied from this code's output (dense exact trf; the sparse
    # lsmr trf it replaced stalled at 11.2955): a lower minimum, still not a solution
    assert "-> 0.433218" in text


# -- soft rows --------------------------------------------------------------------------------
def test_soft_rows_are_reported_apart_and_do_not_count():
    m = Model(2, ["1"], name="soft")
    m.point("A", fixed=[0.0, 0.0])
    m.point("P", initial=[1.0, 0.5])
    m.design_variable("L", 1.0)
    m.design_variable("w", 0.0)
    m.add("distance", points=["A", "P"], length="L")
    m.add("position", point="P", target=[3.0, 4.0])
    m.add("anchor", design="w", reference=[1.0], label="near 1", weight=0.1)
    m.add("anchor", design="w", reference=[3.0], label="near 3", weight=0.1)  # they disagree
    r = synthesize(m)
    assert r.solved and r.outcome == "solved"
    assert r.design["L"] == pytest.approx(5.0) and r.design["w"] == pytest.approx(2.0)
    soft = {s["label"]: s["max_abs"] for s in r.assessment.soft}
    assert soft == pytest.approx({"near 1": 1.0, "near 3": 1.0})


# -- units of the targets -------------------------------------------------------------------------
def test_angle2d_measures_degrees_and_radius():
    k = Angle2D(2)
    o = np.array([[1.0, 2.0]])
    p = o + 2.5 * np.array([[math.cos(math.radians(31.0)), math.sin(math.radians(31.0))]])
    m = k.measure([p, o, np.array([[2.0]]), np.array([[math.radians(30.0)]])])
    assert m["unit"] == "deg"
    assert m["off"][0] == pytest.approx(1.0) and m["radius_off"][0] == pytest.approx(0.5)
    # wrapped: 179 deg asked, -179 reached is 2 deg off, not 358
    p = o + 2.0 * np.array([[math.cos(math.radians(-179.0)), math.sin(math.radians(-179.0))]])
    m = k.measure([p, o, np.array([[2.0]]), np.array([[math.radians(179.0)]])])
    assert m["off"][0] == pytest.approx(2.0)


def test_length_power_of_operands():
    """A product's length power counts its segment operands (a unit vector is dimensionless)."""
    m = Model(3, ["1"])
    m.point("A", fixed=[0.0, 0.0, 0.0])
    m.point("B", fixed=[1.0, 0.0, 0.0])
    m.point("C", fixed=[0.0, 1.0, 0.0])
    m.vector("u", fixed=[0.0, 0.0, 1.0])
    m.add("dot", a="u", b="u", value=1.0, label="uu")
    m.add("dot", a="u", b=["A", "B"], value=0.0, label="u-seg")
    m.add("dot", a=["A", "C"], b=["A", "B"], value=0.0, label="seg-seg")
    m.add("triple", a=["A", "B"], b=["A", "C"], c="u", value=1.0, label="triple")
    m.add("position", point="u", target=[0.0, 0.0, 1.0], label="pos-u")
    m.add("position", point="B", target=[1.0, 0.0, 0.0], label="pos-B")
    p = Problem.from_model(m)
    powers = {i.label: i.kind.length_power for i in p.instances + p.checks}
    assert powers == {"uu": 0, "u-seg": 1, "seg-seg": 2, "triple": 2, "pos-u": 0, "pos-B": 1}


# -- roles and per_configuration --------------------------------------------------------------------
def test_every_kind_says_how_mujoco_holds_it():
    """The exporter's policy is no longer on the math class (``ConstraintKind.mujoco`` is gone):
    mjcf_export.kinds reads it off what each geometric kind declares, and gives the old table —
    a ``collinear`` (the old "line" with no ``point`` field, which the exporter held by rigidity)
    is rigid and declares its parallel operands, which the strut search reads."""
    from natsynth.mjcf_export.kinds import representation

    geometric = {k: c for k, c in KINDS.items() if c.role == "geometric"}
    reps = {k: representation(c, {}) for k, c in geometric.items()}
    assert set(reps.values()) <= {"rigid", "intrinsic", "slider", "line"}
    assert reps["unit"] == "intrinsic" and reps["coordinate"] == "slider"
    assert reps["point_on_line"] == "line" and reps["collinear"] == reps["distance"] == "rigid"
    assert {k for k, r in reps.items() if r != "rigid"} == {"unit", "coordinate", "point_on_line"}
    assert KINDS["collinear"].parallel({"a": ["A", "B"], "b": "u"}) == (["A", "B"], "u")


def test_roles():
    roles = {k: c.role for k, c in KINDS.items()}
    assert roles["anchor"] == "soft" and roles["linedet"] == "guard"
    assert roles["position"] == roles["angle2d"] == roles["joint_angle"] == roles["joint_slide"] == "functional"
    assert {k for k, r in roles.items() if r == "geometric"} == set(KINDS) - {
        "anchor", "linedet", "joint_angle", "joint_slide", "position", "angle2d"}
    # functional (what Model.compile(include_functional=False) reads) is every role but geometric
    assert all(c.functional == (c.role != "geometric") for c in KINDS.values())
    assert [k for k, c in KINDS.items() if c.invariant_along_motion] == ["triple"]


@pytest.mark.parametrize("spec", sorted(p.relative_to(EX).as_posix()  # mechanism specs (not suspensions/)
                                         for pat in ("*.toml", "textbook/*.toml") for p in EX.glob(pat)))
def test_describes_configuration_reproduces_the_analysis_filter(spec):
    """The rule synth/analysis/kinematics.py (Analysis) applies today, restated literally."""
    m = load_spec(EX / spec)
    for c in m.constraints:
        old = not (KINDS[c.kind].functional or _has_at(c.fields) or c.at is not None
                   or any(isinstance(v, dict) for v in c.fields.values()))
        assert describes_configuration(KINDS[c.kind], c.fields, c.at) == old, c.label


# -- (e) every solver's exits on tiny problems ------------------------------------------------------
class Tiny:
    """A duck-typed problem: residual, sparse Jacobian, no bounds."""

    def __init__(self, res, jac, x0):
        self._r, self._j = res, jac
        self.x0 = np.asarray(x0, float)
        self.nx = self.x0.size
        self.lower = np.full(self.nx, -np.inf)
        self.upper = np.full(self.nx, np.inf)

    def residual(self, x):
        return np.asarray(self._r(x), float)

    def jacobian(self, x):
        return sp.csr_matrix(np.atleast_2d(np.asarray(self._j(x), float)))

    def cost(self, x):
        r = self.residual(x)
        return float(r @ r)


LINEAR = Tiny(lambda x: [x[0] - 1, x[1] - 2, x[0] + x[1]], lambda x: [[1, 0], [0, 1], [1, 1]], [1.0, 1.0])
CIRCLE = Tiny(lambda x: [x[0] ** 2 - 2, x[0] * x[1] - 1], lambda x: [[2 * x[0], 0], [x[1], x[0]]], [5.0, 5.0])
NAN_START = Tiny(lambda x: [np.nan, 1.0], lambda x: [[1, 0], [0, 1]], [0.0, 0.0])
NAN_JACOBIAN = Tiny(lambda x: [x[0] - 3, x[1] + 1], lambda x: [[np.nan, 0], [0, 1]], [0.0, 0.0])
CLIFF = Tiny(lambda x: [x[0] - 3, x[1] + 1] if np.allclose(x, [0, 0]) else [np.nan, np.nan],
             lambda x: [[1, 0], [0, 1]], [0.0, 0.0])


@pytest.mark.parametrize("method", ["gn", "lm", "trf"])
def test_solver_exits(method):
    run = METHODS[method]
    r = run(LINEAR, LINEAR.x0)  # inconsistent: the minimum x = (0, 1) leaves r = (-1, -1, 1)
    assert (r.status, r.stop_reason) == (2, "stationary"), r.message
    assert LINEAR.cost(r.x) == pytest.approx(3.0)
    r = run(CIRCLE, CIRCLE.x0, max_iter=2)
    assert (r.status, r.stop_reason) == (0, "max_iter"), r.message
    r = run(CIRCLE, CIRCLE.x0)
    assert r.stop_reason in ("solved", "small_step") and CIRCLE.cost(r.x) < 1e-20
    r = run(NAN_START, NAN_START.x0)
    assert (r.status, r.stop_reason) == (-1, "diverged"), r.message
    r = run(NAN_JACOBIAN, NAN_JACOBIAN.x0)
    assert r.status == -1 and r.stop_reason == ("failed" if method == "trf" else "singular"), r.message


@pytest.mark.parametrize("method,stop", [("gn", "line_search_failed"), ("lm", "damping_limit")])
def test_no_decrease_anywhere_fails(method, stop):
    r = METHODS[method](CLIFF, CLIFF.x0)
    assert (r.status, r.stop_reason) == (-1, stop), r.message


def test_outcome_rules():
    assert outcome_of(True, "exact", "max_iter") == "solved"  # the equations hold: solved
    assert outcome_of(False, "exact", "stationary") == "not_solved"
    assert outcome_of(False, "least_squares", "stationary") == "least_squares_minimum"
    assert outcome_of(False, "least_squares", "small_step") == "least_squares_minimum"
    for stop in ("max_iter", "singular", "diverged", "line_search_failed", "failed"):
        assert outcome_of(False, "least_squares", stop) == "not_solved"


def test_unknown_goal_is_refused():
    with pytest.raises(ValueError, match="unknown goal"):
        solve(Problem.from_model(load_spec(INCONSISTENT)), goal="roughly")
