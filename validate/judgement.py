"""Judging a walked sweep: the problem lines of its stations and the quantities measured on them.

``Sweeper._measure`` (``validate.sweep``) calls these on the arrays of a walk (``validate.stations``)
and assembles the ``SweepMeasurement``. Only the arrays are read, never MuJoCo.
"""

from __future__ import annotations

import numpy as np

from .geometry import axis_angle_deg, camber_toe_deg, detect_branch_jumps, planar_angle_deg, step_rates
from .measurement import WheelMeasurement, WheelSpec
from .settle import SettleOptions
from .wording import DriveText


def finite_rows(qpos: np.ndarray, paths: np.ndarray, viol: np.ndarray, actual: np.ndarray) -> np.ndarray:
    """Stations whose state is finite: a nan in a site position or in qpos (a NaN in the model, an
    exploded state) is never a measurement, settled or not (else the CSV is nan and the verdict OK)."""
    return (np.isfinite(qpos).all(axis=1) & np.isfinite(paths).reshape(len(qpos), -1).all(axis=1)
            & np.isfinite(viol) & np.isfinite(actual))


def station_lines(vals: np.ndarray, names: list[str], paths: np.ndarray, viol: np.ndarray, derr: np.ndarray,
                  settled: np.ndarray, reached: np.ndarray, finite: np.ndarray, opt: SettleOptions,
                  text: DriveText) -> list[str]:
    """One line per run of unsettled, over-residual and non-finite stations."""
    # settling tolerance is per step; the final state may sit a little above it, so judge at 1e3 tol
    bad_tol = opt.tol * 1e3
    pts = text.points
    out = []
    for a, b in runs(np.flatnonzero(~settled & finite & reached)):
        out.append(f"{pts(a, b, vals)}: not settled after {opt.max_steps} mj_step each (worst equality "
                   f"violation {viol[a:b + 1].max():.2e}, "
                   f"worst drive error {np.abs(derr[a:b + 1]).max():.2e})")
    big = np.flatnonzero(settled & ((viol > bad_tol) | (np.abs(derr) > bad_tol)))
    for a, b in runs(big):
        out.append(f"{pts(a, b, vals)}: residual too large after settling (equality violation "
                   f"{viol[a:b + 1].max():.2e}, drive error {np.abs(derr[a:b + 1]).max():.2e})")
    for a, b in runs(np.flatnonzero(~finite & reached)):
        bad = [nm for j, nm in enumerate(names) if not np.all(np.isfinite(paths[a:b + 1, j]))]
        what = f"site(s) {', '.join(bad[:5])}" if bad else "qpos"
        out.append(f"{pts(a, b, vals)}: non-finite MuJoCo state ({what} nan/inf)")
    return out


def jump_lines(vals: np.ndarray, paths: np.ndarray, good: np.ndarray, opt: SettleOptions,
               text: DriveText) -> tuple[list[int], list[str]]:
    """Branch jumps by the rate heuristic among the stations ``good`` (in order): (stations, lines).

    Settled points are judged in order, skipping unsettled ones, so that a jump hidden behind an
    unsettled point is still reported."""
    sub = detect_branch_jumps(vals[good], paths[good], opt.jump_ratio, opt.jump_window, opt.jump_floor)
    jumps = [int(good[k]) for k in sub]
    lines = []
    if sub:
        disp, rate = step_rates(vals[good], paths[good])
        for k in sub:
            a, b = int(good[k - 1]), int(good[k])
            lines.append(f"branch jump between point {a} ({text.value(vals[a])}) and {b} "
                         f"({text.value(vals[b])}): sites moved {disp[k]:.3g} in one step, "
                         f"{rate[k]:.3g} per unit drive vs "
                         f"~{_neighbour_rate(rate, k, opt.jump_window):.3g} nearby")
    return jumps, lines


def wheel_measure(wheel: WheelSpec | None, names: list[str], paths: np.ndarray,
                  ref_pos: np.ndarray) -> WheelMeasurement | None:
    """Camber, toe and wheel-centre displacement from the reference pose (ISO 8855)."""
    if wheel is None:
        return None
    ic, ia = names.index(wheel.centre), names.index(wheel.axis_point)
    side = wheel.side
    if side == "auto":
        side = "left" if ref_pos[ic, 1] >= 0 else "right"
    cam, toe = camber_toe_deg(paths[:, ic], paths[:, ia], side)
    cam0, toe0 = camber_toe_deg(ref_pos[ic], ref_pos[ia], side)
    dc = paths[:, ic] - ref_pos[ic]
    return WheelMeasurement(side=side, camber_deg=cam, toe_deg=toe, longitudinal=dc[:, 0],
                            lateral=dc[:, 1], vertical=dc[:, 2], reference_centre=ref_pos[ic].copy(),
                            reference_camber_deg=float(cam0), reference_toe_deg=float(toe0))


def angles(segments: dict[str, tuple[str, str]], frames: dict[str, tuple[np.ndarray, np.ndarray]],
           names: list[str], paths: np.ndarray) -> dict[str, np.ndarray]:
    """Each segment's angle (deg, unwrapped): about its axis when it has a frame, else planar."""
    return {nm: (axis_angle_deg(paths[:, names.index(a)], paths[:, names.index(b)], *frames[nm])
                 if nm in frames else planar_angle_deg(paths[:, names.index(a)], paths[:, names.index(b)]))
            for nm, (a, b) in segments.items()}


def distinct(texts: list[str]) -> list[str]:
    """MuJoCo warnings without repeats (they differ only by their trailing ``Time = ...``)."""
    return list(dict.fromkeys(t.split(" Time = ")[0].strip() for t in texts))


def runs(idx: np.ndarray) -> list[tuple[int, int]]:
    """Consecutive index runs as (first, last) pairs, so 300 failed points make one message."""
    out: list[tuple[int, int]] = []
    for i in idx.tolist():
        if out and i == out[-1][1] + 1:
            out[-1] = (out[-1][0], i)
        else:
            out.append((i, i))
    return out


def _neighbour_rate(rate: np.ndarray, k: int, w: int) -> float:
    nb = [rate[j] for j in range(max(1, k - w), min(len(rate), k + w + 1)) if j != k and np.isfinite(rate[j])]
    return float(np.median(nb)) if nb else float("nan")
