"""Shared by the hostile-input corpus (tests/test_hostile_inputs.py, tests/test_hostile_schemas.py):
the bundled suspension files and the one-line error check."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples" / "suspensions"
DW = EX / "double_wishbone.toml"
ML = EX / "multilink.toml"
TASK = EX / "double_wishbone_bump_steer.toml"


def one_line(rc: int, err: str, *says: str) -> None:
    """Exit 2 and one ``natsynth: error:`` line holding every text of ``says``; no traceback."""
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("natsynth: error: "), err
    assert "Traceback" not in err and "internal error" not in err
    for s in says:
        assert s in lines[0], (s, lines[0])
