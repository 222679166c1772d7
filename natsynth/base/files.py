"""natsynth's one reader of input files (regular files only, a size cap, checked on the open
descriptor) and its one atomic writer.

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

Writing is :func:`atomic_write_bytes` / :func:`atomic_write_text`: a temp file beside the target,
fsynced and renamed over it, so an interrupted or failed write never leaves a half-written file and
never destroys an existing one (``natsynth.output_files`` and validate's CSV writer both use it).
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from pathlib import Path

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


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to a temp file beside ``path`` and rename it over ``path`` (folders made as
    needed). An OSError names ``path``, never the temp file."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as e:
        raise _naming(e, path) from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs are ordinary files
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError):  # ENOSPC from write() names no file: name the target
            raise _naming(e, path) from None
        raise


def _naming(e: OSError, path: Path) -> OSError:
    """The same error, naming the output the user asked for (not our temp file)."""
    if e.filename is not None and Path(e.filename) == path:
        return e
    return type(e)(e.errno, e.strerror or str(e), str(path)) if e.errno else e


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """:func:`atomic_write_bytes` of ``text`` in UTF-8 (newlines as written)."""
    atomic_write_bytes(path, text.encode("utf-8"))
