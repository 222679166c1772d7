"""``natsynth <command> --json``: the command's summary as one JSON object on stdout, for scripts.

The command runs as always (same checks, same files, same exit status); its text report is kept in
the object's ``report`` field instead of being printed, and every JSON file of its output (the
``--out`` set, or the ``-o`` file) is included parsed, so a script needs no second read: ``run``'s
validation.json and result.json, ``analyze``'s agreement.json, ``tune``'s tune.json, ``homotopy``'s
homotopy.json, ... An error is still one line on stderr (exit 2 or 3) and also the object's
``error``. Why a wrapper and not a JSON writer per command: one definition of what a summary holds,
and a new command has ``--json`` without writing anything.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from natsynth.output_files import finite_json

from .base.files import read_regular_file

#: a JSON file of an output larger than this is named, not included (a 10,000-point result)
MAX_INCLUDED_BYTES = 8 * 2**20


def _option(argv: list[str], *names: str) -> str | None:
    for i, a in enumerate(argv):
        for n in names:
            if a == n and i + 1 < len(argv):
                return argv[i + 1]
            if a.startswith(n + "="):
                return a.split("=", 1)[1]
    return None


def _json_files(where: Path) -> dict[str, Any]:
    if where.is_file():
        files = [where] if where.suffix == ".json" else []
    else:
        files = sorted(where.rglob("*.json")) if where.is_dir() else []
    out: dict[str, Any] = {}
    for f in files:
        name = f.name if where.is_file() else f.relative_to(where).as_posix()
        if name.endswith(".csv.json") or name == "manifest.json":
            continue          # a CSV's provenance sidecar and the set's manifest: bookkeeping
        try:
            out[name] = json.loads(read_regular_file(f, MAX_INCLUDED_BYTES))
        except (OSError, ValueError) as e:
            out[name] = {"not_included": str(e)}
    return out


def summary(argv: list[str], code: int, report: str, errors: str) -> dict[str, Any]:
    """The object ``--json`` prints: the command, its exit status, ``ok`` (exit 0), the report
    text, the error line (if any) and the parsed JSON files of its output."""
    words = [a for a in argv if not a.startswith("-")]
    out = _option(argv, "--out", "-o", "--output")
    doc: dict[str, Any] = {"command": words[0] if words else None, "exit": code, "ok": code == 0,
                           "report": report, "error": errors.strip() or None, "output": out}
    if out is not None and code in (0, 1):
        doc["files"] = _json_files(Path(out))
    return finite_json(doc)


def dumps(doc: dict[str, Any]) -> str:
    return json.dumps(doc, indent=1, ensure_ascii=False, allow_nan=False)
