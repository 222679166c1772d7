"""Errors that the CLI turns into one readable line and exit status 2."""

from __future__ import annotations

import unicodedata

#: Longest field or problem text in an error line; longer text (a 100,000-character name, a long
#: ``from`` chain) is cut in the middle so the line stays readable.
MAX_TEXT = 600


def one_line(text: str, limit: int = MAX_TEXT) -> str:
    """``text`` made safe for a one-line message: control characters (newline, NUL, BEL, ...)
    written as escapes, and at most ``limit`` characters."""
    out = "".join(c if unicodedata.category(c) not in ("Cc", "Cs", "Zl", "Zp") else
                  repr(c)[1:-1] if c.isascii() else f"\\u{ord(c):04x}" for c in text)
    if len(out) > limit:
        half = (limit - 1) // 2
        out = f"{out[:half]}…{out[-half:]}"
    return out


class SpecError(ValueError):
    """A spec (or model built in code) is malformed: names the file, the field and the problem.

    ``field`` and ``problem`` keep the raw text; ``str()`` is always one line.
    """

    def __init__(self, field: str, problem: str, file: str | None = None) -> None:
        self.field = field
        self.problem = problem
        self.file = file
        super().__init__(str(self))

    def __str__(self) -> str:
        where = f"{one_line(self.file)}: " if self.file else ""
        return f"{where}{one_line(self.field, 200)}: {one_line(self.problem)}"

    def in_file(self, file: str) -> SpecError:
        return SpecError(self.field, self.problem, file)
