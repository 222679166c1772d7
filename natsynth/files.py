"""natsynth's one reader of input files: regular files only, a size cap, checked on the open descriptor.

Every input a user names goes through here: specs, MJCF models, hardpoint tables, tune tasks,
golden curves, result files, CSV sidecars, homotopy start sets. A user may point natsynth at
anything: ``/dev/zero`` (endless), a FIFO (a read that never returns), a directory, a symlink loop,
a file swapped for a FIFO after a check, a multi-gigabyte table. The file is opened non-blocking
and ``fstat`` is asked about the *open* descriptor, so what is checked is what is read; the read
stops one byte past the cap, so a file that grows while read is refused too.

This module sits below all three libraries (``synth``, ``validate``, ``mjcf_export``) and the app:
it imports only the standard library (a test checks it), so ``validate`` may use it without
importing ``synth`` and ``synth`` without importing MuJoCo. Errors are :class:`FileRefused` — one
line without the file name (callers add it in their own error type).
"""

from __future__ import annotations

import errno
import os
import stat

#: A spec, hardpoint table, tune task or result file: the biggest example is ~20 kB; 4 MiB holds
#: 100,000 precision points of a small mechanism.
MAX_FILE_BYTES = 4 * 2**20


class FileRefused(ValueError):
    """The file cannot be read as an input (one line, without the file name)."""


def _cap_text(limit: int) -> str:
    return f"{limit // 2**20} MiB" if limit % 2**20 == 0 else f"{limit} bytes"


def _open_checked(path: str | os.PathLike, limit: int) -> int:
    """An open descriptor on a regular file of at most ``limit`` bytes (the caller closes it)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise FileRefused("file not found") from None
    except OSError as e:
        why = "a symlink loop" if e.errno == errno.ELOOP else (e.strerror or str(e))
        raise FileRefused(f"cannot open: {why}") from None
    except (ValueError, TypeError):  # a NUL in the path, or not a path at all
        raise FileRefused(f"cannot open: not a usable file path: {str(path)[:200]!r}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise FileRefused("is a directory, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise FileRefused("not a regular file (a FIFO, device or socket is not read)")
        if st.st_size > limit:
            raise FileRefused(f"{st.st_size} bytes, more than the {_cap_text(limit)} accepted")
    except BaseException:
        os.close(fd)
        raise
    return fd


def check_regular_file(path: str | os.PathLike, limit: int = MAX_FILE_BYTES) -> None:
    """Refuse (:class:`FileRefused`) anything but a readable regular file of at most ``limit`` bytes.

    For the one input a library must open itself (MuJoCo loads an MJCF by path, so that its
    ``<include>`` and mesh files resolve beside it); everything else is read with
    :func:`read_regular_file`.
    """
    os.close(_open_checked(path, limit))


def read_regular_file(path: str | os.PathLike, limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes; anything else is :class:`FileRefused`."""
    fd = _open_checked(path, limit)
    try:
        chunks, total = [], 0
        while True:  # read to the end, but never more than the limit (the file may grow)
            b = os.read(fd, min(1 << 20, limit + 1 - total))
            if not b:
                break
            chunks.append(b)
            total += len(b)
            if total > limit:
                raise FileRefused(f"grew past the {_cap_text(limit)} accepted while read")
        return b"".join(chunks)
    except OSError as e:
        raise FileRefused(f"cannot read: {e.strerror or e}") from None
    finally:
        os.close(fd)


def read_text(path: str | os.PathLike, limit: int = MAX_FILE_BYTES, *, bom: bool = False) -> str:
    """:func:`read_regular_file` decoded as UTF-8 (``bom``: a leading byte-order mark, as a
    spreadsheet writes it, is dropped rather than glued to the first name)."""
    raw = read_regular_file(path, limit)
    try:
        return raw.decode("utf-8-sig" if bom else "utf-8")
    except UnicodeDecodeError as e:
        raise FileRefused(f"not UTF-8 text (byte {e.start})") from None
