"""Atomic output: write to a temp file in the same folder, then rename over the target
(:func:`natsynth.base.files.atomic_write_bytes`, the one atomic writer, re-exported here).

An interrupted or failed run never leaves a half-written file and never destroys an existing one.
:func:`check_output_path` refuses an unusable output before any work starts (so a long run does not
fail at its last step, and ``synthesize spec.toml -o spec.toml`` cannot overwrite its own input).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from natsynth.base.files import atomic_write_bytes, atomic_write_text  # the one atomic writer

__all__ = ["atomic_write_bytes", "atomic_write_text", "check_output_path", "check_distinct_outputs",
           "same_file", "write_json"]


def finite_json(obj: Any) -> Any:
    """Strict JSON: NaN and ±inf become null (other tools reject bare NaN)."""
    if isinstance(obj, float):
        return obj if obj == obj and obj not in (float("inf"), float("-inf")) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    if hasattr(obj, "tolist"):
        return finite_json(obj.tolist())
    return obj


def write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, json.dumps(finite_json(obj), indent=2, allow_nan=False) + "\n")


# -- output paths, checked before work starts -----------------------------------------------------------
def same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet): compare where they would be
        return os.path.realpath(a) == os.path.realpath(b)


def _inside(path: Path, folder: Path) -> bool:
    p, f = os.path.realpath(path), os.path.realpath(folder)
    return p == f or p.startswith(f.rstrip(os.sep) + os.sep)


def check_output_path(path: str | os.PathLike, *, kind: str = "file", inputs: Iterable[str | os.PathLike] = (),
                      option: str = "-o") -> Path:
    """Refuse an output that cannot be written, before any work starts; return it as a Path.

    ``kind="file"``: not an existing folder; the first existing ancestor a writable folder (missing
    folders are made by the writer). ``kind="dir"``: not an existing non-folder; its parent (where the
    run's output sets and the swapped link live) a writable folder. Either way the output must not
    be, or (for a folder) contain, one of ``inputs``: writing it would destroy its own input.
    Raises :class:`natsynth.cli_synthesize.CLIError` (exit 2) naming the path, ``option`` and the problem.
    """
    from .errors import CLIError

    p = Path(path)

    def bad(problem: str) -> CLIError:
        return CLIError(f"{p}: {option}: {problem}")

    if kind not in ("file", "dir"):
        raise ValueError(f"kind must be 'file' or 'dir', got {kind!r}")
    if str(path) == "" or "\0" in str(path):
        raise bad("not a usable path")
    if kind == "file":
        if p.is_dir():
            raise bad("is an existing folder; give a file name")
        if p.exists() and not p.is_file():
            raise bad("exists and is not a regular file (a device, FIFO or socket); give a file name")
    else:
        if p.exists() and not p.is_dir():
            raise bad("exists and is not a folder")
    # the nearest existing ancestor must be a folder we may create entries in
    # (for a folder too: its set store and the swapped link are made beside it)
    anc = Path(os.path.abspath(p)).parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise bad(f"{anc} is not a folder, so nothing can be written below it")
    if not os.access(anc, os.W_OK | os.X_OK) or _read_only_mount(anc):
        raise bad(f"folder {anc} is not writable")
    for inp in inputs:
        if inp is None:
            continue
        q = Path(inp)
        if kind == "file" and same_file(p, q):
            raise bad(f"is the input {q}; writing it would destroy the input")
        if kind == "dir" and _inside(q, p):
            raise bad(f"holds the input {q}; the new output set would replace it")
    return p


def _read_only_mount(folder: Path) -> bool:
    """True on a read-only mount (``os.access`` says writable there for root)."""
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except (OSError, AttributeError):
        return False


def check_distinct_outputs(paths: dict[str, str | os.PathLike | None]) -> None:
    """Two options naming the same output file (``validate -o x --csv x``) would overwrite each other."""
    from .errors import CLIError

    given = [(opt, Path(v)) for opt, v in paths.items() if v is not None]
    for i, (oa, a) in enumerate(given):
        for ob, b in given[i + 1:]:
            if same_file(a, b):
                raise CLIError(f"{b}: {ob}: is also the {oa} output; give two different files")
