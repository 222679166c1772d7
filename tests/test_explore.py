"""natsynth explore: Sobol starts, merging, classification, the Dask run (two-process LocalCluster),
determinism across worker counts, a worker killed mid-run, bad input."""

from __future__ import annotations

import os
import pickle
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import read_csv_with_defaults
from natsynth.synth.synthesis import load_spec

from natsynth.cli import main
from natsynth.explore import atlas, work
from natsynth.explore.starts import sobol_starts, start_box, start_model
from natsynth.explore.topology import four_bar, grashof, ground_drives

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "fourbar_path.toml"
STARTS = 8


@pytest.fixture(scope="module")
def model():
    return load_spec(SPEC)


def test_start_box_covers_bounds_and_known_points(model):
    box = start_box(model)
    assert box.names[:6] == [f"design:{n}" for n in model.design]
    i = box.names.index("design:L1A")
    assert box.lower[i] == pytest.approx(0.0) and box.upper[i] == pytest.approx(2 * 10.44)
    j = box.names.index("entity:1:0")
    assert box.lower[j] < 0.0 and box.upper[j] > 10.0  # around A, B and the targets
    rows = sobol_starts(box, 8, 3)
    assert np.array_equal(rows, sobol_starts(box, 8, 3))
    assert not np.array_equal(rows, sobol_starts(box, 8, 4))
    assert np.all(rows >= box.lower) and np.all(rows <= box.upper)
    m = start_model(model, box, rows[0])
    assert m.design["L12"].value == rows[0][box.names.index("design:L12")]
    assert np.allclose(m.entities["2"].initial["5"], rows[0][[box.names.index("entity:2:0"),
                                                              box.names.index("entity:2:1")]])
    assert model.design["L12"].value == 5.39  # the spec's model is not touched
    ind = start_box(model, poses="independent")
    assert ind.dim == 6 + 2 * 2 * 5 and "entity:2@4:1" in ind.names
    r = sobol_starts(ind, 2, 0)[1]
    m = start_model(model, ind, r)
    cols = [ind.names.index("entity:2@4:0"), ind.names.index("entity:2@4:1")]
    assert np.allclose(m.entities["2"].initial["4"], r[cols])
    assert not np.allclose(m.entities["2"].initial["4"], m.entities["2"].initial["5"])


def test_topology_of_the_four_bar(model):
    d = ground_drives(model)
    assert [(g.pivot, g.point) for g in d] == [("A", "1"), ("B", "2")]
    fb = four_bar(model)
    assert (fb.A, fb.p1, fb.p2, fb.B) == ("A", "1", "2", "B")
    assert grashof({"ground": 10, "input": 2, "coupler": 9, "output": 8}) == "Grashof crank-rocker"
    assert grashof({"ground": 2, "input": 10, "coupler": 9, "output": 8}) == "Grashof double crank"
    assert grashof({"ground": 10, "input": 9, "coupler": 2.5, "output": 8.8}) == "Grashof double rocker"
    assert grashof({"ground": 10, "input": 6, "coupler": 5, "output": 7}).startswith("non-Grashof")


def test_merge_is_order_and_tolerance_aware():
    def rec(i, key, exact=True):
        return {"start": i, "exact": exact, "key": key, "design": {"a": key[0]}, "coordinates": {}, "size": 10.0}
    recs = [rec(3, [1.0, 2.0]), rec(0, [1.0 + 1e-9, 2.0]), rec(1, [5.0, 2.0]), rec(2, [9.0, 9.0], exact=False)]
    sols, which = atlas.merge(recs, tol=1e-6)
    assert len(sols) == 2
    assert sols[0].first_start == 0 and sols[0].starts == [0, 3]
    assert which == [0, 1, None, 0]
    assert atlas.discovery(which, sols) == [(1, 1, 0), (2, 2, 0), (3, 2, 0), (4, 2, 0)]
    sols2, _ = atlas.merge(recs, tol=1e-12)
    assert len(sols2) == 3


def test_paper_design_is_classified_with_its_branch_defect(model):
    from natsynth.synth.synthesis import synthesize

    r = synthesize(model)
    f = work.classify(model, r.design, r.coordinates)
    d0, d1 = f["drives"]
    assert d0["drive"] == "A-1" and d0["defects"] == ["branch"]
    assert d0["branches"] == [0, 0, 0, 0, 1] and len(d0["limits_deg"]) == 2
    assert d1["drive"] == "B-2" and not d1["ok"]
    assert f["grashof"] == "Grashof double rocker"
    assert 0 < f["min_transmission_deg"] < 90
    assert f["link_ratio"] == pytest.approx(10.0 / 2.5017144870988592, rel=1e-6)
    assert len(f["curve"]) > 50


def test_a_start_that_raises_is_recorded(model, monkeypatch):
    import sys

    def boom(*a, **k):
        raise np.linalg.LinAlgError("singular")
    monkeypatch.setattr(sys.modules["natsynth.synth.synthesis"], "synthesize", boom)
    box = start_box(model)
    recs = work.solve_batch(model, box, sobol_starts(box, 2, 0), 10)
    assert [r["start"] for r in recs] == [10, 11]
    assert all(r["status"] == "error" and "singular" in r["message"] for r in recs)


def _strip(recs):
    """A batch's records without their clock (repr: NaN equals NaN, floats compared bit for bit)."""
    return [repr({k: v for k, v in r.items() if k not in ("time_s", "trace")}) for r in recs]


def test_reused_problem_gives_the_records_of_a_fresh_compile(model):
    """Every start bound to the model's compiled set-up (work.start_problem) gives exactly the
    records of compiling every start (reuse=False, the path before): same designs, same stops."""
    box = start_box(model, 1.0, "rigid")
    rows = sobol_starts(box, 12, 3)
    assert work.base_problem(model) is not None
    before = pickle.dumps(model)
    fresh = work.solve_batch(model, box, rows, 0, kernel="numpy", reuse=False)
    reused = work.solve_batch(model, box, rows, 0, kernel="numpy", reuse=True)
    assert _strip(fresh) == _strip(reused)
    assert pickle.dumps(model) == before  # the starts share the model's parts (share=True): untouched
    assert sum(r["exact"] for r in fresh) >= 1 and {r["kernel"] for r in reused} == {"numpy"}


def test_starts_take_the_model_verdict_structure(model):
    """A start's problem takes the roles and plan its base built (outcome.prepare_verdict) and
    judges exactly as a fresh compile of the start does: the whole assessment, warnings included."""
    from natsynth.synth.core.problem import Problem
    from natsynth.synth.synthesis import synthesize

    base = work.base_problem(model)
    box = start_box(model, 1.0, "rigid")
    for row in sobol_starts(box, 4, 5):
        m = start_model(model, box, row)
        p = work.start_problem(base, m)
        assert p._verdict_plan is base[0]._verdict_plan and p._instance_roles is base[0]._instance_roles
        a, b = synthesize(p, kernel="numpy"), synthesize(Problem.from_model(m), kernel="numpy")
        assert repr(a.assessment.to_dict()) == repr(b.assessment.to_dict())
        assert a.warnings == b.warnings


def test_a_start_dependent_constant_compiles_every_start():
    """An anchor without a reference takes its constant from the start values: no shared problem
    (base_problem None), every start compiled on its own, as before."""
    m = load_spec(ROOT / "examples" / "fourbar_path_free_pivots.toml")
    assert work.base_problem(m) is not None
    for d in m.constraints:
        if d.kind == "anchor":
            d.fields.pop("reference", None)
    assert work.base_problem(m) is None
    box = start_box(m)
    assert len(work.solve_batch(m, box, sobol_starts(box, 2, 0), 0, kernel="numpy")) == 2


@pytest.mark.parametrize("env, warm, expected", [
    ("numpy", True, "numpy"), ("compiled", False, "compiled"), ("auto", True, "compiled"),
    (None, True, "compiled"), (None, False, "numpy"), ("auto", False, "numpy")])
def test_the_run_kernel_is_decided_once_by_the_one_rule(env, warm, expected, monkeypatch):
    """Unset means auto for explore: the kernel when its cache is warm, else numpy for the run
    (and one background build, stubbed here) — a first-ever run compiles nothing."""
    pytest.importorskip("numba")
    from natsynth.synth.solvers import compiled

    from natsynth.explore.explore import run_kernel

    monkeypatch.setattr(compiled, "_state", {**compiled._state, "auto": None})
    monkeypatch.setattr(compiled, "warm", lambda: warm)
    monkeypatch.setattr(compiled, "build_in_background", lambda: True)
    if env is None:
        monkeypatch.delenv("NATSYNTH_KERNEL", raising=False)
    else:
        monkeypatch.setenv("NATSYNTH_KERNEL", env)
    assert run_kernel() == expected
    assert run_kernel("numpy") == "numpy"


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_numpy_and_the_kernel_give_the_same_atlas(model, monkeypatch, tmp_path):
    """The same seed with every start on numpy and on the compiled kernel: the same designs in the
    same order with the same verdicts (the files write 9 significant digits; the kernel's designs
    agree with numpy's to ~1e-12 relative, tests/test_kernel.py)."""
    pytest.importorskip("numba")
    import serial_cluster

    serial_cluster.install(monkeypatch)
    runs = {}
    for k in ("numpy", "compiled"):
        monkeypatch.setenv("NATSYNTH_KERNEL", k)
        runs[k] = _explore(model, tmp_path / k, prove=0)[0]
        assert (tmp_path / k / "run.json").read_text().count(f'"{k}"') == 2
    for f in ("solutions.csv", "discovery.csv", "summary.json"):
        a, b = ((tmp_path / k / f).read_text() for k in runs)
        assert a.replace(str(tmp_path / "numpy"), "") == b.replace(str(tmp_path / "compiled"), ""), f
    assert runs["numpy"]["distinct_solutions"] >= 1


def test_default_batch_keeps_the_task_overhead_small_and_every_worker_busy():
    """Batches hold at least the starts that make Dask's cost per task ≤ OVERHEAD_SHARE of the
    task (the measured TASK_OVERHEAD_S against START_S), unless that would leave a worker without
    a task; never more than one worker's share, at most 64 when there is plenty."""
    import math

    from natsynth.explore import explore as ex

    least = math.ceil(ex.TASK_OVERHEAD_S / (ex.OVERHEAD_SHARE * ex.START_S))
    for n in (1, 3, 8, 30, 100, 500, 2000, 100_000):
        for w in (1, 2, 3, 8):
            b = ex.default_batch(n, w)
            share = math.ceil(n / w)
            assert min(least, share) <= b <= max(share, 1), (n, w, b)
            assert b <= max(64, least), (n, w, b)
            assert ex.TASK_OVERHEAD_S / (b * ex.START_S) <= ex.OVERHEAD_SHARE or b == share, (n, w, b)


def test_task_bounds_split_the_starts_evenly_over_the_workers():
    """Without --batch: every start once, in order, sizes within one of each other, and a task
    count that is a multiple of the workers (no worker left with the one last task), at most
    workers - 1 tasks more than default_batch's size makes; with --batch: exactly that size."""
    import math

    from natsynth.explore import explore as ex

    for n in (1, 3, 8, 30, 100, 256, 500, 2000, 100_000):
        for w in (1, 2, 3, 8):
            b = ex.task_bounds(n, w)
            assert b[0][0] == 0 and b[-1][1] == n and all(p[1] == q[0] for p, q in zip(b, b[1:])), (n, w)
            sizes = [j - i for i, j in b]
            assert min(sizes) >= 1 and max(sizes) - min(sizes) <= 1, (n, w, sizes)
            made = math.ceil(n / ex.default_batch(n, w))
            assert len(b) % w == 0 or len(b) == n, (n, w, len(b))
            assert made <= len(b) <= made + w - 1, (n, w, len(b), made)
    # the case of benchmarks/explore_kernel.json: 13 tasks of 20 were 7 against 6 on 2 workers
    assert sorted(j - i for i, j in ex.task_bounds(256, 2)) == [18] * 10 + [19] * 4   # 14 tasks: 7 a worker
    assert [j - i for i, j in ex.task_bounds(256, 1)] == [32] * 8
    assert ex.task_bounds(50, 2, batch=20) == [(0, 20), (20, 40), (40, 50)]
    assert ex.task_bounds(0, 2) == []


# -- the Dask runs ------------------------------------------------------------------------------
def _explore(model, out, **kw):
    from natsynth.explore.explore import explore

    lines: list[str] = []
    s = explore(model, str(SPEC), str(out), STARTS, seed=7, log=lines.append, **kw)
    return s, lines


@pytest.fixture(scope="module")
def cluster2():
    """One two-process LocalCluster for the module (starting one costs seconds)."""
    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=50)
    yield cluster
    cluster.close()


@pytest.fixture(scope="module")
def two_workers(model, cluster2, tmp_path_factory):
    out = tmp_path_factory.mktemp("ex") / "two"
    s, lines = _explore(model, out, scheduler=cluster2.scheduler_address, batch=2, prove=1)
    return out, s, lines


def test_two_worker_run_writes_a_complete_atlas(two_workers):
    out, s, lines = two_workers
    assert sorted(p.name for p in out.iterdir()) == ["atlas.png", "discovery.csv", "discovery.csv.json",
                                                      "manifest.json", "proofs", "report.html", "run.json",
                                                      "solutions.csv", "solutions.csv.json", "summary.json"]
    # report.html: the count of defect-free designs first, one atlas row per distinct solution
    page = (out / "report.html").read_text()
    verdict = "pass" if s["defect_free"] else "fail"
    assert f'class="verdict {verdict}"' in page
    assert f"{s['defect_free']} of {s['distinct_solutions']} distinct exact solutions" in page
    rows = (out / "solutions.csv").read_text().splitlines()
    head = rows[0].split(",")
    assert head[:4] == ["id", "starts_found", "first_start", "defect_free"]
    assert {"L1A", "L12", "L2B", "L13", "L23", "W", "grashof", "mirror_of"} <= set(head)
    assert len(rows) - 1 == s["distinct_solutions"] >= 1
    assert sum(int(r.split(",")[1]) for r in rows[1:]) == s["exact"]
    assert (out / "discovery.csv").read_text().splitlines()[-1].startswith(f"{STARTS},{s['distinct_solutions']},")
    # any CSV reader, defaults only (tests/conftest.py); solutions.csv has text columns (defects, grashof)
    assert read_csv_with_defaults(out / "discovery.csv").shape == (STARTS, 3)
    sol = read_csv_with_defaults(out / "solutions.csv", numeric=False)
    assert len(sol) == s["distinct_solutions"] and sol["starts_found"].dtype.kind == "i"
    assert any(line.startswith("DEFECT-FREE:") for line in lines)
    proof = next((out / "proofs").iterdir())
    assert (proof / "model.xml").read_text().startswith("<mujoco")
    assert (out / "atlas.png").stat().st_size > 5000
    # nothing left behind next to --out but its output sets (natsynth.outputset): the one it shows
    assert sorted(p.name for p in out.parent.iterdir()) == ["two", "two.sets"]
    assert sorted(p.name for p in (out.parent / "two.sets").iterdir() if not p.name.startswith(".")) == \
        [os.path.basename(os.readlink(out))]


def _frozen() -> int:
    import gc

    return gc.get_freeze_count()


def test_a_worker_freezes_its_heap_at_its_first_task_and_nothing_else_does(cluster2):
    """cluster._call: in a worker the objects alive at its first task leave the collector's view
    (gc.freeze, once); called in this process (not a worker) it changes nothing."""
    import gc

    from distributed import Client

    from natsynth.explore import cluster

    before = gc.get_freeze_count()
    assert cluster._call(_frozen, None) == before and not cluster._FROZEN
    with Client(cluster2) as c:
        for w in c.scheduler_info()["workers"]:
            assert c.submit(cluster._call, _frozen, None, workers=[w], pure=False).result() > 1000, w
    assert gc.get_freeze_count() == before


def _profile_enabled() -> bool:
    import dask

    return bool(dask.config.get("distributed.worker.profile.enabled"))


def _lean_settings() -> list:
    import dask
    import distributed  # noqa: F401 - its defaults join dask's configuration on import

    return [dask.config.get(k) for k in ("distributed.worker.profile.enabled", "distributed.admin.tick.interval",
                                         "distributed.admin.system-monitor.interval")]


def _periods(dask_scheduler) -> list:
    return [dask_scheduler.periodic_callbacks[k].callback_time for k in ("tick", "monitor")]


def test_the_lean_cluster_settings_hold_inside_only():
    from natsynth.explore import cluster

    before = _lean_settings()
    with cluster.lean_cluster():
        assert _lean_settings() == [False, "1s", "5s"] == list(cluster.LEAN.values())
    assert _lean_settings() == before and before[0] is True


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_explore_workers_take_no_statistical_profile():
    """cluster.client's LocalCluster workers run without Dask's 10 ms stack sampler (10-20 % of a
    start's CPU), with the 1 s tick and the 5 s system monitor, and the scheduler made with them;
    the settings do not leak into this process."""
    from natsynth.explore import cluster

    with cluster.client(workers=1) as c:
        assert list(c.run(_profile_enabled).values()) == [False]
        assert list(c.run(_lean_settings).values()) == [[False, "1s", "5s"]]
        assert c.run_on_scheduler(_periods) == [1000, 5000]   # ms, the scheduler's own callbacks
    assert _profile_enabled()


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_one_worker_gives_the_same_atlas(model, two_workers, tmp_path):
    out2, s2, _ = two_workers
    out1 = tmp_path / "one"
    s1, _ = _explore(model, out1, workers=1, batch=5, prove=1)
    for f in ("solutions.csv", "discovery.csv", "summary.json"):
        assert (out1 / f).read_text() == (out2 / f).read_text(), f


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_a_killed_worker_is_replaced_and_the_atlas_is_complete(model, cluster2, two_workers, tmp_path):
    """A worker process killed mid-run: distributed re-runs its tasks, the atlas is the same."""
    from distributed import Client

    out2, _, _ = two_workers
    with Client(cluster2) as c:
        pids = list(c.run(os.getpid).values())
        result: dict = {}
        t = threading.Thread(target=lambda: result.update(s=_explore(
            model, tmp_path / "killed", scheduler=cluster2.scheduler_address, batch=1, prove=1)))
        t.start()
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # kill once tasks are running on the workers
            if any(c.processing().values()):
                break
            time.sleep(0.05)
        time.sleep(0.5)
        os.kill(pids[0], signal.SIGKILL)
        t.join(300)
        assert not t.is_alive() and "s" in result
        assert pids[0] not in c.run(os.getpid).values()
    for f in ("solutions.csv", "discovery.csv"):
        assert (tmp_path / "killed" / f).read_text() == (out2 / f).read_text(), f


# -- bad input: one line, exit 2 ----------------------------------------------------------------
@pytest.mark.parametrize("args, word", [
    (["explore", "nope.toml", "--starts", "5", "--out", "X"], "file not found"),
    (["explore", str(SPEC), "--method", "multistart", "--starts", "0", "--out", "X"], "--starts 0"),
    (["explore", str(SPEC), "--method", "multistart", "--starts", "-4", "--out", "X"], "--starts -4"),
    (["explore", str(SPEC), "--method", "multistart", "--starts", "2000000000", "--out", "X"], "--starts 2000000000"),
    (["explore", str(SPEC), "--method", "multistart", "--starts", "5", "--workers", "0", "--out", "X"], "--workers 0"),
    (["explore", str(SPEC), "--method=multistart", "--starts", "5", "--scheduler", "nonsense", "--out", "X"],
     "--scheduler"),
    (["explore", str(SPEC), "--method", "multistart", "--starts", "5", "--out", "/proc/natsynth/out"], "--out"),
])
def test_bad_input_is_one_line_exit_2(args, word, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0], err
    assert not (tmp_path / "X").exists()


def test_unreachable_scheduler_is_one_line_exit_2(capsys, tmp_path, monkeypatch):
    from natsynth.explore import cluster

    # the deadline is the documented 10 s; a refused port is retried until it: 1 s here
    monkeypatch.setattr(cluster, "SCHEDULER_TIMEOUT_S", 1.0)
    t0 = time.monotonic()
    code = main(["explore", str(SPEC), "--method=multistart", "--starts", "5", "--scheduler", "tcp://127.0.0.1:9",
                 "--out", str(tmp_path / "o")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach the scheduler" in err[0]
    assert time.monotonic() - t0 < 60
    assert not (tmp_path / "o").exists()


@pytest.mark.slow  # a fast test of the same path stays in the default set
def test_montecarlo_on_the_cluster_counts_every_sample(cluster2, tmp_path):
    from natsynth.explore.montecarlo import run_montecarlo

    five = ROOT / "examples" / "five_link.toml"
    lines: list[str] = []
    tol = {"3.y": 0.5, "1.z": 0.001}  # 500 mm on 3.y: some samples cannot assemble
    code = run_montecarlo(load_spec(five), str(five), str(tmp_path / "mc"), tol, "uniform", 6, seed=2,
                          scheduler=cluster2.scheduler_address, points=3, log=lines.append)
    assert code == 0
    text = "\n".join(lines)
    ok = int(text.split("assembled and swept: ")[1].split(";")[0])
    failed = int(text.split("FAILED: ")[1].split()[0])
    assert ok + failed == 6 and failed >= 1
    rows = (tmp_path / "mc" / "failed_samples.csv").read_text().splitlines()
    assert len(rows) == 1 + failed
    assert (tmp_path / "mc" / "montecarlo.csv").read_text().startswith("travel_mm,camber_deg_nominal")
    assert len(read_csv_with_defaults(tmp_path / "mc" / "montecarlo.csv")) == 3
    assert len(read_csv_with_defaults(tmp_path / "mc" / "failed_samples.csv", numeric=False)) == failed


def test_montecarlo_bad_tolerance_is_one_line_exit_2(capsys):
    five = ROOT / "examples" / "five_link.toml"
    assert main(["montecarlo", str(five), "--tolerance", "6=1", "--samples", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a fixed point" in err[0]
    assert main(["montecarlo", str(five), "--tolerance", "1=1", "--samples", "0"]) == 2
