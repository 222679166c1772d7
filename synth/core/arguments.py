"""Checks of the Python API's arguments: each wrong type or shape is one :class:`SpecError`
naming the field (``points.C.initial[1]``, ``design.L.value``, ``synthesize.model``), never an
AttributeError or IndexError from deep inside.

Numbers are Python or numpy reals (``np.float32(2)``, a 0-d array); coordinates are lists,
tuples or 1-d numpy arrays of such numbers. A bool is not a number, and a string is neither a
number nor a list (``"12"`` is not two precision points).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from itertools import chain
from typing import Any

import numpy as np

from .errors import SpecError

#: Largest magnitude of any number a model holds (beyond it, squares overflow the tolerances)
MAX_ABS = 1e12


def _what(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}"
    return f"{type(value).__name__} {value!r}"[:200]


def is_real(value: Any) -> bool:
    """A real number: int, float, a numpy integer or floating scalar, a 0-d real array (no bool)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value.dtype.kind in "iuf"
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def finite(value: Any, fieldname: str) -> float:
    """``value`` as a finite float within ±MAX_ABS."""
    if not is_real(value):
        raise SpecError(fieldname, f"expected a number, got {_what(value)}")
    try:
        v = float(value)
    except OverflowError:  # an integer beyond the float range
        raise SpecError(fieldname, "is out of range (|value| > 1e12)") from None
    if not math.isfinite(v):
        raise SpecError(fieldname, f"must be finite, got {value!r}")
    if abs(v) > MAX_ABS:
        raise SpecError(fieldname, f"{value!r} is out of range (|value| > 1e12)")
    return v


def sequence(value: Any, fieldname: str, what: str) -> list:
    """A list, tuple or 1-d array as a list (a string, a dict, a set or a scalar is refused)."""
    if isinstance(value, np.ndarray):
        if value.ndim != 1:
            raise SpecError(fieldname, f"expected a list of {what}, got {_what(value)}")
        return value.tolist()
    if not isinstance(value, (list, tuple)):
        raise SpecError(fieldname, f"expected a list of {what}, got {_what(value)}")
    return list(value)


def coords(value: Any, dim: int, fieldname: str) -> np.ndarray:
    """``dim`` finite coordinates (a list, tuple or 1-d array of numbers)."""
    items = sequence(value, fieldname, f"{dim} numbers")
    if len(items) != dim:
        raise SpecError(fieldname, f"expected {dim} coordinates, got {len(items)}")
    return np.array([finite(v, f"{fieldname}[{i}]") for i, v in enumerate(items)])


#: the element types :func:`coords_rows` converts in one array call: for them ``float(v)`` and
#: numpy's conversion are the same number (anything else, bools included, goes through
#: :func:`coords`, which names the entry that is wrong)
_PLAIN_NUMBERS = frozenset({float, int, np.float64, np.float32, np.int64, np.int32})


def coords_rows(rows: list, dim: int) -> np.ndarray | None:
    """``rows`` as one ``(len(rows), dim)`` float array when each row is a list or tuple of
    ``dim`` plain numbers (``_PLAIN_NUMBERS``), all finite within ±MAX_ABS — what :func:`coords`
    gives row by row, in one call (its per-entry checks were most of building a model of 10,000
    precision points). None when any row is anything else: then :func:`coords` on each row finds
    the first wrong entry and names it."""
    if not set(map(type, rows)) <= {list, tuple}:
        return None
    if not set(map(type, chain.from_iterable(rows))) <= _PLAIN_NUMBERS:
        return None
    try:
        a = np.array(rows, dtype=float)
    except (ValueError, OverflowError):  # ragged rows, an integer beyond the float range
        return None
    if a.shape != (len(rows), dim) or not (np.abs(a) <= MAX_ABS).all():  # NaN fails it too
        return None
    return a


def whole(value: Any, fieldname: str, lo: int, hi: int) -> int:
    """An int (or numpy integer) in ``lo..hi``; 2.0 and True are refused, not converted."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise SpecError(fieldname, f"expected a whole number from {lo} to {hi}, got {_what(value)}")
    if not lo <= int(value) <= hi:
        raise SpecError(fieldname, f"expected a whole number from {lo} to {hi}, got {int(value)}")
    return int(value)


def flag(value: Any, fieldname: str) -> bool:
    """True or False (numpy's bool too)."""
    if not isinstance(value, (bool, np.bool_)):
        raise SpecError(fieldname, f"expected true or false, got {_what(value)}")
    return bool(value)


def text(value: Any, fieldname: str) -> str:
    if not isinstance(value, str):
        raise SpecError(fieldname, f"expected a string, got {_what(value)}")
    return value


def mapping(value: Any, fieldname: str, what: str) -> Mapping:
    if not isinstance(value, Mapping):
        raise SpecError(fieldname, f"expected a mapping of {what}, got {_what(value)}")
    return value
