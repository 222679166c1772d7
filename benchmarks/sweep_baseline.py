"""The sweep a strong user would write with numba on natsynth's own Φ and J (issue 28's
"quadratic predictor + chord" baseline), for benchmarks/run.py group_sweeps.

Sequential: each value is predicted by the quadratic through the last three solved points (the
line after the first), corrected by chord steps with the inverse Jacobian of a recent point
(refreshed when a correction needs more than four steps, and every 25 points) until max |Φ| ≤ tol,
then one step more. No branch-jump test, no limit-position handling: it is the speed floor, not
the product. Imported only when numba is.
"""

from __future__ import annotations

import numpy as np
from natsynth.synth.solvers._kernels import jacobian, residual
from numba import njit


@njit(cache=True)
def sweep(values, q0, v0, consts, K, slot, tol):
    nx = q0.size
    n = values.size
    out = np.empty((n, nx))
    z = np.concatenate((q0, consts))
    vs = np.array([v0, v0, v0])
    qs = np.empty((3, nx))
    for j in range(3):
        qs[j] = q0
    have = 1   # distinct solved points in (vs, qs), the newest last
    M = np.linalg.inv(jacobian(z, K, nx))
    age = 0
    for i in range(n):
        v = values[i]
        if have == 1:
            q = qs[2].copy()
        elif have == 2:
            q = qs[2] + (v - vs[2]) / (vs[2] - vs[1]) * (qs[2] - qs[1])
        else:
            q = np.zeros(nx)
            for a in range(3):
                w = 1.0
                for b in range(3):
                    if b != a:
                        w *= (v - vs[b]) / (vs[a] - vs[b])
                q += w * qs[a]
        z[nx + slot] = v
        steps = 0
        for _ in range(30):
            z[:nx] = q
            r = residual(z, K)
            q -= M @ r
            steps += 1
            if np.abs(r).max() <= tol:
                break
        out[i] = q
        age += 1
        if steps > 4 or age >= 25:
            z[:nx] = q
            M = np.linalg.inv(jacobian(z, K, nx))
            age = 0
        if v != vs[2]:
            vs[0], vs[1], vs[2] = vs[1], vs[2], v
            qs[0], qs[1], qs[2] = qs[1], qs[2], q
            have = min(have + 1, 3)
    return out
