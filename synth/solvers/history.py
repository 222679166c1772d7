"""What a result keeps of its iterates (``SynthesisResult.history``; issue 28's memory line).

Every iterate is kept in full while the stored iterates stay within :data:`BUDGET` (every example
and test problem is far below it: then ``history`` is the plain list of iterates it always was).
Beyond the budget (the five-link with 10,000 precision points: 36 iterates of 150,019 unknowns,
41 MiB) a result keeps, at every iteration, ΦᵀΦ (``cost_history``) and the design variables
(:attr:`PartialHistory.design`), plus the first and the last iterate in full, and says so
(``history_kept``: ``"full"`` or ``"ends"``, also in ``to_dict``). Reading a dropped iterate
raises :class:`IterateDropped`, which names the budget and the option that keeps them all:
``synthesize(..., keep_history="full")`` (or ``solve``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["BUDGET", "KEEP", "IterateDropped", "PartialHistory", "check_keep", "drops", "full_rows", "kept",
           "what_kept"]

#: the bytes of full iterates a result keeps before it keeps only the first and the last
BUDGET = 16 * 2**20
#: ``keep_history``'s values: "auto" (the budget decides) or "full" (every iterate, any size)
KEEP = ("auto", "full")


class IterateDropped(LookupError):
    """A full iterate the result did not keep (its history exceeded :data:`BUDGET`)."""


def check_keep(keep: str) -> str:
    """``keep`` when it is one of :data:`KEEP`, else ValueError naming them."""
    if keep not in KEEP:
        raise ValueError(f"keep_history must be one of {', '.join(map(repr, KEEP))}, not {keep!r}")
    return keep


class PartialHistory(Sequence):
    """The iterates of a solve whose full history exceeded the budget: ``len`` is the number of
    iterates; the first and last (``h[0]``, ``h[-1]``) are kept in full; :attr:`design` holds the
    design variables of every iterate; any other full iterate raises :class:`IterateDropped`."""

    def __init__(self, first: np.ndarray, last: np.ndarray, design: list[dict[str, float]], nbytes: int,
                 budget: int) -> None:
        self._ends, self.design, self._n = (first, last), design, len(design)
        self._nbytes, self._budget = nbytes, budget

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(self._n))]
        k = i + self._n if i < 0 else i
        if not 0 <= k < self._n:
            raise IndexError("history index out of range")
        if k == 0:
            return self._ends[0]
        if k == self._n - 1:
            return self._ends[1]
        raise IterateDropped(
            f"iterate {k} of {self._n} was not kept: the full iterates ({self._nbytes / 2**20:.1f} MiB) exceed the "
            f"history budget ({self._budget / 2**20:.0f} MiB, synth.solvers.history.BUDGET); kept: the first and last "
            f"iterates in full, ΦᵀΦ (cost_history) and the design variables (history.design) of every one; "
            f"synthesize(..., keep_history=\"full\") keeps them all")

    def __repr__(self) -> str:
        return f"PartialHistory({self._n} iterates: first and last in full, the design of each)"


def drops(problem, n: int, keep: str = "auto") -> bool:
    """Whether a history of ``n`` iterates of ``problem`` keeps only its ends under ``keep``."""
    return check_keep(keep) == "auto" and n >= 3 and n * int(problem.nx) * 8 > BUDGET


def full_rows(nx: int, keep: str = "auto") -> int:
    """The most iterates of ``nx`` unknowns that :func:`kept` keeps as a plain list without asking
    :func:`drops` (n · nx · 8 ≤ :data:`BUDGET` ⇔ n ≤ BUDGET // (8 nx)); -1 for ``keep="full"``
    (then :func:`kept` decides). One number per problem: the compiled lean path reads it
    without a call (synth.solvers.front.result_of), :func:`kept` computes it."""
    return BUDGET // (8 * max(int(nx), 1)) if keep == "auto" else -1


def kept(problem, X, keep: str = "auto"):
    """``result.history`` of the iterates ``X`` (rows in the problem's layout: a list or a stack;
    or a :class:`PartialHistory` already, returned as it is) of ``problem``: ``X`` itself as a
    list (unchanged) unless :func:`drops`, else a :class:`PartialHistory`."""
    if len(X) <= full_rows(problem.nx, keep):  # every example's: no more calls
        return X if X.__class__ is list else list(X)
    if isinstance(X, PartialHistory):
        return X
    if not drops(problem, len(X), keep):
        return X if isinstance(X, list) else list(X)
    return PartialHistory(np.array(X[0], float), np.array(X[-1], float),
                          [problem.design_values(x) for x in X], len(X) * int(problem.nx) * 8, BUDGET)


def what_kept(history) -> str:
    """``"ends"`` for a :class:`PartialHistory`, else ``"full"``."""
    return "ends" if isinstance(history, PartialHistory) else "full"
