"""The one exception of the exporter."""


class ExportError(ValueError):
    """The model, design and pose cannot be written as a consistent MJCF file.

    The message is one line naming what cannot be exported and why (names quoted and cut by
    :func:`mjcf_export.text.quote`), fit to print as it is after ``error:``.
    """
