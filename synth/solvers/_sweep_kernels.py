"""The numba-compiled kinematic sweep of :meth:`synth.analysis.kinematics.Analysis.sweep` (issue
28): imported only when numba is, selected through :mod:`synth.solvers.compiled`.

The numpy path's pieces, one compiled function each, with its rules and in its order: the
configuration's Newton corrector (:func:`solve`: ``Analysis._solve``, LU steps where LU is
trusted, least squares elsewhere, as ``kinematics._newton_step``), the sequential continuation
(:func:`follow`: ``Analysis._follow``'s secant / tangent predictor, branch-jump test, step doubling
and halving, stop at ``min_step``) and the batched correction between solved anchors
(:func:`correct`: ``Analysis._correct``'s cubic prediction, condition test of the anchors'
Jacobians, chord with their (pseudo-)inverses, Newton for what the chord leaves, branch-jump test;
:func:`synth.solvers.batched_newton.chord_many` / ``newton_many``'s stopping rules per point).
One difference of path, not of rule: the points are corrected one after another here, so a
square analysis's chord starts from the quartic through the five points just corrected
(:func:`_extrapolate`: a sweep step away, not an anchor stride; on the five-link 3e-15 from the
root where the anchors' cubic is 3e-8: 1.02 chord evaluations per point instead of 3.75), kept
when the chord ends at round-off (its fixed point, the root: where the chord from the anchors'
cubic, and Newton, end too), else the numpy path's start. Φ and J are
:mod:`synth.solvers._kernels`' (the FusedKernel's sums in its order). Rounding differs
from numpy only in the linear algebra: the LU here (steps and the anchors' inverses) is a plain
partial-pivoting one where numpy calls LAPACK, and the chord's J⁻¹Φ is summed in row order; the
anchors' condition test is numpy.linalg.cond's (an SVD where the 1-norm bracket κ₁/n ≤ κ₂ ≤ n κ₁
does not decide it). The points agree to the correctors' round-off (≤ 1.1e-15 of the size
measured) and every verdict is the same (tests/test_sweep_kernel.py). ``cache=True``: compiled
once per machine (about a minute on the loaded 2-core test machine, ~27 s of CPU; then loaded
from numba's cache in under a second).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._kernels import _factors_into, _terms_into, jacobian, residual
from ._sweep_linalg import lu_inverse_into, maxabs, newton_step, norm1


@njit(cache=True)
def solve(q0, z, K, nx, tol_abs, max_iter):
    """Analysis._solve from ``q0`` at the constants of ``z`` (its first nx entries are
    overwritten): newton() with measure max |Φ| and the full Newton step. Returns (q, solved,
    max |Φ|); a diverged solve returns (q0, False, inf)."""
    z[:nx] = q0
    r = residual(z, K)
    f = maxabs(r)
    x = q0.copy()
    if not np.isfinite(f):
        return q0, False, np.inf
    for it in range(1, max_iter + 2):
        if f <= tol_abs:
            return x, True, f
        if it > max_iter:
            break
        dx = newton_step(jacobian(z, K, nx), r, 1e-12)
        if not np.all(np.isfinite(dx)):
            return q0, False, np.inf
        x = x + dx
        z[:nx] = x
        r = residual(z, K)
        f = maxabs(r)
        if not np.isfinite(f):
            return q0, False, np.inf
    return x, False, f


@njit(cache=True)
def tangent(q, value, z, K, nx, slot):
    """dq/d(drive) as Analysis.tangent (central difference of Φ in the drive)."""
    h = 1e-7 * max(1.0, abs(value))
    z[:nx] = q
    z[nx + slot] = value + h
    rp = residual(z, K)
    z[nx + slot] = value - h
    rm = residual(z, K)
    z[nx + slot] = value
    return newton_step(jacobian(z, K, nx), (rp - rm) / (2 * h), 1e-10)


@njit(cache=True)
def _dist(a, b):
    s = 0.0
    for i in range(a.size):
        d = a[i] - b[i]
        s += d * d
    return math.sqrt(s)


@njit(cache=True)
def follow(values, q, v, consts, K, slot, tol_abs, scale, jump_ratio, min_step):
    """Analysis._follow from the solved start (v, q), ``consts``: the problem's constants as they
    are (max |Φ| at q is taken there, as residual_norm). Returns (q per value, ok, max |Φ|, stopped
    (no continuous configuration beyond the drive returned), the drive reached)."""
    nx = q.size
    Kn = values.size
    qs = np.full((Kn, nx), np.nan)
    ok = np.zeros(Kn, np.bool_)
    res = np.full(Kn, np.nan)
    z = np.concatenate((q, consts))
    r_q = maxabs(residual(z, K))
    has_prev = False
    prev_v = 0.0
    prev_q = q
    for k in range(Kn):
        target = values[k]
        step = target - v
        stopped = False
        while abs(target - v) > 0:
            dv = math.copysign(min(abs(step), abs(target - v)), target - v)
            if has_prev and (v - prev_v) * dv > 0:
                t = (q - prev_q) / (v - prev_v)
            else:
                t = tangent(q, v, z, K, nx, slot)
            q_pred = q + t * dv
            z[nx + slot] = v + dv
            q_new, conv, r_new = solve(q_pred, z, K, nx, tol_abs, 30)
            moved = _dist(q_pred, q)
            if conv and _dist(q_new, q_pred) <= jump_ratio * moved + 1e-9 * scale:
                has_prev = True
                prev_v, prev_q = v, q
                q, v, r_q = q_new, v + dv, r_new
                step = dv * 2.0
            else:
                has_prev = False
                step = dv / 2.0
                if abs(step) < min_step * max(1.0, abs(v)):
                    stopped = True
                    break
        if stopped:
            return qs, ok, res, True, v
        qs[k] = q
        ok[k] = True
        res[k] = r_q
    return qs, ok, res, False, v


@njit(cache=True)
def residual_into(z, K, y, v, out):
    """_kernels.residual's Φ(z), the same sums in the same order (its own loops), into the
    buffers ``y`` (forms), ``v`` (factors) and ``out`` (rows): a chord step allocates nothing."""
    _factors_into(z, K, y, v, v, False)  # no f′ wanted: its buffer is never written
    _terms_into(K, v, out)


@njit(cache=True)
def _after_residual(rm, tol_abs, ok, bad, more, extra):
    """newton_batch's rule after one evaluation of max |Φ| = ``rm``, shared by the chord and the
    Newton point: (solved now, solved once, non-finite once, solved evaluations so far, go on)."""
    conv = rm <= tol_abs
    finite = np.isfinite(rm)
    keep = finite and not (conv and more >= extra)
    return conv, ok or conv, bad or not finite, more + 1 if conv else more, keep


@njit(cache=True)
def chord(x, z, K, nx, M, tol_abs, max_iter, extra, xtol, y, v, R):
    """One point of batched_newton.chord_many (newton_batch's rules for one row), in place on
    ``x``: steps x ← x − M Φ(x) until max |Φ| ≤ tol_abs and then a step at round-off, at most
    ``extra`` steps after the first solved one. Returns (converged, max |Φ| last evaluated, ended
    by the step at round-off)."""
    ok = False
    bad = False
    rmax = np.inf
    more = 0
    m = R.size
    for k in range(max_iter + extra + 1):
        z[:nx] = x
        residual_into(z, K, y, v, R)
        rmax = maxabs(R)
        conv, ok, bad, more, keep = _after_residual(rmax, tol_abs, ok, bad, more, extra)
        if k == max_iter + extra or not keep:
            break
        big = 0.0       # max |Δx|
        top = 0.0       # max |x| after the step
        finite = True
        for i in range(nx):
            s = 0.0
            for j in range(m):
                s += M[i, j] * R[j]
            x[i] -= s
            if abs(s) > big:
                big = abs(s)
            if abs(x[i]) > top:
                top = abs(x[i])
            if not np.isfinite(x[i]):
                finite = False
        if not finite:
            bad = True
            break
        if conv and big <= xtol * (1.0 + top):
            return not bad, rmax, True
    return ok and not bad, rmax, False


@njit(cache=True)
def newton_point(q, z, K, nx, tol_abs, max_iter, extra, rcond):
    """One point of batched_newton.newton_many (newton_batch with batched_newton._steps: LU
    where trusted, else least squares). Returns (q, converged, max |Φ| last evaluated)."""
    ok = False
    bad = False
    rmax = np.inf
    more = 0
    x = q.copy()
    for k in range(max_iter + extra + 1):
        z[:nx] = x
        R = residual(z, K)
        rmax = maxabs(R)
        _, ok, bad, more, keep = _after_residual(rmax, tol_abs, ok, bad, more, extra)
        if k == max_iter + extra or not keep:
            break
        x += newton_step(jacobian(z, K, nx), R, rcond)
        if not np.all(np.isfinite(x)):
            bad = True
            break
    return x, ok and not bad, rmax


@njit(cache=True)
def cubic(av, aq, values, seg):
    """kinematics._cubic_between: the Lagrange cubic through the four anchors around each
    value's segment (one-sided at the ends; the line when there are fewer than four)."""
    A = av.size
    out = np.zeros((values.size, aq.shape[1]))
    for i in range(values.size):
        s = seg[i]
        if A < 4:
            span = av[s + 1] - av[s]
            t = (values[i] - av[s]) / span if span != 0 else 0.0
            out[i] = aq[s] + t * (aq[s + 1] - aq[s])
            continue
        s0 = min(max(s - 1, 0), A - 4)
        for j in range(4):
            w = 1.0
            for k in range(4):
                if k != j:
                    w *= (values[i] - av[s0 + k]) / (av[s0 + j] - av[s0 + k])
            for c in range(out.shape[1]):   # out[i] += w · aq[s0 + j], without a temporary
                out[i, c] += w * aq[s0 + j, c]
    return out


@njit(cache=True)
def _extrapolate(values, qs, i):
    """qs[i] ← the Lagrange quartic through (values, qs)[i-5:i] at values[i] (False, qs[i] left
    as it is, before the sixth point or when two of those values coincide). A quartic: on the
    five-link (1001 values) it starts 3e-15 from the root, where the cubic starts 3e-13 and the
    quintic's larger weights give round-off back (7e-15): one chord evaluation per point."""
    if i < 5:
        return False
    for j in range(i - 5, i):
        for k in range(j + 1, i):
            if values[j] == values[k]:
                return False
    qs[i] = 0.0
    for j in range(i - 5, i):
        w = 1.0
        for k in range(i - 5, i):
            if k != j:
                w *= (values[i] - values[k]) / (values[j] - values[k])
        for c in range(qs.shape[1]):        # qs[i] += w · qs[j], without a temporary
            qs[i, c] += w * qs[j, c]
    return True


@njit(cache=True)
def correct(values, q0, v0, idx, anchor_q, consts, K, slot, tol_abs, scale, jump_ratio, max_cond):
    """Analysis._correct: every value corrected from the anchors ``values[idx]`` (solved:
    ``anchor_q``) and the start (v0, q0). Returns (q per value, max |Φ| per value, accepted:
    every point converged and none jumped branch)."""
    Kn, nx = values.size, q0.size
    m = K[9]
    A = idx.size + 1
    av = np.empty(A)
    aq = np.empty((A, nx))
    av[0] = v0
    aq[0] = q0
    av[1:] = values[idx]
    aq[1:] = anchor_q
    seg = np.searchsorted(idx, np.arange(Kn))
    pred = cubic(av, aq, values, seg)
    for a in range(idx.size):
        pred[idx[a]] = anchor_q[a]
    z = np.concatenate((q0, consts))
    Ms = np.empty((A, nx, m))
    chordable = True
    for a in range(A):
        z[:nx] = aq[a]
        z[nx + slot] = av[a]
        Ja = jacobian(z, K, nx)
        if not np.all(np.isfinite(Ja)):
            chordable = False
            break
        if m == nx:
            # square: the inverse by LU; its 1-norm condition number c1 brackets numpy.linalg.cond's
            # 2-norm one, c1/n ≤ κ₂ ≤ n c1, so the SVD is needed only when the bracket straddles
            # the limit
            lu_inverse_into(Ja, Ms[a])
            c1 = norm1(Ja) * norm1(Ms[a])
            if np.isfinite(c1) and nx * c1 < max_cond:
                continue
            if not np.isfinite(c1) or c1 / nx >= max_cond:
                chordable = False
                break
        # numpy.linalg.cond's σmax/σmin, and from the same SVD the pseudo-inverse with redundant
        # rows (below CHORD_MAX_COND no singular value is cut)
        U, sv, Vt = np.linalg.svd(Ja, False)
        c = sv[0] / sv[sv.size - 1]
        if not (np.isfinite(c) and c < max_cond):
            chordable = False
            break
        if m != nx:
            Ms[a] = (np.ascontiguousarray(Vt.T) / sv) @ np.ascontiguousarray(U.T)
    if not chordable and m != nx:
        return pred, np.zeros(Kn), False
    qs = pred.copy()
    res = np.empty(Kn)
    y = np.empty(K[3].size)
    v = np.empty(K[3].size + K[5].size)
    R = np.empty(m)
    for i in range(Kn):
        z[nx + slot] = values[i]
        conv = False
        if chordable:
            near = 0        # the nearest anchor, the first of two as near (numpy's argmin)
            for a in range(1, A):
                if abs(values[i] - av[a]) < abs(values[i] - av[near]):
                    near = a
            # from the quartic through the five points just corrected (a step of the sweep away,
            # not a stride: one chord step instead of four on the five-link). Kept only when the chord ends at
            # round-off, at its fixed point: with m = nx the root, where the chord from the
            # anchors' cubic and Newton end too (with redundant rows that disagree slightly the
            # chord's fixed point is not Newton's least squares); else the numpy path's chord
            ahead = m == nx and _extrapolate(values, qs, i)
            conv, res[i], settled = chord(qs[i], z, K, nx, Ms[near], tol_abs, 10, 4, 1e-14, y, v, R)
            if ahead and not (conv and settled):
                qs[i] = pred[i]
                conv, res[i], _ = chord(qs[i], z, K, nx, Ms[near], tol_abs, 10, 4, 1e-14, y, v, R)
        if not conv:
            qs[i], conv, res[i] = newton_point(pred[i], z, K, nx, tol_abs, 30, 1, 1e-12)
        if not conv or _dist(qs[i], pred[i]) > jump_ratio * _dist(aq[seg[i] + 1], aq[seg[i]]) + 1e-9 * scale:
            return qs, res, False
    return qs, res, True
