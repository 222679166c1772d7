"""Homotopy continuation (synth.homotopy): Burmester's five-pose dyad against the classical
construction, two start systems agreeing, a parameter homotopy to moved poses, and the CLI."""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import read_csv_with_defaults
from natsynth.synth.core.problem import Problem
from natsynth.synth.homotopy.burmester import POSES, burmester_classical, burmester_model

from natsynth.cli import main


def _x_of(problem, xi, eta, ax, ay, poses=POSES):
    """x of the dyad model for a circle point (ξ, η) and centre point (ax, ay)."""
    x = np.zeros(problem.nx)
    lay = problem.layout
    for i, (px, py, f) in enumerate(poses):
        x[lay.entity_index["1"][i]] = [px + math.cos(f) * xi - math.sin(f) * eta,
                                       py + math.sin(f) * xi + math.cos(f) * eta]
    L = math.hypot(x[lay.entity_index["1"][0][0]] - ax, x[lay.entity_index["1"][0][1]] - ay)
    for k, v in {"ax": ax, "ay": ay, "xi": xi, "eta": eta, "L": L}.items():
        x[lay.design_index[k]] = v
    return x


def test_classical_burmester_points_solve_the_natsynth_model():
    pairs = burmester_classical()
    assert len(pairs) == 4 and np.abs(pairs.imag).max() < 1e-9   # these poses: four real pairs
    pr = Problem.from_model(burmester_model())
    for xi, eta, ax, ay in pairs.real:
        assert np.abs(pr.residual(_x_of(pr, xi, eta, ax, ay))).max() < 1e-10


def _spec_text(poses=POSES):
    P = ", ".join(f'"{i + 1}" = [{x!r}, {y!r}]' for i, (x, y, _) in enumerate(poses))
    Q = ", ".join(f'"{i + 1}" = [{x + math.cos(f)!r}, {y + math.sin(f)!r}]' for i, (x, y, f) in enumerate(poses))
    return f"""
[mechanism]
name = "burmester"
dim = 2
precision_points = ["1", "2", "3", "4", "5"]
[points.P]
prescribed = {{ {P} }}
[points.Q]
prescribed = {{ {Q} }}
[points.A]
fixed = ["ax", "ay"]
[points.1]
initial = [0.5, 0.7]
[design]
ax = {{ value = 0.3 }}
ay = {{ value = -0.4 }}
xi = {{ value = 0.5 }}
eta = {{ value = 0.7 }}
L = {{ value = 1.0 }}
[[constraint]]
kind = "local2d"
point = "1"
origin = "P"
axis = "Q"
xi = "xi"
eta = "eta"
[[constraint]]
kind = "distance"
points = ["A", "1"]
length = "L"
"""


def test_without_bertini_the_command_says_how_to_install(tmp_path, monkeypatch, capsys):
    import natsynth.synth.homotopy as synth_homotopy

    spec = tmp_path / "dyad.toml"
    spec.write_text(_spec_text())
    monkeypatch.setattr(synth_homotopy, "available", lambda: False)
    assert main(["homotopy", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'natsynth[homotopy]'" in err[0]
    assert not (tmp_path / "out").exists()


def _matches(found, classical, tol=1e-9):
    """Found rows (ξ, η, ax, ay, L) and the classical pairs (ξ, η, ax, ay) are the same set."""
    assert len(found) == len(classical)
    for c in classical.real:
        hits = [f for f in found if np.abs(f[:4] - c).max() <= tol * max(1.0, np.abs(c).max())]
        assert len(hits) == 1, (c, found)
        assert hits[0][4] > 0


@pytest.fixture(scope="module")
def td_report():
    pytest.importorskip("bertini")
    from natsynth.synth.homotopy import homotopy_solutions

    return homotopy_solutions(burmester_model(), gamma_seed=1, start_system="total_degree", workers=1)


def _design_rows(rep):
    return np.array([[s.design[k] for k in ("xi", "eta", "ax", "ay", "L")] for s in rep.real])


def test_burmester_total_degree_matches_the_classical_construction(td_report):
    rep = td_report
    assert rep.total_degree == 32 and rep.n_paths == 32
    # generic five poses: 4 centre-/circle-point pairs (L enters squared: solved for L²); the
    # other 28 paths of the total-degree start system go to infinity
    assert (rep.finite, len(rep.real), rep.singular, rep.at_infinity, rep.failed) == (4, 4, 0, 28, 0)
    assert all(s.polished for s in rep.real)
    _matches(_design_rows(rep), burmester_classical())


@pytest.mark.slow  # a whole run: kept out of the default suite's 150 s budget
def test_cli_linear_product_agrees_and_writes_solutions_csv(td_report, tmp_path, capsys):
    spec = tmp_path / "dyad.toml"
    spec.write_text(_spec_text())
    out = tmp_path / "out"
    assert main(["homotopy", str(spec), "--out", str(out), "--start-system", "linear_product",
                 "--seed", "7", "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    assert "total degree 32" in printed, printed
    assert "finite 4, real 4" in printed, printed
    assert "NOT polished" not in printed, printed
    rows = list(csv.DictReader((out / "solutions.csv").open()))
    assert len(read_csv_with_defaults(out / "solutions.csv", numeric=False)) == len(rows) == 4
    assert [k for k in rows[0]][:6] == ["solution", "ax", "ay", "xi", "eta", "L"]
    found = np.array([[float(r[k]) for k in ("xi", "eta", "ax", "ay", "L")] for r in rows])
    _matches(found, burmester_classical())
    # the same finite solutions as the total-degree run with another γ
    a = _design_rows(td_report)
    for f in found:
        assert np.abs(a - f).max(axis=1).min() < 1e-9
    summary = json.loads((out / "homotopy.json").read_text())
    assert summary["method"] == "linear_product" and summary["finite"] == 4


def test_parameter_homotopy_follows_the_poses(td_report):
    """Track the 4 solutions to moved poses and compare with the classical construction there.

    The path is the straight one through rigid poses: a detour through complex (non-rigid) poses
    may exchange two of them with the two solutions that sit at infinity for every rigid pose
    set (the generic fibre of the pose family has 10; seen when trying it)."""
    from natsynth.synth.homotopy.engine import track
    from natsynth.synth.homotopy.parameter import param_values, parametric_system

    pr = Problem.from_model(burmester_model())
    ps = parametric_system(pr, None, seed=1)
    moved = [(x + 0.05 * k, y - 0.03 * k, f + 0.02 * k) for k, (x, y, f) in enumerate(POSES)]
    p_new = param_values(parametric_system(Problem.from_model(burmester_model(moved)), None, seed=1))
    p_old = param_values(ps)
    starts = np.array([s.x_poly for s in td_report.real])
    e2 = track(ps, starts, p_old, p_new, workers=1)
    assert e2.failed == 0 and len(e2.x) == 4
    d = pr.layout.design_index
    found = np.array([[x[d[k]] for k in ("xi", "eta", "ax", "ay", "L")] for x in map(ps.from_poly_x, e2.x)])
    assert np.abs(found.imag).max() < 1e-8
    _matches(found.real, burmester_classical(moved), tol=1e-8)


def test_a_model_without_polynomial_form_is_one_line_exit_2(tmp_path, monkeypatch, capsys):
    import natsynth.synth.homotopy as synth_homotopy

    monkeypatch.setattr(synth_homotopy, "available", lambda: True)   # fails before any Bertini call
    spec = str(Path(__file__).resolve().parents[1] / "examples/five_link_curve.toml")
    assert main(["homotopy", spec, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and spec in err[0] and "linedet" in err[0]


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_dask_workers_track_the_same_endpoints_as_one_thread(td_report):
    """Paths spread over two Dask worker processes (by paths) come back as the serial track's:
    the four Burmester pairs followed to moved poses, chunk order kept."""
    pytest.importorskip("distributed")
    from dask.distributed import Client, LocalCluster
    from natsynth.synth.homotopy.distributed import chunks_of, track_targets
    from natsynth.synth.homotopy.engine import track
    from natsynth.synth.homotopy.parameter import param_values, parametric_system

    assert [(s.start, s.stop) for s in chunks_of(5, 3)] == [(0, 2), (2, 3), (3, 5)]
    ps = parametric_system(Problem.from_model(burmester_model()), None, seed=1)
    moved = [(x + 0.04 * k, y + 0.02 * k, f - 0.01 * k) for k, (x, y, f) in enumerate(POSES)]
    p_new = param_values(parametric_system(Problem.from_model(burmester_model(moved)), None, seed=1))
    starts = np.array([s.x_poly for s in td_report.real])
    serial = track(ps, starts, param_values(ps), p_new, workers=1)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            Client(cl) as client:
        [dist] = track_targets(ps, starts, param_values(ps), [p_new], client=client, n_chunks=3)
    assert dist.n_paths == 4 and dist.failed == 0 and len(dist.x) == len(serial.x) == 4
    assert np.abs(dist.x - serial.x).max() < 1e-9 * np.abs(serial.x).max()


EXAMPLE1 = Path(__file__).resolve().parents[1] / "examples/fourbar_path.toml"


def test_reduced_loop_equations_are_the_natural_coordinate_model():
    """The paper's design (natsynth's Gauss-Newton) solves the 12 reduced loop equations, and the
    map back reproduces every coordinate and design variable; a perturbed design solves neither."""
    from natsynth.synth.homotopy import path5
    from natsynth.synth.solvers.front import solve
    from natsynth.synth.synthesis import load_spec

    model = load_spec(EXAMPLE1)
    pr = Problem.from_model(model)
    d = path5.data_of(model)
    x = solve(pr, method="gn").x
    y = path5.from_model_x(pr, d, x)
    assert np.abs(path5.residual(d, y)).max() < 1e-9
    assert np.abs(path5.to_model_x(pr, d, y) - x).max() < 1e-9 * np.abs(x).max()
    y_bad = y.copy()
    y_bad[0] += 1e-3
    assert np.abs(path5.residual(d, y_bad)).max() > 1e-6
    assert path5.mhom_count() == 256 and len(path5.equations(d)) == path5.NX


BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _example1_system():
    from natsynth.synth.homotopy.parameter import parametric_system
    from natsynth.synth.solvers.front import solve
    from natsynth.synth.synthesis import load_spec

    model = load_spec(EXAMPLE1)
    pr = Problem.from_model(model)
    return model, pr, parametric_system(pr, solve(pr, method="gn").x, seed=5)


def test_stored_example1_set_solves_both_formulations():
    """The stored Example-1 set (benchmarks.homotopy_certify): distinct points, each a solution of
    natsynth's full 30-row system and, mapped, of the 12 reduced loop equations; the paper's
    design is one of the real ones; real ones come alone, complex ones with their conjugate."""
    from natsynth.synth.homotopy import path5

    model, pr, ps = _example1_system()
    d = path5.data_of(model)
    U = np.load(BENCH / "homotopy_example1_solutions.npy")
    scale = np.maximum(np.abs(U).max(axis=1), 1.0)
    for x, s in zip(U, scale):
        assert np.abs(ps.row_values(x)).max() <= 1e-10 * s**2
        y = path5.from_model_x(pr, d, ps.from_poly_x(x))
        assert np.abs(path5.residual(d, y)).max() <= 1e-8 * s
    gaps = [np.abs(U[i] - U[j]).max() / scale[i] for i in range(len(U)) for j in range(i)]
    assert min(gaps) > 1e-4
    real = np.abs(U.imag).max(axis=1) <= 1e-8 * scale
    for x in U[~real]:
        assert np.abs(U - x.conj()).max(axis=1).min() <= 1e-8 * np.abs(x).max()
    from natsynth.synth.solvers.front import solve

    paper = ps.to_poly_x(solve(pr, method="gn").x)
    assert np.abs(U[real] - paper).max(axis=1).min() <= 1e-9 * np.abs(paper).max()


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_the_longest_link_design_tracks_to_the_stored_start_set():
    """Parameter homotopy from the paper's points to the stored generic complex point: the design
    with a 1750-unit coupler (|x| = 3e6 as λ = L²) ends on one of the 36 stored starts. Unscaled
    in double precision, and scaled in double alone, this path stops (MinStepSizeReached, seen);
    the adaptive-precision retry of engine.track brings it home."""
    pytest.importorskip("bertini")
    from natsynth.synth.homotopy.engine import track
    from natsynth.synth.homotopy.parameter import StartSet, param_values

    _, _, ps = _example1_system()
    start = StartSet.load(BENCH / "homotopy_example1_start.npz")
    U = np.load(BENCH / "homotopy_example1_solutions.npy")
    k = int(np.argmax(np.abs(U).max(axis=1)))
    assert np.abs(U[k]).max() > 1e6
    e = track(ps, U[k:k + 1], param_values(ps), start.p, workers=1)
    assert e.failed == 0 and len(e.x) == 1
    assert np.abs(start.x - e.x[0]).max(axis=1).min() <= 1e-8 * np.abs(e.x[0]).max()


def test_scaled_system_has_the_same_zeros_in_scaled_unknowns():
    """engine.scaled: F_s(x / s) = F(x) / c row by row (c > 0 the largest scaled coefficient), so
    a solution stays a solution and a non-solution does not become one."""
    from natsynth.synth.homotopy.engine import _magnitude_groups, scaled

    _, _, ps = _example1_system()
    U = np.load(BENCH / "homotopy_example1_solutions.npy")
    x = U[int(np.argmax(np.abs(U).max(axis=1)))]
    s = np.maximum(np.abs(x), 1.0)
    q = scaled(ps, s)
    f, fs = ps.square_residual(x), q.square_residual(x / s)
    assert np.abs(fs).max() <= 1e-12 * np.abs(x).max()
    z = x + 0.1 * s
    ratio = ps.square_residual(z) / q.square_residual(z / s)
    assert np.all(np.isfinite(ratio)) and np.allclose(ratio, ratio.real) and np.all(ratio.real > 0)
    assert np.abs(f).max() <= 1e-8 * np.abs(x).max() ** 2
    assert sorted(len(g) for g in _magnitude_groups(np.array([[1.0], [5.0], [3e3], [2e6]]))) == [1, 1, 2]
