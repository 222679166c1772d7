"""The sweep's station loop: the order of the continuation and the walk through every station.

``validate.sweep.Sweeper.run`` plans the walk (outward from the reference pose when the stations
bracket it, else an approach to the first station), and ``walk`` drives the continuation
(``validate.continuation.Walker``) through the plan, recording MuJoCo's state at every station.
Judging the stations is the sweep's (``Sweeper._measure``); nothing here writes a message.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .continuation import Walker
from .model import mujoco_warnings

#: one item of a plan: (drive value, station index or < 0 for an approach point, restart)
Item = tuple[float, int, int | None]


def walk_plan(reference: float, vals: np.ndarray, hinge: bool) -> list[Item]:
    """Order of the continuation: ``(value, index, restart)`` items.

    ``index`` >= 0 is a sweep point, < 0 an approach point (not reported). ``restart`` is None
    (continue from the current state), -1 (start from the reference pose) or a sweep index whose
    settled state seeds a new chain. A monotonic sweep that brackets the reference is run
    outward from the point nearest the reference, both ways, so no approach is needed; any other
    sweep walks from the reference to ``values[0]`` first, in steps no larger than the sweep's
    own (but at most ~40 of them: a fine sweep need not approach finely).
    """
    ref, n = reference, vals.size
    span = float(np.ptp(vals)) if n > 1 else 0.0
    dv = np.diff(vals)
    dmax = max(float(np.max(np.abs(dv))) if n > 1 else 0.0, span / 40.0)
    if dmax <= 0:
        dmax = math.radians(2.0) if hinge else 0.005
    monotonic = n > 1 and (bool(np.all(dv > 0)) or bool(np.all(dv < 0)))
    outward = monotonic and float(vals.min()) <= ref <= float(vals.max())
    j0 = int(np.argmin(np.abs(vals - ref))) if outward else 0
    k = int(math.ceil(abs(vals[j0] - ref) / dmax - 1e-9))
    app = np.linspace(ref, vals[j0], k + 1)[1:-1] if k > 1 else np.empty(0)
    plan: list[Item] = [(float(v), -1 - a, None) for a, v in enumerate(app)]
    if outward:
        plan += [(float(vals[j]), j, None) for j in range(j0, -1, -1)]
        plan += [(float(vals[j]), j, j0 if j == j0 + 1 else None) for j in range(j0 + 1, n)]
    else:
        plan += [(float(vals[j]), j, None) for j in range(n)]
    v0, i0, _ = plan[0]
    plan[0] = (v0, i0, -1)
    return plan


@dataclass
class Stations:
    """MuJoCo's state at every station of one walk (NaN where a station was not reached).

    ``limits`` holds (limit position, the stations of its chain beyond it); ``approach_failed``
    the first approach value that did not settle; ``warnings`` MuJoCo's own, collected.
    """

    xpos: np.ndarray              # (n, nsite, 3) every site (the measured subset is taken later)
    efc: np.ndarray               # (n, ne) equality residuals
    qpos: np.ndarray              # (n, nq)
    steps: np.ndarray             # (n,) mj_step calls spent reaching each station
    settled: np.ndarray
    reached: np.ndarray
    approach_steps: int = 0
    approach_failed: float | None = None
    limits: list[tuple[float, list[int]]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    elapsed: float = 0.0


def walk(walker: Walker, plan: list[Item], vals: np.ndarray, reference: float, reference_qpos: np.ndarray,
         finite: bool) -> Stations:
    """Walk ``plan`` (of the stations ``vals``) from the reference pose; ``finite`` False: the
    reference pose is non-finite, so nothing is stepped (stepping nan teaches nothing)."""
    st = walker.st
    m, n = st.m, vals.size
    out = Stations(np.full((n, m.nsite, 3), np.nan), np.zeros((n, st.ne)), np.full((n, m.nq), np.nan),
                   np.zeros(n, int), np.zeros(n, bool), np.ones(n, bool))
    beyond: list[int] | None = None                 # set once this chain stopped at a limit position
    t0 = time.perf_counter()
    # MuJoCo's own warnings (e.g. unstable simulation) become messages, not stderr noise
    with mujoco_warnings() as said:
        for v, i, restart in plan:
            if restart is not None:
                # a new chain of continuation: from the reference pose or from a settled sweep point
                beyond = None
                if restart < 0 or not out.settled[restart]:
                    walker.reset(reference, reference_qpos, [])
                else:
                    walker.reset(float(vals[restart]), out.qpos[restart],
                                 [(float(vals[j]), out.qpos[j]) for j in (restart - 1, restart)
                                  if 0 <= j < n and out.settled[j]])
            if beyond is not None:
                if i >= 0:
                    out.reached[i] = False
                    beyond.append(i)
                continue
            beyond = _station(walker, out, v, i, reference, reference_qpos, finite)
    out.elapsed = time.perf_counter() - t0
    out.warnings = said
    return out


def _station(walker: Walker, out: Stations, v: float, i: int, reference: float, reference_qpos: np.ndarray,
             finite: bool) -> list[int] | None:
    """Walk to one plan item and record it; the list of stations beyond a limit met, else None."""
    st = walker.st
    m, d = st.m, st.d
    if finite:
        k, ok, lim = walker.advance(v)      # leaves the state forward-computed
    else:
        k, ok, lim = 0, False, None
        st.qpos[:] = np.nan
        mujoco.mj_fwdPosition(m, d)
    if i < 0:
        out.approach_steps += k
    if lim is not None:
        # past a limit position the drive cannot carry this branch on: the chain stops here
        beyond = [i] if i >= 0 else []
        out.limits.append((lim, beyond))
        if i >= 0:
            out.reached[i] = False
            out.steps[i] = k
        return beyond
    if i >= 0:
        out.steps[i], out.settled[i] = k, ok
        out.xpos[i] = d.site_xpos            # contiguous copy; the site subset is taken after the loop
        out.qpos[i] = st.qpos
        out.efc[i] = d.efc_pos[:st.ne]
    elif not ok and out.approach_failed is None:
        out.approach_failed = v
    if not ok and finite and not np.all(np.isfinite(st.qpos)):
        # the state blew up (an unchecked walk): the next point starts again from the reference
        walker.reset(reference, reference_qpos, [])
    return None
