"""Errors that the CLI turns into one readable line and exit status 2."""

from __future__ import annotations


class SpecError(ValueError):
    """A spec (or model built in code) is malformed: names the file, the field and the problem."""

    def __init__(self, field: str, problem: str, file: str | None = None) -> None:
        self.field = field
        self.problem = problem
        self.file = file
        super().__init__(str(self))

    def __str__(self) -> str:
        where = f"{self.file}: " if self.file else ""
        return f"{where}{self.field}: {self.problem}"

    def in_file(self, file: str) -> SpecError:
        return SpecError(self.field, self.problem, file)
