"""Suspension sweep benchmark: an 81-point wheel-travel sweep with every metric, solver side
(synth.suspension.metrics.solver_curves on a hardpoint file), against a hand-written scipy least_squares
per-point sweep of the same model measured in the same run.

    python benchmarks/suspension_sweep.py [--file examples/suspensions/double_wishbone.toml] [--repeats 5]

The baseline: unknowns = upright pose (wheel centre, rotation vector: 6 numbers) per station;
residuals = every rod length (and, on a MacPherson, the top mount's offset from the strut axis
strut_bottom -> strut_top, fixed in the upright) minus design,
wheel-centre height minus the station's; least_squares (trf, 2-point Jacobian, tolerances 1e-12)
from the previous station's pose, at the same 3 x 81 stations (travel and +-delta); its poses go
through the same metric catalogue (synth.suspension.metrics.catalogue). Both sides' metrics are compared, so
the speed ratio is between two answers that agree. Median of repeats, time.perf_counter; nothing
asserts on time.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from natsynth.synth.suspension.hardpoints import CENTRE, load_hardpoints  # noqa: E402
from natsynth.synth.suspension.metrics import catalogue, contact_point, layout_of, solver_curves  # noqa: E402
from natsynth.synth.suspension.wheel import wheel_angles  # noqa: E402


def scipy_sweep(h, travel: np.ndarray, delta: float = 1e-3) -> dict[str, np.ndarray]:
    P = h.points
    wc0 = P[CENTRE]
    local = {n: P[n] - wc0 for n in h.upright_points}
    rods = [(P[c], local[u], np.linalg.norm(P[u] - P[c])) for _, c, u in h.rods]
    axis = P["strut_top"] - P["strut_bottom"] if h.architecture == "macpherson" else None

    def pose(x):
        R = Rotation.from_rotvec(x[3:]).as_matrix()
        return R, x[:3]

    def res(x, z):
        R, c = pose(x)
        r = [np.linalg.norm(c + R @ lu - pc) - L for pc, lu, L in rods]
        if h.architecture == "macpherson":   # the top mount on the strut axis, a line fixed in the upright
            sb = c + R @ local["strut_bottom"]
            r += list(np.cross(R @ axis, P["strut_top"] - sb))
        return np.array(r + [c[2] - z])

    allt = np.unique(np.round(np.concatenate([travel, travel - delta, travel + delta, [0.0]]), 12))
    k0 = int(np.argmin(np.abs(allt)))
    X = np.zeros((len(allt), 6))
    X[k0, :3] = wc0
    for order in (range(k0 + 1, len(allt)), range(k0 - 1, -1, -1)):
        x = X[k0].copy()
        for k in order:
            x = least_squares(res, x, args=(wc0[2] + allt[k],), method="trf", xtol=1e-12, ftol=1e-12,
                              gtol=1e-12).x
            X[k] = x
    coords = {}
    Rs = Rotation.from_rotvec(X[:, 3:]).as_matrix()
    for n, lu in local.items():
        coords[n] = X[:, :3] + Rs @ lu
    for i, k in enumerate(("kx", "ky", "kz")):
        coords[k] = Rs[:, :, i]
    for n in P:
        coords.setdefault(n, np.broadcast_to(P[n], (len(allt), 3)).copy())

    def pick(tt):
        ii = np.abs(allt[:, None] - tt[None, :]).argmin(0)
        return {n: a[ii] for n, a in coords.items()}

    lay = layout_of(h)
    d0 = pick(np.array([0.0]))
    _, toe0 = wheel_angles(d0[CENTRE], d0[lay.axis_point], lay.side)
    cy0 = contact_point(d0[CENTRE], d0[lay.axis_point], lay.tyre_radius)[0, 1]
    if lay.steer_axis is None:
        raise SystemExit("the baseline has no screw-axis steering (multi-link): use a ball-joint architecture")
    return catalogue(lay, pick(travel), float(wc0[2]), float(np.degrees(toe0[0])), float(cy0),
                     pick(travel - delta), pick(travel + delta), delta)


def timed(f, repeats: int):
    f()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default="examples/suspensions/double_wishbone.toml")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=81)
    a = ap.parse_args(argv)
    h = load_hardpoints(a.file)
    travel = np.linspace(-0.08, 0.08, a.steps)
    ts, s = timed(lambda: solver_curves(h, travel), a.repeats)
    tb, b = timed(lambda: scipy_sweep(h, travel), a.repeats)
    worst = max(float(np.max(np.abs(s[k] - b[k]))) for k in s if not k.startswith(("fvic", "svic")))
    print(f"{a.file}: {a.steps}-point sweep, {len(s)} metric columns (3 x {a.steps} stations)")
    print(f"  natsynth solver_curves        {ts * 1e3:8.1f} ms")
    print(f"  scipy least_squares per point {tb * 1e3:8.1f} ms   ratio {tb / ts:.2f}x")
    print(f"  largest metric difference (mm, deg; instant centres left out): {worst:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
