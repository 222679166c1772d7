"""The one error path of the CLI: every failure becomes one line on stderr and an exit status.

==========================  =====  ==================================================================
failure                     exit   line
==========================  =====  ==================================================================
bad input / unusable output  2     ``natsynth: error: <file>: <field or cause>: <what is wrong>``
a verdict (checks failed)    1     (the command's own report; CLIError(..., code=1) for one line)
SIGINT (Ctrl-C)            130     ``natsynth: error: interrupted by SIGINT: ...``
SIGTERM                    143     ``natsynth: error: interrupted by SIGTERM: ...``
stdout closed (``| head``) 141     nothing (128 + SIGPIPE, what a shell reports for ``yes | head``)
anything else (a bug)        3     ``natsynth: internal error: <Type>: <message> (run with --debug ...)``
==========================  =====  ==================================================================

SIGTERM is turned into an exception (like Ctrl-C) so every ``finally`` and ``with`` runs: staging
folders are removed and no half-written output is left. This module imports nothing heavy: it runs
before numpy is loaded (a Ctrl-C during the imports must not print a traceback either).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import sys
import traceback
from typing import Any

from .base.signals import (  # noqa: F401 — the error path's signal half, re-exported for callers
    EPIPE_EXIT,
    Interrupted,
    flush_stdout,
    install_signal_handlers,
    restore_signal_handlers,
    signals_deferred,
)

_MAX_LINE = 1000  # a 100,000-character name must not become a 100,000-character error line


def _stdout_is_broken() -> bool:
    try:
        flush_stdout()
    except (BrokenPipeError, ValueError):  # ValueError: stdout already closed
        return True
    except OSError:
        return False
    return False


def _silence_stdout() -> None:
    """The documented recipe (Python docs, "Note on SIGPIPE"): point fd 1 at /dev/null so the flush
    at interpreter exit does not raise BrokenPipeError again."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


def one_line(text: str) -> str:
    """Newlines folded, control characters shown escaped, length capped: a message is one line."""
    text = re.sub(r"\s*\n\s*", " / ", str(text).strip())
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return text if len(text) <= _MAX_LINE else text[: _MAX_LINE - 1] + "…"


def primary_input(args: Any) -> str | None:
    """The command's main input file (for errors that do not name one: a decode error, an export
    failure)."""
    for k in ("spec", "source", "model"):
        v = getattr(args, k, None)
        if isinstance(v, str):
            return v
    return None


def describe(e: BaseException, primary: str | None = None) -> tuple[str, int]:
    """The line and the exit status for ``e``."""
    import json

    from natsynth.synth.core.errors import SpecError

    from .errors import CLIError

    where = f"{primary}: " if primary else ""
    if isinstance(e, KeyboardInterrupt):
        signum = getattr(e, "signum", signal.SIGINT)
        name = signal.Signals(signum).name
        return (f"natsynth: error: interrupted by {name}: every output is as it was or complete",
                128 + int(signum))
    if isinstance(e, SpecError):
        # a spec problem found after loading (inside a strategy, say) knows its field, not its file
        return f"natsynth: error: {e if e.file or not primary else e.in_file(primary)}", 2
    if isinstance(e, CLIError):
        return f"natsynth: error: {e}", e.code
    export = sys.modules.get("natsynth.mjcf_export.export")  # loaded only if an export ran
    if export is not None and isinstance(e, export.ExportError):
        # the reason only: its Python-only advice (check_pose=False, strict=False) is no CLI option
        return f"natsynth: error: {where}export: {getattr(e, 'reason', e)}", 2
    if isinstance(e, UnicodeError):
        return f"natsynth: error: {where}not UTF-8 text: {e}", 2
    if isinstance(e, json.JSONDecodeError):
        return f"natsynth: error: {where}invalid JSON: {e}", 2
    if isinstance(e, OSError):
        if e.filename is not None:
            path = f"{e.filename}" + (f" -> {e.filename2}" if e.filename2 is not None else "")
            return f"natsynth: error: {path}: {e.strerror or e}", 2
        return f"natsynth: error: {where}{type(e).__name__}: {e.strerror or e}", 2
    return (f"natsynth: internal error: {type(e).__name__}: {e} (run with --debug for the traceback)", 3)


def report(e: BaseException, *, debug: bool = False, primary: str | None = None) -> int:
    """Print ``e`` as one line on stderr (the traceback first with ``debug``); return the exit status."""
    if isinstance(e, BrokenPipeError) and e.filename is None:  # our files' errors carry their name
        _silence_stdout()  # the reader went away (``| head``): nothing to say, nobody to say it to
        return EPIPE_EXIT
    try:
        line, code = describe(e, primary)
    except BaseException as inner:  # noqa: BLE001 — e.g. a second Ctrl-C while describing the first
        line, code = f"natsynth: error: {type(e).__name__}", 130 if isinstance(inner, KeyboardInterrupt) else 3
    with contextlib.suppress(Exception):
        if debug:
            traceback.print_exception(type(e), e, e.__traceback__, file=sys.stderr)
        print(one_line(line), file=sys.stderr)
        sys.stderr.flush()
    with contextlib.suppress(Exception):
        if _stdout_is_broken():  # the reader left too: the flush at exit must not raise again
            _silence_stdout()
    return code
