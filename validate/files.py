"""Input files of validate: regular files of a bounded size only, checked before any byte is read
(a FIFO would block the reader forever, ``/dev/zero`` would be read until memory runs out)."""

from __future__ import annotations

import os
import stat


def check_regular_file(path: str | os.PathLike, max_bytes: int, what: str, error: type[Exception],
                       accepted_for: str = "") -> None:
    """Raise ``error`` (one line, prefixed ``what: `` when given) unless ``path`` is an existing
    regular file of at most ``max_bytes``; ``accepted_for`` names the kind of file in the size
    message."""
    pre = f"{what}: " if what else ""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{pre}file not found") from None
    except OSError as e:
        raise error(f"{pre}cannot open: {e.strerror or e}") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{pre}is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{pre}not a regular file (a FIFO, device or socket is not read)")
    if st.st_size > max_bytes:
        raise error(f"{pre}{st.st_size} bytes, more than the {max_bytes // 2**20} MiB accepted"
                    + (f" for {accepted_for}" if accepted_for else ""))
