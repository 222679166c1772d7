"""The app's one failure type: a user-facing line and the exit status it ends with.

The libraries raise their own errors (``SpecError``, ``ExportError``, validate's); the commands
turn those and this into one line each (:mod:`natsynth.errorpath`)."""

from __future__ import annotations


class CLIError(Exception):
    """A user-facing failure: one line, exit status ``code``."""

    def __init__(self, message: str, code: int = 2) -> None:
        super().__init__(message)
        self.code = code
