"""validate.circuit (MuJoCo's own branch analysis) against the closed-form four-bar classifier on
Example 1's 36 (design, input) pairs: the design exported at its first precision point, MuJoCo
traces the circuit, meets every precision point's whole configuration (sites 1, 2, 3) and orders
them. Defects as the run reads them: a point not met → circuit, met points on several branches
→ branch, out of sequence → order.

Design 16 (transmission angle 0.01 deg, a precision point 0.0003 deg from a limit) is beyond
MuJoCo's soft equalities: next to its limits the loop does not settle (validate.settle's test), so
the trace cannot pass them. Its two pairs are strict xfails, so a fix shows up. The other 34 pairs'
verdicts do not move under 1e-12 relative perturbations of the design (slow).
"""

from __future__ import annotations

import sys
from pathlib import Path

import natsynth.validate.circuit as vc
import numpy as np
import pytest
from natsynth.mjcf_export import export_mjcf, site_name

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fourbar_closed_form import classify  # noqa: E402
from test_classifier_example1 import DATA, DRIVES, IDS, PAIRS, _configs, _coords, _model  # noqa: E402

MOVING = ["1", "2", "3"]
BEYOND_MUJOCO = {16}


def _mujoco_defects(tmp_path: Path, k: int, drive: str,
                    design: dict | None = None) -> tuple[list[str], vc.CircuitTrace]:
    design = design or DATA["designs"][k]
    coords = _coords(_configs(design))
    m = _model().with_design(design)
    m.meta["drive"] = {"kind": "crank", "pivot": DRIVES[drive][0], "point": DRIVES[drive][1]}
    xml = tmp_path / f"d{k}{drive}.xml"
    xml.write_text(export_mjcf(m, design, coords["1"]))
    sites = [site_name(n) for n in MOVING]
    trace = vc.trace_circuit(str(xml), sites)
    targets = np.array([np.concatenate([np.pad(coords[p][n], (0, 1)) for n in MOVING]) for p in m.precision_points])
    hits = vc.locate_many(trace, sites, targets)
    _, in_order = vc.sequence(trace, hits)
    out = []
    if not all(h["reached"] for h in hits):
        out.append("circuit")
    if len({h["branch"] for h in hits if h["reached"]}) > 1:
        out.append("branch")
    if not in_order:
        out.append("order")
    return out, trace


def _expected(k: int, drive: str) -> list[str]:
    return classify(_configs(DATA["designs"][k]), *DRIVES[drive])["defects"]


def test_1_9065_crank_A1_point_next_to_a_limit_met_by_mujoco(tmp_path):
    """P5 is 0.0003 deg from a limit: met by holding the joint the trace held there, not the drive."""
    got, _ = _mujoco_defects(tmp_path, 6, "A-1")
    assert got == _expected(6, "A-1")


def test_35_2456_from_B2_no_false_limit_on_a_fully_turning_input(tmp_path):
    """A settle that fails a full step next to a near-singular configuration is not a limit."""
    got, trace = _mujoco_defects(tmp_path, 10, "B-2")
    assert trace.closed and not trace.limits
    assert got == _expected(10, "B-2")


@pytest.mark.slow  # ~4 s: the settles next to its fold
def test_96_9566_from_B2_limit_reached_where_the_loop_closes_slowly(tmp_path):
    got, trace = _mujoco_defects(tmp_path, 14, "B-2")
    assert trace.closed and len(trace.limits) == 2
    assert got == _expected(14, "B-2")


@pytest.mark.slow
@pytest.mark.parametrize("k, drive", [pytest.param(k, d, marks=pytest.mark.xfail(
    strict=True, reason="limits beyond MuJoCo's soft equalities")) if k in BEYOND_MUJOCO else (k, d)
    for k, d in PAIRS], ids=IDS)
def test_pair_mujoco(tmp_path, k, drive):
    assert _mujoco_defects(tmp_path, k, drive)[0] == _expected(k, drive)


@pytest.mark.slow
@pytest.mark.parametrize("k, drive", [p for p in PAIRS if p[0] not in BEYOND_MUJOCO],
                         ids=[i for p, i in zip(PAIRS, IDS) if p[0] not in BEYOND_MUJOCO])
def test_pair_mujoco_verdict_stable_under_1e12_perturbation(tmp_path, k, drive):
    rng = np.random.default_rng(1000 + 2 * k + (drive == "B-2"))
    base = _mujoco_defects(tmp_path, k, drive)[0]
    for _ in range(2):
        d = {n: v * (1 + 1e-12 * rng.choice([-1.0, 1.0])) for n, v in DATA["designs"][k].items()}
        assert _mujoco_defects(tmp_path, k, drive, d)[0] == base
