"""Block-arrow structure of a synthesis Jacobian, and the normal equations solved on it.

The unknowns are ``x = [q¹ … qᴺ, b]`` (precision point by precision point, then the free design
variables). An equation of one precision point touches only that point's ``qⁱ`` and ``b``; an
equation without any ``q`` (e.g. a minimum-change row on a design variable) touches only ``b``::

        ⎡ Q₁          B₁ ⎤                      ⎡ H₁          G₁ ⎤
    J = ⎢    ⋱        ⋮  ⎥        JᵀJ + μD =    ⎢    ⋱        ⋮  ⎥      (paper eq 31)
        ⎢       Q_N   B_N⎥                      ⎢       H_N   G_N⎥
        ⎣             B₀ ⎦                      ⎣ G₁ᵀ … G_Nᵀ  C  ⎦

so the normal equations are solved by eliminating each ``qⁱ`` block (N small dense solves, batched)
and one dense Schur complement in ``b``: linear in N, where a general sparse factorisation of
JᵀJ spends most of its time ordering. A problem with an equation that ties precision points
together (``2@1``) has no such structure; :func:`BlockArrow.of` then returns None and the solvers
use sparse LU.
"""

from __future__ import annotations

import numpy as np


def row_points(problem, N: int, nb: int, n_q: int) -> tuple[np.ndarray, ...]:
    """The CSR pattern of ``problem``'s Jacobian read by precision point (``N`` points of ``nb``
    pose unknowns each, the first ``n_q`` columns): each nonzero's row and column, whether its
    column is a pose unknown, and per row the lowest and highest precision point whose poses it
    touches (``N`` and −1 for a row that touches none). A row with ``lo == hi`` belongs to one
    precision point."""
    m = problem.m
    row = np.repeat(np.arange(m), np.diff(problem._csr_indptr))
    cols = problem._csr_indices.astype(np.int64)
    isq = cols < n_q
    hi = np.full(m, -1)
    np.maximum.at(hi, row[isq], cols[isq] // nb)
    lo = np.full(m, N)
    np.minimum.at(lo, row[isq], cols[isq] // nb)
    return row, cols, isq, lo, hi


class BlockArrow:
    """Where each nonzero of the CSR Jacobian goes in the dense blocks ``Q (N, mb, nb)``,
    ``B (N, mb, nd)`` and ``B₀ (m₀, nd)`` (``mb``: most equations of one precision point; shorter
    blocks are padded with zero rows)."""

    def __init__(self, N: int, nb: int, nd: int, mb: int, m0: int, nnz: int, parts: dict) -> None:
        self.N, self.nb, self.nd, self.mb, self.m0, self.nnz = N, nb, nd, mb, m0, nnz
        self.n_q = N * nb
        self.nx = self.n_q + nd
        self.__dict__.update(parts)

    @classmethod
    def of(cls, problem) -> BlockArrow | None:
        """The structure of ``problem.jacobian`` (a :class:`synth.core.problem.Problem`), or None."""
        N = len(problem.model.precision_points)
        n_q, nx, m = problem.layout.n_q, problem.nx, problem.m
        if N == 0 or n_q == 0 or n_q % N or m == 0:
            return None
        nb, nd = n_q // N, nx - n_q
        row, cols, isq, lo, hi = row_points(problem, N, nb, n_q)
        blk = cols // nb
        hasq = hi >= 0
        if np.any(hasq & (lo != hi)):
            return None  # an equation ties precision points together
        rb = np.where(hasq, hi, -1)
        rows_q, rows_0 = np.flatnonzero(hasq), np.flatnonzero(~hasq)
        order = rows_q[np.argsort(rb[rows_q], kind="stable")]
        counts = np.bincount(rb[rows_q], minlength=N)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        local = np.zeros(m, np.int64)
        local[order] = np.arange(order.size) - starts[rb[order]]
        local[rows_0] = np.arange(rows_0.size)
        mb = int(counts.max())
        eQ = np.flatnonzero(isq)
        eB = np.flatnonzero(~isq & hasq[row])
        e0 = np.flatnonzero(~isq & ~hasq[row])
        # one buffer: rows of [Q | B | r] per precision point, then rows of [B0 | r0]; every
        # nonzero of J and every residual has one destination in it
        w = nb + nd + 1
        pr = rb * mb + local                                   # padded row of each q-row
        # int32 when the buffer's size fits (8 → 4 B a nonzero, held for the problem's life; only
        # numpy indexes with it, and entries_of's arithmetic on it stays below that size)
        dest = np.empty(cols.size, np.int32 if N * mb * w + rows_0.size * (nd + 1) < 2**31 - 1 else np.int64)
        dest[eQ] = pr[row[eQ]] * w + cols[eQ] - blk[eQ] * nb
        dest[eB] = pr[row[eB]] * w + nb + cols[eB] - n_q
        dest[e0] = N * mb * w + local[row[e0]] * (nd + 1) + cols[e0] - n_q
        rdest = np.empty(m, np.int64)
        rdest[rows_q] = pr[rows_q] * w + nb + nd
        rdest[rows_0] = N * mb * w + local[rows_0] * (nd + 1) + nd
        parts = {"dest": dest, "rdest": rdest}
        return cls(N, nb, nd, mb, rows_0.size, cols.size, parts)

    # -- blocks ---------------------------------------------------------------------------------
    def fill(self, data: np.ndarray, r: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``K (N, mb, nb+nd+1) = [Q | B | r]`` per precision point and ``K₀ (m₀, nd+1) =
        [B₀ | r₀]`` from the CSR data of J (and the residual, else zeros)."""
        N, mb, nb, nd = self.N, self.mb, self.nb, self.nd
        w = nb + nd + 1
        buf = np.zeros(N * mb * w + self.m0 * (nd + 1))
        buf[self.dest] = data
        if r is not None:
            buf[self.rdest] = r
        a = N * mb * w
        return buf[:a].reshape(N, mb, w), buf[a:].reshape(self.m0, nd + 1)

    def blocks(self, data: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Q, B, B₀)`` from the CSR data of J (views into :meth:`fill`'s buffer)."""
        K, K0 = self.fill(data)
        nb, nd = self.nb, self.nd
        return K[:, :, :nb], K[:, :, nb:nb + nd], K0[:, :nd]

    def row_entries(self) -> tuple[np.ndarray, ...]:
        """The nonzeros of J row by row, for a kernel that forms the blocks' products from them
        (:mod:`synth.solvers._block_kernels`): ``ptr`` (CSR over the ``N·mb`` padded block rows,
        then the ``m₀`` design-only rows), ``qend`` (per row, where its entries on b begin: those
        on q come first), each entry's column (``< nb``: its block's pose unknown, else ``nb`` +
        design index) and its index in the CSR data, and each row's residual index (−1: a
        padding row). Built once, from :meth:`fill`'s destinations."""
        got = getattr(self, "_row_entries", None)
        if got is None:
            got = self._row_entries = self.entries_of(self.dest)
        return got

    def entries_of(self, dest: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`row_entries` of the entries whose :meth:`fill` destinations are ``dest`` (a
        subset of J's nonzeros, e.g. those a fused kernel computes: the others are structural
        zeros), each entry's index being its position in ``dest``."""
        N, mb, nb, nd = self.N, self.mb, self.nb, self.nd
        w, a = nb + nd + 1, N * mb * (nb + nd + 1)
        q = dest < a
        row = np.where(q, dest // w, N * mb + (dest - a) // (nd + 1))
        col = np.where(q, dest % w, nb + (dest - a) % (nd + 1))
        order = np.argsort(row * w + col, kind="stable")
        nrow = N * mb + self.m0
        ptr = np.searchsorted(row[order], np.arange(nrow + 1)).astype(np.int64)
        rsrc = np.full(nrow, -1, np.int64)
        rq = self.rdest < a
        rrow = np.where(rq, self.rdest // w, N * mb + (self.rdest - a) // (nd + 1))
        rsrc[rrow] = np.arange(self.rdest.size)
        col = col[order].astype(np.int64)
        onq = np.concatenate([[0], np.cumsum(col < nb)])
        qend = ptr[:-1] + (onq[ptr[1:]] - onq[ptr[:-1]])
        return ptr, qend, col, order.astype(np.int64), rsrc

    def matches(self, J) -> bool:
        """Whether ``J`` has the shape and nonzero count this structure was built for."""
        return J.shape[1] == self.nx and J.nnz == self.nnz

    # -- normal equations -------------------------------------------------------------------------
    def normal_step(self, data: np.ndarray, r: np.ndarray, damping: float = 0.0,
                    floor: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
        """Solve (JᵀJ + μD + εI) Δx = −Jᵀr exactly as :func:`synth.solvers.common.normal_step`
        does (same D, same floor), by block elimination; returns (Δx, Jᵀr)."""
        N, nb, nd = self.N, self.nb, self.nd
        K, K0 = self.fill(data, r)
        P = K[:, :, :nb].transpose(0, 2, 1) @ K                # Qᵀ[Q | B | r] = [H | G | g_q]
        H = P[:, :, :nb]
        G = P[:, :, nb:nb + nd]
        gq = P[:, :, nb + nd]
        Kb = K[:, :, nb:].reshape(-1, nd + 1)
        M = Kb.T @ Kb + K0.T @ K0                             # [Bᵀ B, Bᵀ r] summed: [C | g_b]
        C = M[:nd, :nd]
        gb = M[:nd, nd]
        d = np.concatenate([np.diagonal(H, axis1=1, axis2=2).ravel(), np.diag(C)])
        scale = d.max() if d.size and d.max() > 0 else 1.0
        reg = damping * np.maximum(d, floor * scale) + floor * scale
        ii = np.arange(nb)
        H[:, ii, ii] += reg[:self.n_q].reshape(N, nb)
        jj = np.arange(nd)
        C[jj, jj] += reg[self.n_q:]
        X = np.linalg.solve(H, P[:, :, nb:])                   # H⁻¹ [G | g_q]
        XG, Xg = X[:, :, :nd], X[:, :, nd]
        if nd:
            S = C - G.reshape(-1, nd).T @ XG.reshape(-1, nd)
            t = -gb + G.reshape(-1, nd).T @ Xg.ravel()
            db = np.linalg.solve(S, t)
            dq = -Xg - XG @ db
        else:
            db = np.zeros(0)
            dq = -Xg
        dx = np.concatenate([dq.ravel(), db])
        if not np.all(np.isfinite(dx)):
            raise np.linalg.LinAlgError("normal equations are singular")
        return dx, np.concatenate([gq.ravel(), gb])

    # -- rank -------------------------------------------------------------------------------------
    def rank(self, data: np.ndarray, smax: float, rtol: float = 1e-9):
        """Numerical rank of J and an orthonormal basis of its null space restricted to ``b``.

        rank [Q B] = Σ rank Qᵢ + rank((I − Pᵢ) Bᵢ; B₀) with Pᵢ the projector on range(Qᵢ);
        singular values below ``rtol × smax`` count as zero (``smax``: largest of J).
        Returns ``(rank, design_null)`` where ``design_null`` (nd, k) are the design components
        of an orthonormal basis of the null-space directions that move ``b``.
        """
        nd = self.nd
        Q, B, B0 = self.blocks(data)
        U, s, Vt = np.linalg.svd(Q, full_matrices=False)    # (N, mb, k), (N, k), (N, k, nb)
        tol = max(smax, 1e-300) * rtol
        keep = s > tol
        rank_q = int(keep.sum())
        Uk = U * keep[:, None, :]
        Bp = B - Uk @ (Uk.transpose(0, 2, 1) @ B)          # B off the range of each Qᵢ
        if nd == 0:  # every design variable held: no b columns (reshape(-1, 0) is an error)
            return rank_q, np.zeros((0, 0))
        M = np.concatenate([Bp.reshape(-1, nd), B0])
        _, sb, Vbt = np.linalg.svd(M, full_matrices=M.shape[0] < nd)
        rank_b = int((sb > tol).sum())
        W = Vbt[rank_b:].T                                   # (nd, k) design null directions
        if W.shape[1] == 0:
            return rank_q + rank_b, np.zeros((nd, 0))
        inv = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
        BW = B @ W                                           # (N, mb, k)
        DQ = -(Vt.transpose(0, 2, 1) * inv[:, None, :]) @ (U.transpose(0, 2, 1) @ BW)
        basis, _ = np.linalg.qr(np.concatenate([DQ.reshape(self.n_q, -1), W]))
        return rank_q + rank_b, basis[self.n_q:]
