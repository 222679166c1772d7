"""The real nine-point instance (examples/fourbar_path_nine_points.toml) solved from the stored
generic set on Dask (``python -m benchmarks.ninepoint instance``; module doc of benchmarks.ninepoint)."""

from __future__ import annotations

import collections
import json
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "fourbar_path_nine_points.toml"


def _run(workers: int, model, p: np.ndarray):
    """Track on the cluster, then classify the real solutions on it: (instance, report, times)."""
    from dask.distributed import Client, LocalCluster
    from natsynth.synth.homotopy import ninepoint_model as nm
    from natsynth.synth.homotopy import ninepoint_solve as ns

    t0 = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            Client(cl) as client:
        t_up = time.perf_counter() - t0
        inst = ns.solve(p, client=client, batch=96)
        print(f"  tracked {inst.n_paths} paths in {inst.seconds:.0f} s: {len(inst.x)} solutions, "
              f"{int(inst.real.sum())} real, load {os.getloadavg()[0]:.1f}", flush=True)
        load_tracked = os.getloadavg()
        t1 = time.perf_counter()
        rep = nm.model_report(model, inst, client=client)
        t_cls = time.perf_counter() - t1
        print(f"  classified in {t_cls:.0f} s", flush=True)
    return inst, rep, {"cluster_start_s": t_up, "classify_s": t_cls, "load_after_tracking": load_tracked}


def _atlas(model, rep, out: Path, panels: int = 24) -> dict:
    """atlas.png of the real solutions (defect-free first; one naming per four-bar: the crank
    A-1 as declared, so each panel is a distinct design), by the explore command's own classify
    and plot."""
    from natsynth.explore import atlas, plots
    from natsynth.explore.work import classify, size_of

    real = [s for s in rep.real if s.polished]
    real.sort(key=lambda s: (not s.flags.get("defect_free"), s.flags["triple"], s.flags["cognate"], s.flags["swapped"]))
    sols = []
    for k, s in enumerate(real[:panels]):
        a = atlas.Solution(np.asarray(list(s.design.values())), s.design, s.coordinates, k,
                           size_of(s.coordinates[model.precision_points[0]]), starts=[k],
                           flags=classify(model, s.design, s.coordinates), id=k + 1)
        sols.append(a)
    out.mkdir(parents=True, exist_ok=True)
    plots.atlas_png(sols, model, str(out / "atlas.png"), max_panels=panels)
    return {"atlas": str(out / "atlas.png"), "panels": len(sols)}


def instance(workers: int, out: Path) -> dict:
    from natsynth.synth import load_spec
    from natsynth.synth.core.problem import Problem
    from natsynth.synth.homotopy import ninepoint_model as nm
    from natsynth.synth.solvers.front import solve

    rec = {"date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "cores": os.cpu_count(),
           "load_before": os.getloadavg(), "workers": workers, "spec": str(SPEC.relative_to(ROOT))}
    model = load_spec(SPEC)
    p = nm.parameters(model)
    inst, rep, times = _run(workers, model, p)
    rec.update(times)
    rec.update(solve_s=inst.seconds,
               paths=inst.n_paths, regular_endpoints=inst.tracked_ok, singular=inst.singular,
               diverged=inst.diverged, failed=inst.failed, merged_into_known_orbit=inst.merged,
               recovered_by_second_route=inst.recovered, lost=inst.lost,
               solutions=len(inst.x), cognate_triples=inst.triples,
               max_relative_residual=float(inst.residual.max()), real=int(inst.real.sum()),
               real_triples=int(len(np.unique(inst.orbit[inst.real]))))
    real = rep.real
    rec.update(model_max_residual=max(s.full_residual for s in rep.solutions),
               model_satisfies_full=rep.finite, real_polished=sum(s.polished for s in real),
               defect_free=sum(bool(s.flags.get("defect_free")) for s in real),
               grashof=dict(collections.Counter(str(s.flags.get("grashof")) for s in real)),
               defects=dict(collections.Counter("+".join(s.flags.get("defects") or []) or "none" for s in real)))
    pr = Problem.from_model(model)
    built = nm.from_model_x(pr, nm.precision_points(model), solve(pr, method="gn").x)
    d = np.abs(inst.x - built).max(axis=1) / (1 + np.abs(built).max())
    rec["hand_built_found"] = bool(d.min() <= 1e-8)
    rec["hand_built_distance_rel"] = float(d.min())
    rec.update(_atlas(model, rep, out.with_suffix("")))
    rec["load_after"] = os.getloadavg()
    out.write_text(json.dumps(rec, indent=2) + "\n")
    return rec
