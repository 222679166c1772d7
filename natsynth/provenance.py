"""What made an output: natsynth's version, the versions of the libraries it ran on and the spec's
SHA-256 — the one dict every result.json, validation.json, CSV sidecar and MJCF carries under the
key ``provenance``::

    {"natsynth": "0.1.0", "python": "3.11.7", "numpy": "2.4.6", "scipy": "1.17.1",
     "mujoco": "4.2.0", "matplotlib": "3.11.2", "spec_sha256": "<64 hex digits>"}

A library the command already imported reports its own ``__version__`` (what actually ran); one
it did not import is read with ``importlib.metadata.version`` instead of being imported, so that
``natsynth synthesize -o`` still loads no scipy, MuJoCo or matplotlib (tests/test_startup.py).
Measured on the shared 2-core CI machine: importing ``importlib.metadata`` and reading three
versions costs ~55 ms, only when a file is written (the import of mujoco it avoids: ~400 ms). A
library that is not installed (an optional one) is ``null``. ``spec_sha256`` is ``null`` when the
command has no spec (``natsynth validate`` of an MJCF: ``input_sha256`` names that file instead).

The library layers never import this module (validate must not import the app): the app builds
the dict and hands it to the exporter (``export_mjcf(..., provenance=)``) and to validate's CSV
writer (``write_table(..., provenance=)``).
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import sys

from ._version import __version__
from .base import files

#: the libraries named in every provenance, in this order
LIBRARIES = ("numpy", "scipy", "mujoco", "matplotlib")


def library_version(name: str) -> str | None:
    """The version of ``name`` as loaded, else as installed; None when it is not installed."""
    v = getattr(sys.modules.get(name), "__version__", None)
    if isinstance(v, str):
        return v
    return _installed_version(name)


@functools.cache
def _installed_version(name: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


#: largest input hashed: the largest input natsynth reads (an MJCF, validate's cap)
MAX_HASHED_BYTES = 64 * 2**20


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of an input file's bytes, as 64 hex digits, read by the one reader (the input was
    read before; a file swapped for a FIFO or a device since is refused, exit 2, not hashed forever)."""
    from natsynth.errors import CLIError

    try:
        return hashlib.sha256(files.read_regular_file(path, MAX_HASHED_BYTES)).hexdigest()
    except files.FileRefused as e:
        raise CLIError(f"{os.fspath(path)}: {e}") from None


def provenance(spec: str | os.PathLike | None = None, **extra: str | None) -> dict[str, str | None]:
    """The provenance dict of an output made from ``spec`` (see the module docstring); ``extra``
    adds keys (``input_sha256=`` for a command whose input is not a spec)."""
    out: dict[str, str | None] = {"natsynth": __version__, "python": platform.python_version()}
    for name in LIBRARIES:
        out[name] = library_version(name)
    out["spec_sha256"] = file_sha256(spec) if spec is not None else None
    out.update(extra)
    return out
