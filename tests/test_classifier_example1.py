"""synth.analysis.branches against the closed-form four-bar classifier (tests/fourbar_closed_form.py) on
the 18 certified real designs of the paper's Example 1, each driven from either ground link.

Expected flags come from the closed form only (Grashof type, the input's range, the assembly
mode of each precision point, order along the circuit); the configurations too (circle
intersections from the design), so nothing here is derived from the solver under test. The
seven faults of issue 22 each have a named test (they failed before the classifier was rebuilt);
all 36 pairs as exact, free and held designs, and under 1e-12 perturbations, are slow tests.
"""

from __future__ import annotations

import functools
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.analysis.branches import branch_report
from natsynth.synth.analysis.kinematics import Drive
from natsynth.synth.spec.load import solver_options
from natsynth.synth.synthesis import load_spec, synthesize

from natsynth.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fourbar_closed_form import classify, configuration  # noqa: E402
from natsynth.synth.core.problem import Problem

HERE = Path(__file__).resolve().parent
DATA = json.loads((HERE / "data" / "example1_real_designs.json").read_text())
SPEC = HERE.parent / "examples" / "fourbar_path.toml"
#: the input crank (pivot, tip) and the far dyad (tip, pivot) of each ground link
DRIVES = {"A-1": ("A", "1", "2", "B"), "B-2": ("B", "2", "1", "A")}
PAIRS = [(k, d) for k in range(len(DATA["designs"])) for d in DRIVES]
IDS = ["{}-{L1A:.4f}/{L12:.4f}/{L2B:.4f}-{}".format(k, d, **DATA["designs"][k]) for k, d in PAIRS]


@functools.cache
def _model():
    return load_spec(SPEC)


def _configs(design: dict) -> list[dict]:
    return [configuration(design, DATA["A"], DATA["B"], DATA["P"][p]) for p in _model().precision_points]


def _coords(cfgs: list[dict]) -> dict:
    pps = _model().precision_points
    return {p: {n: [float(v) for v in c[n]] for n in ("A", "B", "1", "2", "3")} for p, c in zip(pps, cfgs)}


@functools.cache
def _solved(k: int, mode: str, digits: int | None = None) -> tuple[dict, dict]:
    """Design and configurations of design ``k``: ``exact`` (closed form), or synthesised by the
    spec's solver started at the design (``free``) or with every design variable held
    (``held``, optionally rounded to ``digits`` significant digits as a user would type it)."""
    exact = DATA["designs"][k]
    coords = _coords(_configs(exact))
    if mode == "exact":
        return exact, coords
    design = {n: float(f"{v:.{digits}g}") for n, v in exact.items()} if digits else dict(exact)
    m = _model().with_design(design)
    for n in ("1", "2"):
        m.entities[n].initial = {p: np.array(coords[p][n]) for p in m.precision_points}
    for v in m.design.values():
        v.fixed = mode == "held"
    r = synthesize(m, **solver_options(m))
    assert r.solved or r.objective_final < 1e-18, (k, mode)
    return {**design, **r.design}, r.coordinates


def _report(design: dict, coords: dict, drive: str) -> dict:
    pivot, tip = DRIVES[drive][:2]
    return branch_report(_model().with_design(design), design, coords, Drive("crank", tip, pivot))


def _check(k: int, drive: str, rep: dict) -> None:
    """The report against the closed form: defects, which points are on the traced circuit, how
    they split into branches, the circuit count and the traced circuit's limit positions."""
    exp = classify(_configs(DATA["designs"][k]), *DRIVES[drive])
    assert rep["defects"] == exp["defects"], (rep["trace"], [p["branch"] for p in rep["precision_points"]])
    reached = [i for i, p in enumerate(rep["precision_points"]) if p["reached"]]
    assert reached == exp["reached"]
    got = [rep["precision_points"][i]["branch"] for i in reached]
    want = [exp["points"][i]["branch"] for i in reached]
    assert [got.index(g) for g in got] == [want.index(w) for w in want]  # the same partition
    assert rep["circuits_found"] == len({p["circuit"] for p in exp["points"]})
    assert rep["circuits_grashof"] == exp["circuits"] and rep["circuit_count_ok"]
    assert rep["circuit_closed"]
    lims = sorted(lm["drive_deg"] % 360.0 for lm in rep["limit_positions"])
    np.testing.assert_allclose(lims, exp["ref_limits_deg"], atol=1e-6)


def test_closed_form_configurations_hold_the_spec():
    """The data: every design closes at every precision point, to rounding, in natsynth's own
    constraint rows (the assembly the closed form picks is the synthesised one)."""
    m = _model()
    for k, d in enumerate(DATA["designs"]):
        pr = Problem.from_model(m.with_design(d))
        coords = _coords(_configs(d))
        lay = pr.layout
        x = np.zeros(pr.nx)
        for n, table in lay.entity_index.items():
            for i, p in enumerate(m.precision_points):
                ix = table[i]
                x[ix[ix < pr.nx]] = np.asarray(coords[p][n])[ix < pr.nx]
        for n, i in lay.design_index.items():
            if i < pr.nx:
                x[i] = d[n]
        scale = max(abs(v) for v in d.values())
        assert np.abs(pr.residual(x)).max() <= 1e-12 * scale**2, k


# --- the seven faults of issue 22, each by name ----------------------------------------------

def test_11_4443_crank_A1_branch_defect_found_when_the_start_is_next_to_a_limit():
    """P1 is 0.0044° from a limit: the limit on the closing segment of the trace is located."""
    rep = _report(*_solved(1, "exact"), "A-1")
    _check(1, "A-1", rep)
    assert len(rep["limit_positions"]) == 2


def test_2_8733_crank_A1_precision_point_on_the_other_circuit_is_not_reached():
    """No spurious order: a fixed-drive Newton converged to P(other circuit); membership does not."""
    rep = _report(*_solved(7, "exact"), "A-1")
    _check(7, "A-1", rep)
    assert rep["precision_points"][0]["reached"] and not all(p["reached"] for p in rep["precision_points"])


def test_53_8595_from_B2_circuit_defect_not_a_false_defect_free():
    rep = _report(*_solved(13, "exact"), "B-2")
    _check(13, "B-2", rep)
    assert not rep["ok"] and rep["other_circuits"][0]["closed"]  # the other circuit traced too


def test_1_9065_crank_A1_point_next_to_a_limit_located_on_a_single_circuit_linkage():
    rep = _report(*_solved(6, "exact"), "A-1")
    _check(6, "A-1", rep)
    assert rep["circuits_grashof"] == 1 and all(p["reached"] for p in rep["precision_points"])


def test_35_2456_from_B2_circuit_and_order():
    _check(10, "B-2", _report(*_solved(10, "exact"), "B-2"))


@pytest.mark.parametrize("k", [3, 9], ids=["2.8137", "2.3093"])
def test_from_B2_held_design_at_12_digits_trace_starts(k):
    """A held design typed to 12 digits leaves its redundant coupler rows (three lengths and the
    signed area) ~1e-11 apart: the trace's tolerance is floored at what the start leaves, so it
    does not fail at its first step and report a spurious circuit defect."""
    rep = _report(*_solved(k, "held", 12), "B-2")
    _check(k, "B-2", rep)
    assert rep["samples"] > 10 and rep["trace"] == "circuit closed"


# --- all 36 pairs: exact, free, held; and a 1e-12 perturbation ---------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("mode, digits", [("exact", None), ("free", None), ("held", None), ("held", 12)],
                         ids=["exact", "free", "held", "held-12-digits"])
@pytest.mark.parametrize("k, drive", PAIRS, ids=IDS)
def test_pair(k, drive, mode, digits):
    _check(k, drive, _report(*_solved(k, mode, digits), drive))


@pytest.mark.slow
@pytest.mark.parametrize("k, drive", PAIRS, ids=IDS)
def test_pair_verdict_stable_under_1e12_perturbation(k, drive):
    """The verdict of each pair does not move when the design moves by 1e-12 relative (signs
    from a fixed seed, two draws); configurations from the closed form of the perturbed design."""
    rng = np.random.default_rng(1000 + 2 * k + (drive == "B-2"))
    base = _report(*_solved(k, "exact"), drive)["defects"]
    for _ in range(2):
        d = {n: v * (1 + 1e-12 * rng.choice([-1.0, 1.0])) for n, v in DATA["designs"][k].items()}
        assert _report(d, _coords(_configs(d)), drive)["defects"] == base


def _held_spec(k: int) -> str:
    """examples/fourbar_path.toml with design k held (every digit) and each precision point's
    closed-form configuration as its start: the spec a user would write to check one design."""
    d = DATA["designs"][k]
    c = _coords(_configs(d))
    s = SPEC.read_text()
    for n in ("1", "2"):
        tbl = "{ " + ", ".join(f'"{p}" = [{c[p][n][0]!r}, {c[p][n][1]!r}]' for p in c) + " }"
        s = re.sub(rf"(\[points\.{n}\][^\n]*\n)initial = \[[^\]]*\]", lambda m, t=tbl: m.group(1) + f"initial = {t}", s)
    for v, x in d.items():
        s = re.sub(rf"^{v} = {{ value = [^}}]*}}", f"{v} = {{ value = {x!r}, fixed = true }}", s, flags=re.M)
    return s


@pytest.mark.slow
@pytest.mark.parametrize("k", [pytest.param(k, marks=pytest.mark.xfail(
    strict=True, reason="MuJoCo cannot pass this design's limits (see test_classifier_example1_mujoco)"))
    if k == 16 else k for k in range(len(DATA["designs"]))])
def test_run_held_design(tmp_path, capsys, k):
    """`natsynth run` on the held design (crank A-1): the solver's flags are the closed form's and
    the solver and MuJoCo branch analyses agree (limits to 1e-6 deg, branches, sequence)."""
    spec = tmp_path / "held.toml"
    spec.write_text(_held_spec(k))
    main(["run", str(spec), "--out", str(tmp_path / "o"), "--steps", "31"])
    capsys.readouterr()
    v = json.loads((tmp_path / "o" / "validation.json").read_text())
    exp = classify(_configs(DATA["designs"][k]), *DRIVES["A-1"])
    assert v["branches_solver"]["defects"] == exp["defects"]
    agree = [c for c in v["checks"] if "analyses agree" in c["name"]]
    assert agree and all(c["ok"] for c in agree), agree
