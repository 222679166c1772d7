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


def _classify(client, model, real: list, budget: float, chunk: int = 4) -> tuple[int, float]:
    """atlas_flags of the real solutions in Dask tasks until all are done or ``budget`` seconds
    pass (the rest cancelled): (classified, seconds)."""
    from dask.distributed import as_completed
    from natsynth.synth.homotopy import ninepoint_model as nm

    t0 = time.perf_counter()
    parts = [real[i:i + chunk] for i in range(0, len(real), chunk)]
    futs = client.map(nm._flags, [model] * len(parts), [[(s.design, s.coordinates) for s in q] for q in parts],
                      pure=False)
    where = {f.key: q for f, q in zip(futs, parts)}
    done = 0
    try:
        for fut in as_completed(futs, timeout=budget):
            for s, f in zip(where[fut.key], fut.result()):
                s.flags.update(f)
            done += len(where[fut.key])
            print(f"  classified {done}/{len(real)} in {time.perf_counter() - t0:.0f} s", flush=True)
    except TimeoutError:
        client.cancel(futs)
    return done, time.perf_counter() - t0


def _run(workers: int, model, p: np.ndarray, rec: dict, out: Path, budget: float):
    """Track on the cluster (the record written at once), then classify the real solutions on it
    within ``budget`` seconds: (instance, report)."""
    from dask.distributed import Client, LocalCluster
    from natsynth.synth.homotopy import ninepoint_model as nm
    from natsynth.synth.homotopy import ninepoint_solve as ns

    t0 = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            Client(cl) as client:
        rec["cluster_start_s"] = time.perf_counter() - t0
        inst = ns.solve(p, client=client, batch=96, log=print)
        rec["load_after_tracking"] = os.getloadavg()
        print(f"  tracked {inst.n_paths} paths in {inst.seconds:.0f} s: {len(inst.x)} solutions, "
              f"{int(inst.real.sum())} real, load {os.getloadavg()[0]:.1f}", flush=True)
        rep = nm.model_report(model, inst, classify=False)
        _tracked(rec, inst, rep, model)
        out.write_text(json.dumps(rec, indent=2) + "\n")
        real = [s for s in rep.real if s.polished]
        done, secs = _classify(client, model, real, budget)
        rec.update(classified=done, classify_s=secs, classify_budget_s=budget, load_after_classify=os.getloadavg())
    return inst, rep


def _tracked(rec: dict, inst, rep, model) -> None:
    from natsynth.synth.core.problem import Problem
    from natsynth.synth.homotopy import ninepoint_model as nm
    from natsynth.synth.homotopy import ninepoint_solve as ns
    from natsynth.synth.solvers.front import solve

    rec.update(solve_s=inst.seconds,
               paths=inst.n_paths, regular_endpoints=inst.tracked_ok, singular=inst.singular,
               diverged=inst.diverged, failed=inst.failed, merged_into_known_orbit=inst.merged,
               settled_by_retrack_or_endgame=inst.recovered, lost=inst.lost, at_infinity=inst.at_infinity,
               singular_ends=inst.singular_ends, suspect_paths=inst.paths, checks=inst.notes,
               complete=inst.complete, verdict=ns.account(inst)[1],
               settled_by_endgame=sum(d["how"] == "endgame" for d in inst.paths),
               settled_by_tight_rule=sum(d["how"].startswith("tight") for d in inst.paths),
               solutions=len(inst.x), cognate_triples=inst.triples,
               max_relative_residual=float(inst.residual.max()), real=int(inst.real.sum()),
               real_triples=int(len(np.unique(inst.orbit[inst.real]))),
               model_max_residual=max(s.full_residual for s in rep.solutions), model_satisfies_full=rep.finite,
               real_polished=sum(s.polished for s in rep.real))
    pr = Problem.from_model(model)
    built = nm.from_model_x(pr, nm.precision_points(model), solve(pr, method="gn").x)
    d = np.abs(inst.x - built).max(axis=1) / (1 + np.abs(built).max())
    rec["hand_built_found"] = bool(d.min() <= 1e-8)
    rec["hand_built_distance_rel"] = float(d.min())


def instance(workers: int, out: Path, budget: float = 1500.0) -> dict:
    from natsynth.synth import load_spec
    from natsynth.synth.homotopy import ninepoint_model as nm

    rec = {"date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "cores": os.cpu_count(),
           "load_before": os.getloadavg(), "workers": workers, "spec": str(SPEC.relative_to(ROOT))}
    model = load_spec(SPEC)
    inst, rep = _run(workers, model, nm.parameters(model), rec, out, budget)
    real = [s for s in rep.real if "defect_free" in s.flags]
    rec.update(defect_free=sum(bool(s.flags.get("defect_free")) for s in real),
               grashof=dict(collections.Counter(str(s.flags.get("grashof")) for s in real)),
               defects=dict(collections.Counter("+".join(s.flags.get("defects") or []) or "none" for s in real)))
    out.write_text(json.dumps(rec, indent=2) + "\n")
    from natsynth.explore.homotopy_atlas import draw

    t0 = time.perf_counter()
    rep.solutions = [s for s in rep.solutions if not s.real or "defect_free" in s.flags]
    folder = out.with_suffix("")
    folder.mkdir(parents=True, exist_ok=True)
    rec["atlas_panels"] = draw(model, rep, folder / "atlas.png", 8)
    rec.update(atlas=str((folder / "atlas.png").relative_to(ROOT)), atlas_s=time.perf_counter() - t0,
               load_after=os.getloadavg())
    out.write_text(json.dumps(rec, indent=2) + "\n")
    return rec
