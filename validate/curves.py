"""Curve (golden) files: strict reading, atomic writing.

A curve file is CSV: one header row of quantity names with the unit as the last ``_`` part
(``travel_mm,camber_deg,toe_deg,lateral_mm``), then one row per sweep point; what made it is in
the sidecar ``<file>.json`` (:mod:`validate.tables`, natsynth's one CSV writer). The reader also
accepts ``#`` comment lines (older natsynth files began with a provenance line). The first column
is the abscissa (the drive value or wheel travel). Numbers are written with 15 significant digits
so that a round trip is exact to ~1e-15 relative.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .files import read_text
from .tables import atomic_write_text, table_text, write_table_text

__all__ = ["CurveFileError", "Curves", "atomic_write_text", "curves_text", "read_curves", "write_curves"]


@dataclass
class Curves:
    """Columns read from (or to be written to) a curve file.

    Attributes
    ----------
    columns : dict[str, np.ndarray]
        Quantity name (with unit suffix) -> (N,) values, in file order; the first is the abscissa.
    comments : list[str]
        The ``#`` lines without the leading ``#`` and space.
    """

    columns: dict[str, np.ndarray]
    comments: list[str] = field(default_factory=list)

    @property
    def abscissa(self) -> str:
        """Name of the first column."""
        return next(iter(self.columns))

    def __getitem__(self, k: str) -> np.ndarray:
        return self.columns[k]

    def __contains__(self, k: object) -> bool:
        return k in self.columns

    def __len__(self) -> int:
        return len(self.columns[self.abscissa]) if self.columns else 0


#: Largest curve file read (a golden of 100,000 rows of 10 columns is ~20 MB less than this).
MAX_CURVE_BYTES = 16 * 2**20
#: Unit suffixes a curve column may carry (``camber_deg``); ``u`` is the unitless planar length.
KNOWN_UNITS = frozenset({"deg", "rad", "mm", "cm", "m", "u", "in"})


class CurveFileError(ValueError):
    """A curve (golden) file is malformed; the message is one line naming the file (and row/column)."""


def curves_text(curves: dict[str, np.ndarray] | Curves) -> str:
    """The CSV text ``write_curves`` writes: the header row, then the rows (natsynth's one CSV
    writer, :func:`validate.tables.table_text`; no comment line, so any CSV reader reads it)."""
    cols = curves.columns if isinstance(curves, Curves) else curves
    if not cols:
        raise ValueError("no columns to write")
    arrs = {k: np.asarray(v, float).ravel() for k, v in cols.items()}
    return table_text(arrs)


def write_curves(path: str | os.PathLike, curves: dict[str, np.ndarray] | Curves,
                 provenance: Mapping[str, Any] | str | None = None, comments: list[str] | None = None,
                 about: str | None = None) -> None:
    """Write curves as CSV, atomically, with what made them in the sidecar ``path.json``
    (:func:`validate.tables.write_table`).

    Parameters
    ----------
    path : path
        Output file (parent directories are created).
    curves : dict or Curves
        Name -> (N,) array, abscissa first; all of one length.
    provenance : dict or str, optional
        The sidecar's ``provenance`` (the app's versions and spec SHA-256); a string is taken as
        ``about`` (what the curves are), as written in the ``#`` line of older files.
    comments : list[str], optional
        More notes, in the sidecar's ``comments``.
    about : str, optional
        One line on what the curves are.
    """
    if isinstance(provenance, str):
        provenance, about = None, provenance if about is None else f"{about}; {provenance}"
    extra = {"comments": list(comments)} if comments else {}
    write_table_text(path, curves_text(curves), provenance=provenance, about=about, **extra)


def _read_text(path: str | os.PathLike) -> str:
    where = os.fspath(path)
    return read_text(where, MAX_CURVE_BYTES, where, CurveFileError, accepted_for="a curve file")


def _column_problem(name: str, units: frozenset[str]) -> str:
    if not name:
        return "empty column name"
    if not name.isprintable() or any(ch.isspace() for ch in name):
        return f"column name {name!r} has blanks or control characters"
    unit = name.rsplit("_", 1)[-1] if "_" in name else ""
    if unit not in units:
        return (f"column {name!r}: unknown unit {unit!r} (the last _ part must be one of "
                f"{', '.join(sorted(units))})")
    return ""


def read_curves(path: str | os.PathLike, units: frozenset[str] | set[str] = KNOWN_UNITS) -> Curves:
    """Read a curve CSV written by ``write_curves`` (or any comma-separated file with one header row).

    Strict on purpose: a golden file is a reference, so every defect is an error rather than a
    guess. A UTF-8 byte-order mark is accepted (stripped).

    Parameters
    ----------
    path : path
        A regular file of at most ``MAX_CURVE_BYTES``.
    units : set of str
        Accepted unit suffixes of the column names.

    Returns
    -------
    Curves

    Raises
    ------
    CurveFileError (a ValueError)
        One line naming the file and, where it applies, the line and column: no header, no data
        row, a ragged row, a cell that is not a finite number, a duplicate or unit-less column, a
        semicolon- or tab-separated file, an abscissa that is not strictly monotonic.
    """
    where = os.fspath(path)
    text = _read_text(path)
    comments: list[str] = []
    body: list[tuple[int, str]] = []
    for no, line in enumerate(text.splitlines(), start=1):
        if line.startswith("#"):
            comments.append(line[1:].strip())
        elif line.strip():
            body.append((no, line))
    if not body:
        raise CurveFileError(f"{where}: empty: no header row")
    hno, hline = body[0]
    if "," not in hline and (";" in hline or "\t" in hline):
        sep = "semicolons" if ";" in hline else "tabs"
        raise CurveFileError(f"{where}: line {hno}: columns separated by {sep}; a curve file is "
                             "comma-separated")
    head = [h.strip() for h in next(csv.reader([hline]))]
    for h in head:
        why = _column_problem(h, frozenset(units))
        if why:
            raise CurveFileError(f"{where}: line {hno}: {why}")
    dup = sorted({h for h in head if head.count(h) > 1})
    if dup:
        raise CurveFileError(f"{where}: line {hno}: duplicate column {dup[0]!r}")
    if len(body) == 1:
        raise CurveFileError(f"{where}: header only: no data rows")
    data = np.empty((len(body) - 1, len(head)))
    for i, (no, line) in enumerate(body[1:]):
        cells = next(csv.reader([line]))
        if len(cells) != len(head):
            raise CurveFileError(f"{where}: line {no}: {len(cells)} cells, the header has {len(head)}")
        for j, cell in enumerate(cells):
            try:
                x = float(cell)
            except ValueError:
                raise CurveFileError(f"{where}: line {no}: column {head[j]}: {cell.strip()[:40]!r} "
                                     "is not a number") from None
            if not math.isfinite(x):
                raise CurveFileError(f"{where}: line {no}: column {head[j]}: {cell.strip()!r} is not finite")
            data[i, j] = x
    x = data[:, 0]
    if x.size > 1:
        # the abscissa is what a regression re-sweeps and interpolates on: it must be a function
        sign = np.sign(np.diff(x))
        bad = np.flatnonzero(sign != sign[0]) if sign[0] != 0 else np.array([0])
        if bad.size:
            k = int(bad[0]) + 1          # data row k repeats or reverses the direction
            raise CurveFileError(f"{where}: line {body[k + 1][0]}: column {head[0]}: the abscissa is not "
                                 f"strictly monotonic ({x[k - 1]:g} then {x[k]:g})")
    return Curves({h: data[:, j].copy() for j, h in enumerate(head)}, comments)
