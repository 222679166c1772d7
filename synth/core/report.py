"""What a compiled problem reports at a point: every instance's unweighted errors (kept for the
last point: a solve's report and its verdict both ask at the final point), the per-constraint
report, the design variables' values and every entity's coordinates — :class:`Reporting`, a
mixin of :class:`synth.core.problem.Problem` (the attributes it reads are the problem's)."""

from __future__ import annotations

import gc
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from .batch import split_columns as _split


@dataclass
class ConstraintReport:
    label: str
    kind: str
    rows: list[str]
    n_eq: int
    max_abs: float
    sum_sq: float


@contextmanager
def _collector_paused():
    """The cyclic garbage collector off while the block runs (and back on if it was on): the
    coordinates are hundreds of thousands of fresh lists and floats, none in a cycle, and each
    generation-0 overflow among them made the collector walk the whole heap again — two thirds of
    :meth:`Reporting.coordinates_of`'s time at 10,000 precision points."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


class Reporting:
    """Errors, report and unpacking of a :class:`synth.core.problem.Problem` at ``x``."""

    def instance_errors(self, x: np.ndarray) -> list[np.ndarray]:
        """Unweighted error ``(R, n_eq)`` of every instance, then of every check, at ``x``.

        The instances go through the fused group evaluation of :meth:`residual` (one call per
        kind, the same row-wise arithmetic as one call per instance, so the same numbers); the
        last result is kept, because a solve's report and its assessment both ask for it at the
        final point.
        """
        return self._errors_kept(x)[1]

    def error_vector(self, x: np.ndarray) -> np.ndarray:
        """The instances' unweighted errors at ``x`` as one flat vector in instance order (the
        arrays of :meth:`instance_errors` are views of it; the checks are not in it)."""
        return self._errors_kept(x)[2]

    def _errors_kept(self, x: np.ndarray) -> tuple[bytes, list[np.ndarray], np.ndarray]:
        key = np.asarray(x, float).tobytes() + self.consts.tobytes()
        cached = getattr(self, "_errors_at", None)
        if cached is not None and cached[0] == key:
            return cached
        z = self.z(x)
        out: list[np.ndarray] = []
        e = np.zeros(0)
        if self.instances:
            e = np.concatenate([kind.compute_error(_split(z[ixcat], cuts)).ravel()
                                for (kind, _, _), (ixcat, cuts, _) in zip(self._groups, self._fused)])
            e = e[self._ginv]
            out = [e[sl].reshape(inst.n_rows, inst.kind.n_eq())
                   for inst, sl in zip(self.instances, self.slices)]
        out += self._errors(z, self.checks)
        self._errors_at = (key, out, e)
        return self._errors_at

    def report(self, x: np.ndarray) -> list[ConstraintReport]:
        """Residual of every constraint instance (unweighted) and of the target checks."""
        return [ConstraintReport(**d) for d in self.report_dicts(x)]

    def report_dicts(self, x: np.ndarray) -> list[dict]:
        """:meth:`report` as the dictionaries a result holds (``rows`` a copy of the instance's):
        the largest |error| and the sum of squares of all instances of one shape ``(R, n_eq)`` by
        one reduction over their stacked errors, not one per instance (the same numbers: a
        stacked ``sum(axis=(1, 2))`` adds each instance's entries in the order ``(err**2).sum()``
        adds them; tests/test_fast_verdict.py compares)."""
        return self.report_of(self.instance_errors(x), self.error_vector(x))

    def report_of(self, errs: list[np.ndarray], e: np.ndarray) -> list[dict]:
        """:meth:`report_dicts` of the errors ``errs`` (:meth:`instance_errors`) and ``e``
        (:meth:`error_vector`) at one point."""
        n = len(self.instances)
        max_abs, sum_sq = [0.0] * n, [0.0] * n
        groups = getattr(self, "_report_groups", None)
        if groups is None:
            by_shape: dict[tuple[int, int], list[int]] = {}
            for i, inst in enumerate(self.instances):
                if inst.size:
                    by_shape.setdefault((inst.n_rows, inst.kind.n_eq()), []).append(i)
            groups = [(shape, members, np.concatenate([np.arange(self.slices[i].start, self.slices[i].stop)
                                                       for i in members]))
                      for shape, members in by_shape.items()]
            self._report_groups = groups
        if groups:
            for shape, members, at in groups:
                g = e[at].reshape(len(members), *shape)
                ma = np.abs(g).max(axis=(1, 2)).tolist()
                ss = (g**2).sum(axis=(1, 2)).tolist()
                for k, i in enumerate(members):
                    max_abs[i], sum_sq[i] = ma[k], ss[k]
        for err in errs[n:]:
            max_abs.append(float(np.abs(err).max()) if err.size else 0.0)
            sum_sq.append(float((err**2).sum()))
        return [{"label": inst.label, "kind": inst.kind.name, "rows": list(inst.rows),
                 "n_eq": inst.kind.n_eq(), "max_abs": a, "sum_sq": b}
                for inst, a, b in zip(self.instances + self.checks, max_abs, sum_sq)]

    # -- unpacking ----------------------------------------------------------------------------
    def design_values(self, x: np.ndarray, z: np.ndarray | None = None) -> dict[str, float]:
        """``{design variable: value}`` at ``x`` (``z``: its extended vector, when at hand)."""
        z = self.z(x) if z is None else z
        return {name: float(z[i]) for name, i in self.layout.design_index.items()}

    def coordinates(self, x: np.ndarray) -> dict[str, dict[str, list[float]]]:
        """``{precision point: {entity: coordinates}}`` for every entity."""
        return self.coordinates_of(self.z(x))

    def coordinates_of(self, z: np.ndarray) -> dict[str, dict[str, list[float]]]:
        """:meth:`coordinates` of the extended vector ``z`` = [x, consts]."""
        with _collector_paused():
            vals = {name: z[ix].tolist() for name, ix in self.layout.entity_index.items()}
            return {p: {name: v[i] for name, v in vals.items()}
                    for i, p in enumerate(self.model.precision_points)}

