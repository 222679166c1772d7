"""Evaluation of a compiled :class:`synth.core.problem.Problem` at many points at once.

The line search evaluates Φ at ten trial points, a kinematic sweep at hundreds of configurations
each with its own drive value (its own constants), a branch trace at thousands: every method
here stacks the points into one evaluation per fused kernel and per unfused kind. Row t of each
result equals the single-point evaluation at point t (``tests/test_batched_paths.py``).
"""

from __future__ import annotations

import numpy as np

#: :meth:`BatchEvaluation.residuals` stacks the points into one call up to this many residual
#: rows in all; beyond, per-point calls win (the stacked gathers fall out of cache)
BATCH_ROWS = 6_000


def split_columns(a: np.ndarray, cuts: list[slice]) -> list[np.ndarray]:
    """The argument columns of one fused gather, as views (``np.hsplit`` costs ~10× more)."""
    return [a[:, c] for c in cuts]


_split = split_columns


def sorted_unique(a: np.ndarray) -> np.ndarray:
    """``np.unique(a)`` of a 1-D array (sorted, no repeats) without importing numpy.ma, which
    ``np.unique`` does when it returns no index arrays (~30 ms of a synthesis)."""
    s = np.sort(np.asarray(a).ravel())
    return s[np.concatenate(([True], s[1:] != s[:-1]))] if s.size else s


class BatchEvaluation:
    """Batched Φ and J of a :class:`synth.core.problem.Problem` (its mixin: the attributes used here
    are the problem's groups, fused kernel, scatter and constants)."""

    def z_rows(self, X: np.ndarray) -> np.ndarray:
        """The extended vectors ``[x, consts]`` of the rows of ``X (T, nx)``: ``(T, nz)``."""
        return np.concatenate([X, np.broadcast_to(self.consts, (X.shape[0], self.consts.size))], axis=1)

    @property
    def polynomial_line(self) -> bool:
        """Whether :meth:`residuals_along` expands Φ in t (a polynomial fused kernel) rather than
        evaluating every trial point: only then is it cheaper than :meth:`residuals`."""
        return self.kernel is not None and self.kernel.polynomial

    def residuals(self, X: np.ndarray) -> np.ndarray:
        """Weighted Φ at several points at once: ``X`` ``(T, nx)`` → ``(T, m)``.

        Row t equals ``residual(X[t])``: every kind is vectorised over rows, so the T points are
        stacked as T × R rows of one call per constraint instance (the line search uses this).
        """
        X = np.atleast_2d(np.asarray(X, float))
        T = X.shape[0]
        if not self.instances:
            return np.zeros((T, 0))
        if T * self.m > BATCH_ROWS:  # larger problems: one point at a time is faster (measured)
            return np.stack([self.residual(x) for x in X])
        return self.residuals_z(self.z_rows(X))

    def residuals_z(self, Z: np.ndarray) -> np.ndarray:
        """Weighted Φ of several extended vectors ``Z (T, nx + n_consts)`` in one stacked call per
        kind (no size limit: the caller chunks). Each row may carry its own constants (a batched
        kinematic sweep: one drive value per row)."""
        T = Z.shape[0]
        if self.kernel is not None and self.kernel.all_rows:
            return self.kernel.residual(Z)
        out = np.empty((T, self.m), dtype=Z.dtype)
        if self.kernel is not None:
            out[:, self.kernel.rows] = self.kernel.residual(Z)
        self._rest_residuals(Z, out)
        return out

    def _rest_residuals(self, Z: np.ndarray, out: np.ndarray) -> None:
        """The unfused groups' weighted rows of Φ at ``Z (T, nz)``, written into ``out (T, m)``."""
        T = Z.shape[0]
        for g, rowpos, w in self._rest:
            kind, index, _ = self._groups[g]
            ixcat, cuts, _ = self._fused[g]
            R = index[0].shape[0]
            args = _split(Z[:, ixcat].reshape(T * R, ixcat.shape[1]), cuts)
            e = kind.compute_error(args).reshape(T, R * kind.n_eq())
            out[:, rowpos] = e if w is None else e * w

    def residuals_along(self, x: np.ndarray, dx: np.ndarray, ts: np.ndarray) -> np.ndarray:
        """Weighted Φ(x + t·Δx) for every t of ``ts (T,)``: ``(T, m)``, equal to
        ``residuals(x + ts[:, None] * dx)`` up to rounding.

        The fused rows are polynomials in t (:meth:`synth.core.fused.FusedKernel.along`), so a line
        search of any number of trial points costs about two residual evaluations; the unfused
        groups are evaluated at the trial points.
        """
        ts = np.asarray(ts, float).reshape(-1)
        if not self.polynomial_line:
            return self.residuals(x + ts[:, None] * dx)
        coef = self.kernel.along(self.z(x), dx)  # (D + 1, rows)
        fused = (ts[:, None] ** np.arange(coef.shape[0])) @ coef
        if self.kernel.all_rows:
            return fused
        out = np.empty((ts.size, self.m))
        out[:, self.kernel.rows] = fused
        X = x + ts[:, None] * dx
        self._rest_residuals(self.z_rows(X), out)
        return out

    def jacobians_z(self, Z: np.ndarray) -> np.ndarray | None:
        """Dense J at several extended vectors ``Z (T, nx + n_consts)``: ``(T, m, nx)``, or None
        when some block names one (row, unknown) twice (then call :meth:`jacobian_dense` per
        point). Entries that two blocks share are summed, as the CSR assembly does."""
        T, m, nx = Z.shape[0], self.m, self.nx
        if not self._block_unique():
            return None
        buf = np.zeros((T, m * nx + 1))
        if self.kernel is not None:
            buf[:, self.kernel.jac_key] = self.kernel.jacobian(Z)
        sc = self._scatter_indices()
        add = self._rest_blocks_duplicate()
        for g, _, _ in self._rest:
            kind, index, _ = self._groups[g]
            ixcat, cuts, w = self._fused[g]
            R = index[0].shape[0]
            args = _split(Z[:, ixcat].reshape(T * R, ixcat.shape[1]), cuts)
            for b, blk in zip(range(*self._group_blocks[g]), kind.compute_jacobian(args)):
                pos = sc[b][1]
                v = np.broadcast_to(blk if w is None else blk * np.tile(w, (T, 1, 1)),
                                    (T * R, *pos.shape[1:])).reshape(T, *pos.shape)
                if add:
                    buf[:, pos] += v
                else:
                    buf[:, pos] = v
        return buf[:, :-1].reshape(T, m, nx)

    def _block_unique(self) -> bool:
        """Whether no block of :meth:`_scatter_indices` writes one dense position twice (so a
        fancy-index ``+=`` per block sums every duplicate)."""
        if getattr(self, "_unique_blocks", None) is None:
            spare = self.m * self.nx
            ok = True
            sc = self._scatter_indices()
            for g, _, _ in self._rest:
                for b in range(*self._group_blocks[g]):
                    d = sc[b][1][sc[b][1] != spare]
                    ok = ok and sorted_unique(d).size == d.size
            self._unique_blocks = ok
        return self._unique_blocks
