"""Signals for every command and library: SIGINT/SIGTERM raised as :class:`Interrupted` (so every
``finally`` runs and no half-written output is left), held across a commit, and stdout flushed
where a closed pipe should show. Standard library only: it runs before numpy is loaded, and the
libraries (``synth.homotopy``'s killable calls) use it without importing the app."""

from __future__ import annotations

import contextlib
import signal
import sys
from collections.abc import Iterator
from typing import Any

EPIPE_EXIT = 128 + getattr(signal, "SIGPIPE", 13)
_HANDLED = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM, raised where the program is (a KeyboardInterrupt, so cleanups run)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_interrupted(signum: int, frame: Any) -> None:
    raise Interrupted(signum)


def install_signal_handlers() -> dict[int, Any]:
    """SIGINT and SIGTERM raise :class:`Interrupted`; returns the previous handlers (for restoring).
    A no-op outside the main thread (Python allows handlers only there)."""
    old: dict[int, Any] = {}
    with contextlib.suppress(ValueError):  # not the main thread
        for s in _HANDLED:
            old[s] = signal.signal(s, _raise_interrupted)
    return old


def restore_signal_handlers(old: dict[int, Any]) -> None:
    with contextlib.suppress(ValueError, TypeError):
        for s, h in old.items():
            signal.signal(s, h)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT/SIGTERM until the block ends (a commit or a cleanup is not cut in half; the
    signal is delivered, and raises, right after)."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _HANDLED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def flush_stdout() -> None:
    """Flush now, so a closed pipe shows up here (as BrokenPipeError) and not at interpreter exit."""
    if sys.stdout is not None:
        sys.stdout.flush()
