"""The one exception of the exporter."""

from __future__ import annotations


class ExportError(ValueError):
    """The model, design and pose cannot be written as a consistent MJCF file.

    The message is one line naming what cannot be exported and why (names quoted and cut by
    :func:`mjcf_export.text.quote`), fit to print as it is after ``error:``.

    Attributes
    ----------
    reason : str
        What is wrong and what a spec can change: the line the command line prints.
    api : str
        Advice that only a Python caller can follow (a keyword of ``export_mjcf`` such as
        ``check_pose=False``; the CLI has none of them), "" when there is none. ``str(e)`` is the
        reason followed by this advice.
    """

    def __init__(self, reason: str, api: str = "") -> None:
        self.reason, self.api = reason, api
        super().__init__(f"{reason}; {api}" if api else reason)
