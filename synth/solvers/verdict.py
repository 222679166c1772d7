"""The verdict's structure, computed once per compiled problem, and its one vectorised pass.

:func:`synth.solvers.outcome.assess` judges every row of a problem at a result. What it needs of
the problem besides the numbers at ``x`` is structure: where each instance's rows sit in the one
flat error vector, each row's length power (hence its limit ``tol · size**k``), which instances
are hard, guards, targets or soft, where the points and the design variables sit in ``z``, which
design variables no equation reads, which constraint fields are link lengths. :class:`Plan`
holds all of it, built on the first assessment of a problem and kept on it (a repeated solve of
one compiled problem pays it once). An assessment is then one pass of numpy over the flat error
vector (:meth:`Plan.judge`); Python per instance only where a target's rows are written out (and
for the soft rows and the target checks, a handful). The numbers are those of the per-instance
rule bit for bit (tests/test_fast_verdict.py compares the whole assessment with the per-instance
implementation, tests/_reference_assess.py, on every bundled example).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class Plan:
    """Structure of the verdict on one compiled problem (see the module docstring)."""

    def __init__(self, problem, roles: list, length_fields) -> None:
        insts = problem.instances
        sizes = [inst.n_rows * inst.kind.n_eq() for inst in insts]
        self.starts = np.cumsum([0, *sizes])[:-1].astype(np.int64)
        self.n_el = int(sum(sizes))
        powers = [np.broadcast_to(p, (inst.n_rows, p.size)).ravel()
                  for (inst, _, p, _) in roles] or [np.zeros(0)]
        flat = np.concatenate(powers)
        #: the distinct length powers and each element's one (limits: tol · size**powers)
        # a sorted set, not np.unique: np.unique imports numpy.ma (~30 ms of a first synthesis)
        self.powers = np.array(sorted(set(flat.tolist())), float)
        self.power_of = np.searchsorted(self.powers, flat)
        role_el = np.concatenate([np.full(s, r[1] == "hard") for s, r in zip(sizes, roles)] or [np.zeros(0, bool)])
        guard_el = np.concatenate([np.full(s, r[0].kind.role == "guard") for s, r in zip(sizes, roles)]
                                  or [np.zeros(0, bool)])
        self.hard = np.flatnonzero(role_el)
        #: hard elements of instances that are not guards (a geometric row, a joint)
        self.joint = np.flatnonzero(role_el & ~guard_el)
        self.el_inst = np.repeat(np.arange(len(insts)), sizes)
        self.targets = [i for i, r in enumerate(roles) if r[1] == "target"]
        self.soft = [i for i, r in enumerate(roles) if r[1] == "soft"]
        self.roles = roles
        #: targets of one kind key measured in one call (the kinds' measures are row-wise):
        #: (kind, stacked argument indices, its elements a row per target row, the rows' records,
        #: a kind's own gathering of them (``measure_index``) for its ``measure_gathered``, else None)
        groups: dict[str, list[int]] = {}
        for i in self.targets:
            groups.setdefault(roles[i][0].kind.key(), []).append(i)
        self.target_groups = []
        for members in groups.values():
            first = [roles[i][0] for i in members]
            index = [np.concatenate([inst.index[a] for inst in first]) for a in range(len(first[0].index))]
            # every member's elements in the flat error vector, a row per target row
            n_eq = first[0].kind.n_eq()
            el = np.concatenate([self.starts[i] + np.arange(roles[i][0].n_rows * n_eq) for i in members])
            # what each stacked row's record says of itself: (instance, label, kind, row, tolerance,
            # the unit of a kind without a measure, the angle tolerance in rad)
            meta = [(i, inst.label, inst.kind.name, row, tol,
                     f"length^{int(inst.kind.length_power)}" if inst.kind.length_power else "1",
                     math.radians(tol) if tol is not None else 0.0)
                    for i in members for inst, _, _, tol in (roles[i],) for row in inst.rows]
            # a kind that measures its arguments gathered in one array gets one fancy index
            gathered = (first[0].kind.measure_index(index) if hasattr(first[0].kind, "measure_gathered")
                        and all(ix.ndim == 2 for ix in index) else None)
            self.target_groups.append((first[0].kind, index, el.reshape(-1, n_eq), meta, gathered))
        #: every target row's elements, the groups' in order, as the compiled judge reads them
        #: (``t_el[t_ptr[j]:t_ptr[j + 1]]``: row j's)
        rows = [r for _, _, el, *_ in self.target_groups for r in el]
        self.t_el = np.concatenate(rows).astype(np.int64) if rows else np.zeros(0, np.int64)
        self.t_ptr = np.cumsum([0, *(r.size for r in rows)]).astype(np.int64)
        self.point_ix = _point_index(problem)
        lay = problem.layout
        names = [(n, i) for n, i in lay.design_index.items() if i < problem.nx]
        self.bound_names = [n for n, _ in names]
        self.bound_ix = np.array([i for _, i in names], np.int64)
        self.check_powers = [inst.kind.row_powers().astype(float) for inst in problem.checks]
        self.links = []  # (label, field, value or design variable, its slot or None, points)
        for d in problem.model.constraints:
            for f in length_fields(d.kind):
                v = d.fields.get(f)
                slot = lay.design_index.get(v) if isinstance(v, str) else None
                if isinstance(v, str) and slot is None:
                    continue  # a name that is no design variable: not a length to check
                if slot is None and not isinstance(v, (int, float)):
                    continue
                pts = d.fields.get("points") or [d.fields.get("point"), d.fields.get("origin")]
                self.links.append((d.label, f, v, slot, pts))

    def judge(self, e: np.ndarray, size: float, tol: float) -> dict[str, Any]:
        """The per-row verdict of the flat error vector ``e`` (instance order): hard_ok, joints_ok,
        the worst hard row (as ``assess`` reports it), and the scaled errors and limits."""
        limit = (tol * float(size) ** self.powers)[self.power_of]
        scaled = np.abs(e) / limit
        scaled[~np.isfinite(scaled)] = np.inf
        worst = None
        hard_ok = joints_ok = True
        if self.hard.size:
            sh = scaled[self.hard]
            k = int(np.argmax(sh))  # the first of the largest: the first instance's, row by row
            g = int(self.hard[k])
            worst = self._worst(g, float(e[g]), float(limit[g]), float(sh[k]))
            hard_ok = bool(sh[k] <= 1.0)
            joints_ok = bool((scaled[self.joint] <= 1.0).all())
        return {"hard_ok": hard_ok, "joints_ok": joints_ok, "worst": worst, "scaled": scaled, "e": e}

    def judged(self, e: np.ndarray, scaled: np.ndarray, lim: np.ndarray, k: int, hard_ok: bool,
               joints_ok: bool, held: np.ndarray | None = None, offs: np.ndarray | None = None) -> dict[str, Any]:
        """:meth:`judge`'s answer from the compiled pass's numbers (:mod:`._verdict_kernels`:
        the scaled errors, the limit per distinct power, the worst hard element ``k``; per target
        row whether it holds as a hard row and its largest |error|, for :meth:`target_numbers`)."""
        worst = None
        if k >= 0:
            g = int(self.hard[k])
            worst = self._worst(g, float(e[g]), float(lim[self.power_of[g]]), float(scaled[g]))
        return {"hard_ok": bool(hard_ok), "joints_ok": bool(joints_ok), "worst": worst, "scaled": scaled,
                "e": e, "rows": None if held is None else (held.tolist(), offs.tolist())}

    def _worst(self, g: int, residual: float, limit: float, scaled: float) -> dict[str, Any]:
        i = int(self.el_inst[g])
        inst = self.roles[i][0]
        r = (g - int(self.starts[i])) // inst.kind.n_eq()
        return {"label": inst.label, "kind": inst.kind.name, "row": inst.rows[r], "residual": residual,
                "limit": limit, "scaled": scaled, "role": inst.kind.role}

    def target_rows(self, z: np.ndarray, e: np.ndarray, scaled: np.ndarray, size: float) -> list[dict[str, Any]]:
        """Every target row, in instance order (the rule of the module docstring of
        :mod:`synth.solvers.outcome`): one measure per kind key, then a record per row (``e``:
        the flat error vector, ``scaled`` its scaled errors)."""
        return self.target_records(self.target_numbers(z, e, scaled)[0], size)

    def target_numbers(self, z: np.ndarray, e: np.ndarray, scaled: np.ndarray,
                       rows: tuple | None = None) -> tuple[list, bool, bool]:
        """(per target group: its measure's unit (None: the kind has none), each row's off, radius
        off (None: not radial) and met; every target met; every target with a tolerance met): one
        measure per kind key, the rows compared in Python (a handful: cheaper than a dozen array
        operations). A row is met within its tolerance (angle2d: the radius within the same arc),
        or, without one, when its rows hold as hard rows; never when its off is not finite.
        ``rows``: (held, largest |error|) of every target row, the groups' in order, from the
        compiled judge (:func:`synth.solvers._verdict_kernels.judge`; the same numbers)."""
        out = []
        met_all = tol_met = True
        at = 0
        for kind, index, el, meta, gathered in self.target_groups:
            m = kind.measure([z[ix] for ix in index]) if gathered is None else kind.measure_gathered(z, gathered)
            # whether each row holds as a hard row, and a measure-less row's largest |error|: one
            # reduction for the group's rows
            if rows is not None:
                n = len(el)
                held, offs = rows[0][at:at + n], rows[1][at:at + n]
                at += n
            else:
                held = (np.maximum.reduce(scaled[el], axis=1) <= 1.0).tolist() if el.size else []
                offs = None
            r_off = None
            if m is None:
                if offs is None:
                    offs = np.maximum.reduce(np.abs(e[el]), axis=1).tolist() if el.size else []
            else:  # arrays, or lists (a kind's measure_gathered)
                offs = _listed(m["off"])
                if "radius_off" in m:
                    r_off, radius = _listed(m["radius_off"]), _listed(m["radius"])
            mets = []
            for j, (_, _, _, _, tol, _, arc) in enumerate(meta):
                off = offs[j]
                if tol is None:
                    met = held[j]
                elif m is None:
                    met = off <= tol
                else:
                    met = abs(off) <= tol
                    if r_off is not None:  # the tip must also sit within the same arc radially
                        met = met and abs(r_off[j]) <= radius[j] * arc
                met = bool(met) and math.isfinite(off)
                mets.append(met)
                met_all = met_all and met
                if tol is not None:
                    tol_met = tol_met and met
            out.append((None if m is None else m["unit"], offs, r_off, mets))
        return out, met_all, tol_met

    def target_records(self, numbers: list, size: float) -> list[dict[str, Any]]:
        """The records of :meth:`target_numbers`' rows, in instance order."""
        rows: dict[int, list[dict[str, Any]]] = {}
        for (_, _, _, meta, _), (unit, offs, r_off, mets) in zip(self.target_groups, numbers):
            for j, (i, label, name, row, tol, unit_r, _) in enumerate(meta):
                off = offs[j]
                u = unit_r if unit is None else unit
                rec = {"label": label, "kind": name, "row": row, "off": off, "unit": u}
                if r_off is not None:
                    rec["radius_off"] = r_off[j]
                if u == "length":
                    rec["relative_to_size"] = abs(off) / size
                rec["tolerance"] = tol
                rec["met"] = mets[j]
                rows.setdefault(i, []).append(rec)
        return [rec for i in self.targets for rec in rows.get(i, ())]

    def design_warnings(self, problem, z: np.ndarray, size: float, at_bound: float,
                        short_link: float) -> list[str]:
        """Design variables at a bound and degenerate links (the rule of
        :func:`synth.solvers.outcome.design_warnings`), in its order."""
        out: list[str] = []
        key = (problem.lower.tobytes(), problem.upper.tobytes())
        if getattr(self, "_bounds_key", None) != key:  # the design variables with a finite bound
            finite = np.isfinite(problem.lower[self.bound_ix]) | np.isfinite(problem.upper[self.bound_ix])
            self._bounded, self._bounds_key = self.bound_ix[finite], key
            self._bounded_names = [n for n, f in zip(self.bound_names, finite.tolist()) if f]
        ix = self._bounded
        if ix.size:
            xv = z[ix]
            lo, hi = problem.lower[ix], problem.upper[ix]
            near = [(np.isfinite(b) & (np.abs(xv - b) <= at_bound * np.maximum(np.abs(b), size)))
                    for b in (lo, hi)]
            for k in np.flatnonzero(near[0] | near[1]).tolist():
                for side, b, hit in (("lower", lo[k], near[0][k]), ("upper", hi[k], near[1][k])):
                    if hit:
                        out.append(f"design variable {self._bounded_names[k]} = {xv[k]:.6g} is at its "
                                   f"{side} bound {b:.6g}")
        for label, f, v, slot, pts in self.links:
            val = float(z[slot]) if slot is not None else v
            if abs(val) < short_link * size:
                what = f"design variable {v}" if isinstance(v, str) else f"{f}"
                out.append(f"degenerate link {label} ({'-'.join(str(p) for p in pts if p)}): {what} = "
                           f"{val:.4g} is {100 * abs(val) / size:.2g} % of the mechanism size {size:.4g}")
        return out

    def check_warnings(self, check_errors: list[np.ndarray], tol: float, size: float) -> list[str]:
        """Target consistency checks (constraints on constants only) that do not hold."""
        out = []
        for inst, e, p in zip(self._checks, check_errors, self.check_powers):
            err = np.abs(e)
            limit = tol * float(size) ** p
            if err.size and (err > limit).any():
                out.append(f"target check {inst.label}: the given data disagree by up to {err.max():.3g}")
        return out


def plan_of(problem, roles, length_fields) -> Plan:
    """The problem's :class:`Plan`, built once and kept on it."""
    plan = getattr(problem, "_verdict_plan", None)
    if plan is None or plan._instances is not problem.instances:
        plan = Plan(problem, roles, length_fields)
        plan._instances, plan._checks = problem.instances, problem.checks
        try:
            problem._verdict_plan = plan
        except AttributeError:  # a problem-like object without attributes: rebuilt each time
            pass
    return plan


#: the compiled verdict pass (:mod:`._verdict_kernels`): loaded once the GN kernels are
_VK: dict[str, Any] = {"module": None, "error": None}


def kernels():
    """The compiled verdict pass's module, or None: only in a process whose Gauss-Newton kernels
    are loaded (the one selection rule, :func:`synth.solvers.compiled.wanted`, decided for them),
    and only when it loads (numba compiles it into its cache the first time)."""
    if _VK["module"] is None and _VK["error"] is None:
        from . import compiled

        if compiled._state["module"] is None:
            return None
        try:
            from . import _verdict_kernels as vk

            K = compiled._tiny()
            i = np.zeros(1, np.int64)
            vk.post(np.ones(1), K, np.zeros(0), np.ones((1, 1)), np.ones(1), np.zeros(0), np.zeros(1),
                    np.zeros((1, 1), np.int64), np.ones(1), i, i, i, 1e-8, i, np.array([0, 1]))
            f = np.ones(1)
            f.flags.writeable = False  # as Scaled.x_factor keeps it: one specialisation, in the cache
            vk.solve_post(np.array([1.0]), K, np.zeros(0), np.full(1, -np.inf), np.full(1, np.inf),
                          np.arange(1, 11) / 10.0, True, 1e-24, 3, 1e-12, 1e-12, 1.0, 1e-12, i[:0], i[:0],
                          np.full(1, -np.inf), np.full(1, np.inf), f, np.zeros(0), np.zeros((1, 1), np.int64))
            vk.judge(np.zeros(1), 1.0, np.ones(1), i, i, i, 1e-8, i, np.array([0, 1]))
            _VK["module"] = vk
        except Exception as e:  # numba broken for this module: the numpy verdict, and say why
            _VK["error"] = f"{type(e).__name__}: {e}"
    return _VK["module"]


def refused() -> tuple[type[BaseException], ...]:
    """What the compiled pass raises when it does not take its arguments (numba's typing and
    compile errors: arrays of another type or dimension) or meets a float division by zero
    (numba's Python error model, where numpy gives inf): the caller then finishes by numpy. Only
    these: any other exception from the pass is a fault and propagates. Empty (nothing caught)
    while the pass is not loaded."""
    kept = _VK.get("refused")
    if kept is None:
        if _VK["module"] is None:
            return ()
        from numba.core.errors import CompilerError, LoweringError, TypingError, UnsupportedError

        kept = _VK["refused"] = (TypingError, UnsupportedError, LoweringError, CompilerError, ZeroDivisionError)
    return kept


def load() -> bool:
    """Load (compiling into numba's cache if cold) the compiled verdict pass; for
    ``python -m natsynth.build_kernel``."""
    from . import compiled

    return compiled.ready(wait=True) and kernels() is not None


def _point_index(problem) -> np.ndarray | None:
    """The slots in z of every point (not a unit vector) over all precision points, one row per
    point and precision point; None when there is none or their dimensions differ."""
    ents = problem.model.entities
    index = getattr(getattr(problem, "layout", None), "entity_index", None)
    if index is None:
        return None
    parts = [ix for n, ix in index.items() if n in ents and not ents[n].vector]
    if not parts or len({ix.shape[-1] for ix in parts}) != 1:
        return None
    return np.concatenate(parts)


def _listed(v) -> list:
    """``v`` as a list (a measure's field: an array, or already a list)."""
    return v if type(v) is list else v.tolist()


def flat_errors(problem, x: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """(flat unweighted error vector of the instances, per-instance views of it, the checks'
    errors) at ``x``: the numbers of ``problem.instance_errors(x)``."""
    kept = getattr(problem, "_errors_kept", None)
    if kept is not None:  # a Problem: error_vector's and instance_errors' numbers, in one look-up
        _, errs, e = kept(x)
        n = len(problem.instances)
        return e, errs[:n], errs[n:]
    flat = getattr(problem, "error_vector", None)
    if flat is not None:
        e = flat(x)
        errs = problem.instance_errors(x)
        n = len(problem.instances)
        return e, errs[:n], errs[n:]
    z = problem.z(x)
    errs = [np.asarray(inst.kind.compute_error([z[ix] for ix in inst.index]), float)
            for inst in problem.instances + problem.checks]
    n = len(problem.instances)
    e = np.concatenate([a.ravel() for a in errs[:n]]) if n else np.zeros(0)
    return e, errs[:n], errs[n:]


