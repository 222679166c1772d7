"""Progress of a long stage on stderr: silent for the first ~2 s, then a line every few seconds.

``with Stage("synthesis of 10000 precision points") as st: ...`` — a stage that ends within
``AFTER_S`` prints nothing (stderr of a quick command stays empty; stdout is never used). One that
lasts prints ``natsynth: <stage>: 7 s`` (with ``st.advance(n)`` calls and a ``total``: how far,
the rate and the time left) every ``EVERY_S``, and a last ``done in`` line. A timer thread prints,
so a single long call (the solver on 10,000 precision points, which reports nothing while it
runs) is covered too.

Where: on a terminal's stderr by default. A stderr that is a file or a pipe gets the lines only
with ``NATSYNTH_PROGRESS=1`` (a log, CI): a script that reads stderr relies on the error path's
promise of one ``natsynth: error:`` line, and a failure after a long stage must keep it.
``NATSYNTH_PROGRESS=0`` turns the lines off everywhere.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from typing import TextIO

AFTER_S = 2.0
EVERY_S = 5.0


def enabled(stream: TextIO | None = None) -> bool:
    """Progress lines for ``stream`` (stderr): see the module docstring."""
    choice = os.environ.get("NATSYNTH_PROGRESS", "")
    if choice in ("0", "1"):
        return choice == "1"
    try:
        return bool((stream or sys.stderr).isatty())
    except (AttributeError, ValueError):  # no stderr, or a closed one
        return False


class Stage:
    """One stage's progress lines (see the module docstring)."""

    def __init__(self, what: str, total: int | None = None, unit: str = "", stream: TextIO | None = None,
                 every: float | None = None) -> None:
        self.what, self.total, self.unit = what, total, unit
        self.every = EVERY_S if every is None else every   # seconds between lines
        self.stream = stream
        self.done = 0
        self.printed = 0
        self.t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def advance(self, n: int = 1) -> None:
        self.done += n

    def line(self) -> str:
        elapsed = time.monotonic() - self.t0
        text = f"natsynth: {self.what}: {elapsed:.0f} s"
        if self.total:
            text += f", {self.done}/{self.total}{' ' + self.unit if self.unit else ''}"
            if self.done:
                rate = self.done / max(elapsed, 1e-9)
                text += f" ({rate:.3g}/s, ~{max(self.total - self.done, 0) / rate:.0f} s left)"
        return text

    def _print(self, text: str) -> None:
        stream = self.stream or sys.stderr
        with contextlib.suppress(Exception):  # a closed stderr must not end the work
            stream.write(text + "\n")
            stream.flush()
            self.printed += 1

    def _loop(self) -> None:
        if self._stop.wait(AFTER_S):
            return
        while True:
            self._print(self.line())
            if self._stop.wait(self.every):
                return

    def __enter__(self) -> Stage:
        self.t0 = time.monotonic()
        if enabled(self.stream):
            self._thread = threading.Thread(target=self._loop, name=f"progress: {self.what}", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, exc_type, _exc, _tb) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self.printed and exc_type is None:
            self._print(f"natsynth: {self.what}: done in {time.monotonic() - self.t0:.1f} s")
