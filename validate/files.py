"""Input files of validate, through natsynth's one reader (:mod:`natsynth.base.files`, standard library
only, so validate still imports nothing of synth, mjcf_export or the app): regular files of a bounded
size, checked on the open descriptor before any byte is read (a FIFO would block the reader
forever, ``/dev/zero`` would be read until memory runs out)."""

from __future__ import annotations

import os

import natsynth.base.files as files


def _refuse(e: files.FileRefused, what: str, error: type[Exception], accepted_for: str) -> Exception:
    text = str(e) + (f" for {accepted_for}" if accepted_for and "accepted" in str(e) else "")
    return error(f"{what}: {text}" if what else text)


def check_regular_file(path: str | os.PathLike, max_bytes: int, what: str, error: type[Exception],
                       accepted_for: str = "") -> None:
    """Raise ``error`` (one line, prefixed ``what: `` when given) unless ``path`` is a readable
    regular file of at most ``max_bytes``; ``accepted_for`` names the kind of file in the size
    message. For MuJoCo, which opens the model itself; text is read with :func:`read_text`."""
    try:
        files.check_regular_file(path, max_bytes)
    except files.FileRefused as e:
        raise _refuse(e, what, error, accepted_for) from None


def read_text(path: str | os.PathLike, max_bytes: int, what: str, error: type[Exception],
              accepted_for: str = "") -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes`` (a byte-order mark dropped), or
    ``error`` as in :func:`check_regular_file`."""
    try:
        return files.read_text(path, max_bytes, bom=True)
    except files.FileRefused as e:
        raise _refuse(e, what, error, accepted_for) from None
