"""Example 1 (examples/fourbar_path.toml, paper pivots): the finite solution set, certified.

    python -m benchmarks.homotopy_certify --reduced Y1.npy Y2.npy --monodromy START.npz [--seed 5]
    python -m benchmarks.homotopy_certify --solve-reduced 1 2          # runs the reduced solves too

Independent computations of the same set, compared point by point in natsynth's unknowns:

* the reduced loop equations (synth/homotopy/path5.py, 12 unknowns) solved ab initio from
  Bertini's 2-homogeneous start system (256 paths) with two random γ (seeds);
* natsynth's own 26-unknown system by monodromy (an earlier StartSet at the real target);
* the union, tracked by natsynth's parameter homotopy to a random complex point p* (the stored
  start set, ``benchmarks/homotopy_example1_start.npz``) and back to the real target by two
  routes (direct, and through another random point), and once around a fresh monodromy loop
  at p*: the same finite set must come back and the loop must add nothing.

Every real solution is polished with natsynth's Gauss-Newton and classified with the atlas
checks. Writes ``--out/homotopy_example1.json``, the start set and the solutions at the real
target (``homotopy_example1_solutions.npy``, natsynth's polynomial unknowns).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from natsynth.synth.core.problem import Problem

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples/fourbar_path.toml"


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(1.0, np.abs(b).max()))


def compare(a: np.ndarray, b: np.ndarray, tol: float = 1e-6) -> dict:
    """How many points of each set have no partner in the other (relative max-norm ``tol``)."""
    only_a = [i for i, x in enumerate(a) if not any(_rel(x, y) <= tol for y in b)]
    only_b = [i for i, y in enumerate(b) if not any(_rel(y, x) <= tol for x in a)]
    return {"n_a": len(a), "n_b": len(b), "only_a": only_a, "only_b": only_b, "same": not only_a and not only_b}


def union(sets: list[np.ndarray], tol: float = 1e-6) -> np.ndarray:
    out: list[np.ndarray] = []
    for s in sets:
        for x in s:
            if not any(_rel(x, y) <= tol for y in out):
                out.append(x)
    return np.array(out)


def _equilibrated_cond(J: np.ndarray, x: np.ndarray) -> float:
    """Condition number of J with columns scaled by the unknowns' sizes and rows normalised: a
    design with 1750-unit links is not 'singular' merely because λ = L² is 3e6."""
    Jc = J * np.maximum(np.abs(x), 1.0)[None, :]
    Jc = Jc / np.maximum(np.abs(Jc).max(axis=1, keepdims=True), 1e-300)
    return float(np.linalg.cond(Jc))


def main(argv: list[str] | None = None) -> int:
    from natsynth.synth.homotopy import _polish, _sort, path5
    from natsynth.synth.homotopy.classify import atlas_flags
    from natsynth.synth.homotopy.engine import track
    from natsynth.synth.homotopy.parameter import (
        StartSet,
        _Jac,
        _random_params,
        param_values,
        parametric_system,
        track_via,
    )
    from natsynth.synth.solvers.front import solve
    from natsynth.synth.synthesis import load_spec

    ap = argparse.ArgumentParser(prog="benchmarks.homotopy_certify")
    ap.add_argument("--reduced", nargs="*", default=[], help="saved reduced solutions (.npy, (n, 12) complex)")
    ap.add_argument("--solve-reduced", nargs="*", type=int, default=[], help="γ seeds to solve the reduced system with")
    ap.add_argument("--solutions", help="a solution set at the real target in natsynth's unknowns (.npy)")
    ap.add_argument("--monodromy", help="a StartSet .npz of natsynth's monodromy at the real target")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "benchmarks"))
    a = ap.parse_args(argv)
    np.seterr(all="ignore")
    t00 = time.perf_counter()
    out = Path(a.out)
    model = load_spec(SPEC)
    pr = Problem.from_model(model)
    d = path5.data_of(model)
    ps = parametric_system(pr, solve(pr, method="gn").x, seed=a.seed)
    p_real = param_values(ps)
    res: dict = {"spec": "examples/fourbar_path.toml", "runs": {}, "comparisons": {}}
    sets: dict[str, np.ndarray] = {}
    for f in a.reduced:
        sets[f"reduced {Path(f).stem}"] = np.load(f)
    for s in a.solve_reduced:
        r = path5.solve(d, "multihomogeneous", s, workers=a.workers)
        res["runs"][f"reduced seed {s}"] = {"paths": r.n_paths, "finite": len(r.x), "at_infinity": r.at_infinity,
                                            "failed": r.failed, "singular": r.singular, "seconds": round(r.seconds, 1)}
        print(f"reduced seed {s}: {res['runs'][f'reduced seed {s}']}", flush=True)
        sets[f"reduced seed {s}"] = r.x
    natural: dict[str, np.ndarray] = {}
    for k, y in sets.items():
        natural[k] = np.array([ps.to_poly_x(path5.to_model_x(pr, d, v)) for v in y])
    if a.monodromy:
        st = StartSet.load(a.monodromy)
        if np.abs(st.p - p_real).max() > 1e-12:
            raise SystemExit(f"{a.monodromy}: not a set at the real target parameters")
        natural["natsynth monodromy"] = st.x
    if a.solutions:
        natural[f"stored {Path(a.solutions).name}"] = np.load(a.solutions)
    keys = list(natural)
    for i, ka in enumerate(keys):
        for kb in keys[i + 1:]:
            res["comparisons"][f"{ka} vs {kb}"] = compare(natural[ka], natural[kb])
    U = union(list(natural.values()))
    full = [float(np.abs(ps.row_values(x)).max() / max(1.0, np.abs(x).max()) ** 2) for x in U]
    res["union"] = {"n": len(U), "max_full_residual": max(full)}
    np.save(out / "homotopy_example1_solutions.npy", U)   # at the real target (polynomial unknowns)
    print(f"union: {len(U)} solutions, max full residual {max(full):.2e}", flush=True)
    # natsynth's parameter homotopy: to a generic complex p* (the stored start set) and back
    rng = np.random.default_rng(a.seed)
    p_star = _random_params(p_real, rng)
    e1 = track(ps, U, p_real, p_star, a.workers)
    start = StartSet(p_star, e1.x, list(ps.params), ps.R, list(ps.names), 0, [len(e1.x)], e1.n_paths)
    start.save(out / "homotopy_example1_start.npz")
    res["to_generic"] = {"paths": e1.n_paths, "finite": len(e1.x), "at_infinity": e1.at_infinity,
                         "failed": e1.failed, "seconds": round(e1.seconds, 1)}
    print(f"to p*: {res['to_generic']}", flush=True)
    back = track(ps, start.x, p_star, p_real, a.workers)
    res["back_direct"] = {"paths": back.n_paths, "finite": len(back.x), "failed": back.failed,
                          "seconds": round(back.seconds, 1), **compare(back.x, U)}
    via, n_via = track_via(ps, start, np.random.default_rng(a.seed + 1), a.workers)
    res["back_via_random_point"] = {"paths": n_via, "finite": len(via.x), "failed": via.failed, **compare(via.x, U)}
    print(f"back: {res['back_direct']['same']}, via: {res['back_via_random_point']['same']}", flush=True)
    # one fresh monodromy loop at p*
    p1, p2 = _random_params(p_star, rng), _random_params(p_star, rng)
    l1 = track(ps, start.x, p_star, p1, a.workers)
    l2 = track(ps, l1.x, p1, p2, a.workers)
    l3 = track(ps, l2.x, p2, p_star, a.workers)
    loop = compare(l3.x, start.x)
    res["fresh_loop_at_generic"] = {"paths": l1.n_paths + l2.n_paths + l3.n_paths, "returned": len(l3.x),
                                    "new": len(loop["only_a"]), "missing": len(loop["only_b"])}
    print(f"fresh loop: {res['fresh_loop_at_generic']}", flush=True)
    # classify
    jac = _Jac(ps)
    conds = [_equilibrated_cond(jac(y, p_real)[1][:, :ps.nx], y) for y in U]
    sols = [_sort(pr, ps, y, c > 1e10) for y, c in zip(U, conds)]
    real = []
    for s in sols:
        if s.real and s.satisfies_full:
            _polish(pr, s)
            s.flags = atlas_flags(model, s.design, s.coordinates) if s.polished else {}
            real.append(s)
    real.sort(key=lambda s: max(abs(v) for v in s.design.values()))
    res["counts"] = {"finite": sum(s.satisfies_full for s in sols), "real": len(real),
                     "complex": sum(s.satisfies_full and not s.real for s in sols),
                     "singular": sum(s.singular for s in sols), "max_jacobian_condition": max(conds),
                     "defect_free": sum(bool(s.flags.get("defect_free")) for s in real)}
    res["real"] = [{"design": s.design, "polished": s.polished, "max_abs_x": float(np.abs(s.x).max()),
                    **{k: v for k, v in s.flags.items()}} for s in real]
    res["seconds"] = round(time.perf_counter() - t00, 1)
    (out / "homotopy_example1.json").write_text(json.dumps(res, indent=1, default=float) + "\n")
    for k, s in enumerate(real):
        f = s.flags
        print(k, " ".join(f"{n} {v:.4f}" for n, v in s.design.items()), "|", " ".join(f.get("defects") or []) or "none",
              "|", f.get("grashof"), "| mu", f.get("transmission_min_deg"), flush=True)
    print(json.dumps(res["counts"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
