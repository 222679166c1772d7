"""Sensitivity and Monte Carlo on hardpoint tables, table semantics (issue 25 item 3): the implicit-
function-theorem derivatives against central differences of ``analyze``'s solver sweep
(synth.suspension.metrics.solver_curves) on tables with one coordinate moved ±h; the re-aligned
derivatives against central differences of re-aligned tables (Newton's method on the controls);
the commands' files and their one-line refusals."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from natsynth.synth.suspension.hardpoints import load_hardpoints
from natsynth.synth.suspension.metrics import solver_curves
from natsynth.synth.suspension.table_sensitivity import table_curves, table_sensitivity

from natsynth.cli import main

ROOT = Path(__file__).resolve().parents[1]
SUS = ROOT / "examples" / "suspensions"
DW = SUS / "double_wishbone.toml"
TRAVEL = np.array([-0.08, 0.0, 0.08])
#: half step of the reference differences (m): truncation ~ h² m''' ~ 1e-10 relative; the sweep's
#: Newton residual (1e-12 of size²) over 2h adds ~1e-9 relative: both far below the 1e-6 asked
H = 1e-5
COLS = (("camber", "camber_deg", math.radians), ("toe", "toe_deg", math.radians),
        ("y", "wheel_centre_y_mm", lambda v: v * 1e-3))


def _moved(h, coord: str, d: float):
    pt, ax = coord.split(".")
    e = np.zeros(3)
    e["xyz".index(ax)] = d
    return h.moved({pt: e})


# the multilink's 15 coordinates x 3 stations cost 3.6 s: the slow set (the other two, 1.6 s, stay)
@pytest.mark.parametrize("table", ["double_wishbone", "macpherson",
                                   pytest.param("multilink", marks=pytest.mark.slow)])
def test_table_derivatives_are_central_differences_of_analyze_on_moved_tables(table):
    h = load_hardpoints(SUS / f"{table}.toml")
    s = table_sensitivity(h, TRAVEL)
    assert len(s.coordinates) == 3 * len(h.points)       # every point: chassis, upright, spin axis
    sc = solver_curves(h, TRAVEL)
    for key, col, f in COLS:
        assert np.allclose(s.values[key], np.vectorize(f)(sc[col]), rtol=0, atol=1e-12)
    worst = {}
    for j, c in enumerate(s.coordinates):
        p, m = solver_curves(_moved(h, c, H), TRAVEL), solver_curves(_moved(h, c, -H), TRAVEL)
        for key, col, f in COLS:
            fd = (np.vectorize(f)(p[col]) - np.vectorize(f)(m[col])) / (2 * H)
            # relative to the largest derivative of that metric (over every coordinate and station):
            # a derivative that is exactly 0 (a pivot moved along its own axis) has no own scale
            err = float(np.abs(fd - s.derivs[key][:, j]).max() / np.abs(s.derivs[key]).max())
            worst[key] = max(worst.get(key, 0.0), err)
    assert max(worst.values()) <= 1e-6, worst


@pytest.mark.parametrize("realign", [("toe",), ("camber",), ("toe", "camber")])
@pytest.mark.parametrize("table", ["double_wishbone", "macpherson"])
def test_realigned_derivatives_are_central_differences_of_realigned_tables(table, realign):
    h = load_hardpoints(SUS / f"{table}.toml")
    s = table_sensitivity(h, TRAVEL, realign=realign)
    target = {k: float(s.values[k][1]) for k in ("toe", "camber")}
    for held in realign:                        # held at design: the derivative there is zero
        assert np.abs(s.derivs[held][1]).max() <= 1e-9 * np.abs(s.derivs[held]).max()
    for c in ("axle_inboard.x", "wheel_centre.z", "upper_wishbone_outboard.y" if table == "double_wishbone"
              else "strut_top.y", "trackrod_outboard.z"):
        j = s.coordinates.index(c)
        p = table_curves(_moved(h, c, H), TRAVEL, realign, target)
        m = table_curves(_moved(h, c, -H), TRAVEL, realign, target)
        for held in realign:                    # Newton's method met the target (rad)
            assert abs(p[held][1] - target[held]) <= 1e-12 and abs(m[held][1] - target[held]) <= 1e-12
        for key in ("camber", "toe", "y"):
            fd = (p[key] - m[key]) / (2 * H)
            assert np.abs(fd - s.derivs[key][:, j]).max() <= 1e-6 * np.abs(s.derivs[key]).max(), (c, key)


def test_a_moved_point_moves_its_link_lengths_too():
    """Table semantics: the design pose is the table's, so a track-rod pickup moved in z leaves the
    design toe where it was (the rod length follows) and changes only the bump steer."""
    h = load_hardpoints(DW)
    s = table_sensitivity(h, TRAVEL, ["trackrod_inboard.z"])
    assert abs(s.derivs["toe"][1, 0]) < 1e-9 and abs(s.derivs["toe"][2, 0]) > 1e-2


def _rows(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(ln for ln in path.read_text().splitlines() if not ln.startswith("#")))


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_sensitivity_command_on_the_table(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["sensitivity", str(DW), "--travel", "-80", "80", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "table semantics" in printed and "deg per mm" in printed
    rows = _rows(out / "sensitivity.csv")
    # every coordinate of the linkage: the corner's 10 points, not the 6 points that only end a
    # mount (they move no wheel metric: named, they are refused with that reason)
    h = load_hardpoints(DW)
    assert len(rows) == 3 * (len(h.points) - 6) == 30
    assert {r["point"] for r in rows} == set(h.chassis_points) | set(h.upright_points)
    assert {"toe_deg_per_mm_bump", "camber_deg_per_mm_rebound", "wheel_centre_y_mm_per_mm_bump"} <= set(rows[0])
    rank = [float(r["rank_deg_per_mm"]) for r in rows]
    assert rank == sorted(rank, reverse=True)
    for name in ("camber_deg", "toe_deg", "wheel_centre_y_mm"):
        assert (out / f"tornado_{name}.png").stat().st_size > 1000
    # per mm of the table: the CSV against a central difference of analyze in mm and degrees
    h = load_hardpoints(DW)
    r = next(r for r in rows if r["coordinate"] == "trackrod_inboard.z")
    t = np.array([-0.08, 0.08])
    fd = (solver_curves(_moved(h, "trackrod_inboard.z", H), t)["toe_deg"]
          - solver_curves(_moved(h, "trackrod_inboard.z", -H), t)["toe_deg"]) / (2 * H * 1000)
    assert abs(float(r["toe_deg_per_mm_bump"]) - fd[1]) <= 1e-6 * abs(fd[1])
    assert abs(float(r["toe_deg_per_mm_rebound"]) - fd[0]) <= 1e-6 * abs(fd[0])


def test_sensitivity_on_the_table_without_options(tmp_path, capsys):
    assert main(["sensitivity", str(DW)]) == 0
    assert "travel -50 .. 50 mm" in capsys.readouterr().out


@pytest.mark.slow  # a whole Monte Carlo run on a Dask cluster, 6 s: the default suite has a 150 s budget
def test_montecarlo_command_on_the_table(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["montecarlo", str(DW), "--tolerance", "all=0.5", "--samples", "60", "--workers", "1",
                 "--travel", "-50", "50", "--points", "3", "--realign", "toe", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "FAILED: 0" in printed and "held at design by the re-alignment" in printed
    rows = _rows(out / "montecarlo.csv")
    assert [float(r["travel_mm"]) for r in rows] == [-50.0, 0.0, 50.0]
    design = rows[1]
    assert float(design["toe_deg_mc_std"]) < 1e-9 < float(design["camber_deg_mc_std"])


@pytest.mark.parametrize("argv, says", [
    (["sensitivity", str(DW), "--travel", "-50", "50", "--point", "lower_ball"], "'lower_ball' is not a point"),
    (["sensitivity", str(DW), "--travel", "-50", "50", "--point", "wheel_centre.w"], "'w' is not x, y or z"),
    (["sensitivity", str(DW), "--travel", "-900", "50"], "--travel: the sweep cannot reach"),
    (["sensitivity", str(DW), "--travel", "50"], "needs two values LO HI"),
    (["sensitivity", str(DW), "--travel", "10", "50"], "--travel: expected"),
    (["sensitivity", str(DW), "--travel", "-50", "50", "--points", "5"], "--points"),
    (["montecarlo", str(DW), "--travel", "-50", "50", "--samples", "2", "--tolerance", "knuckle=1"],
     "'knuckle' is not a point"),
    (["montecarlo", str(DW), "--travel", "-50", "50", "--samples", "2", "--tolerance", "wheel_centre.q=1"],
     "not x, y or z"),
    (["sensitivity", str(ROOT / "examples" / "five_link.toml"), "--realign", "toe"], "only for a hardpoint table"),
])
def test_bad_table_inputs_are_one_line_and_exit_2(capsys, argv, says):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err and "Traceback" not in err, err


@pytest.mark.slow
@pytest.mark.parametrize("realign", [None])
def test_linear_propagation_is_within_5_percent_of_10000_brute_force_samples(realign):
    """±0.5 mm uniform on every coordinate of every point; σ of camber and toe at ±100 mm: the
    linear propagation of the table sensitivities within 5 % of 10,000 rebuilt-table samples (the
    reference; a σ from 10,000 samples is itself good to ±0.7 %). ~1 min on 2 workers. The
    re-aligned runs (toe, toe+camber: 5-10 min each, too long for every CI stop) are the
    benchmark's: benchmarks/table_montecarlo.py and its committed record, which the docs read."""
    from natsynth.explore.table_mc import run_table_montecarlo

    r = run_table_montecarlo(str(DW), None, ["all=0.5"], None, "uniform", 10_000, 0, 2, None, [-100.0, 100.0], 5,
                             realign, log=lambda *a: None)
    assert r["failed"] == 0
    for q in ("camber_deg", "toe_deg"):
        b = r["bands"][q]
        for k in (0, -1):
            assert abs(b["lin_std"][k] - b["mc_std"][k]) <= 0.05 * b["mc_std"][k], (q, k, b["lin_std"], b["mc_std"])


def test_a_point_that_only_ends_a_mount_is_refused_with_the_reason(capsys):
    assert main(["sensitivity", str(DW), "--point", "spring_seat", "--travel", "-80", "80"]) == 2
    err = capsys.readouterr().err
    assert "--point spring_seat" in err and "changes no wheel metric" in err and len(err.strip().splitlines()) == 1
