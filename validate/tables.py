"""natsynth's one CSV writer (and the atomic text writer under it).

Every CSV natsynth writes — curve and golden files, ``natsynth run``'s curves, ``analyze`` /
``tune``, ``explore``, ``sensitivity``, ``montecarlo``, ``homotopy`` tables — is written by
:func:`write_table`: the header row first (one name per column, the unit in the name:
``travel_mm``, ``camber_deg``), then one row per record, comma-separated, nothing else. So
``pandas.read_csv(path)`` and ``numpy.genfromtxt(path, delimiter=",", names=True)`` read it with
their defaults (tests/test_outputs.py). What made the file is in a JSON **sidecar** beside it,
``<name>.csv.json``::

    {"natsynth_csv": 1, "file": "curves_mujoco.csv", "sha256": "<of the CSV bytes>",
     "rows": 201, "columns": ["drive_deg", ...], "provenance": {"natsynth": "0.1.0", ...},
     "about": "natsynth run of fourbar, mujoco sweep"}

``provenance`` is the same dict as result.json's and validation.json's ``"provenance"`` (built by
the app, ``natsynth.provenance``, and passed in: validate never imports the app).

The module sits in ``validate`` because that is the lowest layer that writes CSV (golden files)
and every caller can import it downward: the app does, and validate must import nothing of synth
or the app. It imports only the standard library, numpy and natsynth.base.files (the one reader and
atomic writer).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

import natsynth.base.files as files
from natsynth.base.files import atomic_write_text  # the one atomic writer (validate imports nothing of synth)

#: the version of the sidecar's layout
SIDECAR_FORMAT = 1
#: largest sidecar read: provenance and a few comments, a few kB
MAX_SIDECAR_BYTES = 2**20


def sidecar_path(path: str | os.PathLike) -> str:
    """Where the provenance of the CSV ``path`` is: ``path`` + ``.json``."""
    return os.fspath(path) + ".json"


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf") if math.isinf(x) else f"{x:.15g}"
    return " ".join(str(v).split())  # a newline inside a cell would split the record for a naive reader


#: characters a column name cannot carry as they are: the CSV's own delimiters and quote, a
#: separator some readers sniff (``;``), blanks (curve readers split on them) and, through
#: :func:`column_name`, every character that is not printable (controls, U+202E, U+200B, ...)
_UNSAFE = re.compile(r'[,;"\s]')


def _percent(ch: str) -> str:
    return "".join(f"%{b:02X}" for b in ch.encode("utf-8", "surrogatepass"))


def column_name(name: str) -> str:
    """``name`` as a CSV column name any reader takes as it is: the characters above, a leading
    ``#`` (a comment to numpy and others) and non-printable characters percent-encoded per UTF-8
    byte, everything else verbatim (an ordinary name is unchanged); the empty name is ``%00``.

    A literal ``%`` is kept, so that names already percent-encoded (MJCF site names,
    :func:`natsynth.mjcf_export.site_name`, which encodes ``%`` itself) are not encoded twice; two
    names that meet here are refused by :func:`table_text` as a duplicate column."""
    if not isinstance(name, str):
        raise TypeError(f"a column name is text, got {type(name).__name__}")
    out = "".join(_percent(c) if _UNSAFE.match(c) or not c.isprintable() else c for c in name)
    return ("%23" + out[1:] if out.startswith("#") else out) or "%00"


def table_text(columns: Mapping[str, Sequence[Any] | np.ndarray]) -> str:
    """The CSV text of ``columns`` (name -> values, all of one length): the header row, then the
    rows. Floats with 15 significant digits (a round trip is exact to ~1e-15 relative), NaN as
    ``nan``, None as an empty cell, booleans ``true`` / ``false``, text as it is (quoted where the
    CSV needs it)."""
    if not columns:
        raise ValueError("no columns to write")
    cols = {k: (np.asarray(v).ravel() if isinstance(v, np.ndarray) else list(v)) for k, v in columns.items()}
    n = {len(v) for v in cols.values()}
    if len(n) != 1:
        raise ValueError(f"columns of different lengths: { {k: len(v) for k, v in cols.items()} }")
    cols = {column_name(k): v for k, v in cols.items()}
    if len(cols) != len(columns):
        raise ValueError(f"two column names are one after encoding: {list(columns)}")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(cols))
    for i in range(n.pop()):
        w.writerow([_cell(v[i]) for v in cols.values()])
    return buf.getvalue()


def rows_text(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """:func:`table_text` of a table given row by row (``header`` names, one sequence per row)."""
    header = list(header)
    if any(len(r) != len(header) for r in rows):
        raise ValueError(f"a row's length differs from the header's {len(header)}")
    if len(set(header)) != len(header):
        raise ValueError(f"duplicate column name in {header}")
    return table_text({h: [r[j] for r in rows] for j, h in enumerate(header)})


def sidecar(path: str | os.PathLike, text: str, provenance: Mapping[str, Any] | None = None,
            about: str | None = None, **extra: Any) -> dict[str, Any]:
    """The sidecar dict of the CSV text ``text`` to be written at ``path``."""
    head = next(csv.reader([text.split("\n", 1)[0]]))
    return {"natsynth_csv": SIDECAR_FORMAT, "file": os.path.basename(os.fspath(path)),
            "sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(),
            "rows": max(text.count("\n") - 1, 0), "columns": head,
            "provenance": None if provenance is None else dict(provenance), "about": about, **extra}


def write_table(path: str | os.PathLike, columns: Mapping[str, Sequence[Any] | np.ndarray], *,
                provenance: Mapping[str, Any] | None = None, about: str | None = None,
                **extra: Any) -> None:
    """Write ``columns`` as CSV at ``path`` (:func:`table_text`) and its sidecar
    ``path.json`` (provenance, ``about``: one line on what the table is, and ``extra`` keys), each
    atomically. The sidecar is written first: a CSV is never newer than what says where it came from
    (after a kill between the two, the sidecar's ``sha256`` tells that the CSV is the old one)."""
    write_table_text(path, table_text(columns), provenance=provenance, about=about, **extra)


def write_table_text(path: str | os.PathLike, text: str, *, provenance: Mapping[str, Any] | None = None,
                     about: str | None = None, **extra: Any) -> None:
    """:func:`write_table` for text made by :func:`table_text` (a caller that builds the text once
    to check or show it)."""
    meta = sidecar(path, text, provenance, about, **extra)
    atomic_write_text(sidecar_path(path), json.dumps(meta, indent=2, allow_nan=False) + "\n")
    atomic_write_text(path, text)


def read_sidecar(path: str | os.PathLike) -> dict[str, Any] | None:
    """The sidecar of the CSV ``path`` (None when it has none or it is not JSON)."""
    try:
        d = json.loads(files.read_text(sidecar_path(path), MAX_SIDECAR_BYTES))
    except (files.FileRefused, ValueError, RecursionError):
        return None
    return d if isinstance(d, dict) else None
