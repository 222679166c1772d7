"""Reading spec files safely: regular files only, a size cap, bounded nesting and numbers.

A spec comes from a user who may point natsynth at anything: ``/dev/zero`` (endless), a FIFO (a
read that never returns), a directory, a symlink loop, a multi-gigabyte file, 5,000-deep TOML
arrays or a 400-digit integer. Each of these is one :class:`synth.core.errors.SpecError` naming the
file, raised before anything is parsed or built. The bytes come from natsynth's one reader
(:mod:`natsynth.base.files`); this module adds the TOML parsing and the document limits, for specs,
hardpoint tables and tune tasks alike.
"""

from __future__ import annotations

import math
import os
import tomllib  # Python >= 3.11, as pyproject requires
from pathlib import Path
from typing import Any

from natsynth.base import files
from natsynth.base.files import MAX_FILE_BYTES

from ..core.errors import SpecError

#: Deepest nesting of tables / arrays in a parsed spec (the examples nest 4 deep).
MAX_DEPTH = 32
#: Largest magnitude of an integer in a spec; every count and coordinate is far below it, and a
#: larger one cannot be converted to a float without losing what it says (or overflowing).
MAX_INT = 2**53


def safe_resolve(path: str | os.PathLike) -> Path:
    """``Path.resolve`` that never raises: a symlink loop or a path that cannot be resolved
    falls back to the absolute path (reading it then fails with a clean error)."""
    p = Path(path)
    try:
        return p.resolve()
    except (OSError, RuntimeError, ValueError):  # RuntimeError: symlink loop (Python < 3.13)
        try:
            return Path(os.path.abspath(p))
        except ValueError:  # a NUL in the path: reading it fails with a clean error
            return p


def read_regular_file(path: str | os.PathLike, limit: int = MAX_FILE_BYTES,
                      field: str = "file") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (:func:`natsynth.base.files.read_regular_file`,
    the one reader); anything else is a SpecError on ``field`` (without a file name: the caller adds
    it with :meth:`SpecError.in_file`)."""
    try:
        return files.read_regular_file(path, limit)
    except files.FileRefused as e:
        raise SpecError(field, str(e)) from None


def parse_toml(raw: bytes) -> dict[str, Any]:
    """Decode and parse TOML bytes; raises SpecError without a file name."""
    if not raw.strip():
        raise SpecError("file", "is empty")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SpecError("file", f"is not UTF-8 (byte {e.start})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SpecError("toml", f"syntax error: {e}") from None
    except ValueError as e:  # an integer beyond Python's int/str digit limit
        raise SpecError("toml", f"cannot be parsed: {e}") from None
    except RecursionError:  # tomllib recurses once per nesting level
        raise SpecError("toml", f"nesting too deep (more than {MAX_DEPTH} levels)") from None
    check_tree(doc)
    return doc


def read_toml(path: str | os.PathLike) -> dict[str, Any]:
    """Parse a TOML spec file (regular, at most :data:`MAX_FILE_BYTES`); every problem is a
    SpecError naming the file."""
    try:
        return parse_toml(read_regular_file(path))
    except SpecError as e:
        raise e.in_file(str(path)) from None
    except (RecursionError, OverflowError, MemoryError) as e:
        raise SpecError("file", f"cannot be loaded: {_limit_text(e)}", str(path)) from None


def _limit_text(e: BaseException) -> str:
    if isinstance(e, RecursionError):
        return "nested too deeply"
    if isinstance(e, OverflowError):
        return "a number is too large"
    return "out of memory"


def field_name(path: tuple[Any, ...]) -> str:
    """The spec's field notation for a path in the parsed document: ``constraint[0].points[1]``."""
    out = ""
    for k in path:
        if isinstance(k, int):
            out += f"[{k}]"
        else:
            out += f".{k}" if out else str(k)
    return out or "toml"


def check_tree(doc: Any) -> None:
    """Refuse, anywhere in the parsed document, nesting deeper than :data:`MAX_DEPTH`, integers
    beyond ±:data:`MAX_INT` and non-finite floats (TOML ``nan``, ``inf``, ``1e400``). Iterative,
    so the check itself cannot overflow the stack."""
    todo: list[tuple[Any, tuple[Any, ...]]] = [(doc, ())]
    while todo:
        node, path = todo.pop()
        if len(path) > MAX_DEPTH:
            raise SpecError(field_name(path[:MAX_DEPTH]), f"nested more than {MAX_DEPTH} levels deep")
        if isinstance(node, dict):
            todo.extend((v, path + (k,)) for k, v in node.items())
        elif isinstance(node, list):
            todo.extend((v, path + (i,)) for i, v in enumerate(node))
        elif isinstance(node, bool):
            continue
        elif isinstance(node, int) and abs(node) > MAX_INT:
            raise SpecError(field_name(path), f"integer of about {int(node.bit_length() * 0.30103) + 1} "
                            "digits is out of range (|value| ≤ 2^53)")
        elif isinstance(node, float) and not math.isfinite(node):
            raise SpecError(field_name(path), f"must be finite, got {node!r}")
