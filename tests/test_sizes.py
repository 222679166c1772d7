"""Small pieces: a module a reader takes in at once, a function that fits a screen.

Limits of issue 24 (no module over 450 lines, no function over 100, in the four packages); the
style aims lower (~400 / ~80). Counted on the source: a module's lines, a function's lines from
its ``def`` to its last line (nested functions count inside their parent too)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("synth", "mjcf_export", "validate", "natsynth")
MAX_MODULE, MAX_FUNCTION = 450, 100


def _files():
    for folder in PACKAGES:
        for p in sorted((ROOT / folder).rglob("*.py")):
            if "examples" not in p.relative_to(ROOT).parts:
                yield p


def test_no_module_over_450_lines():
    long = {str(p.relative_to(ROOT)): n for p in _files() if (n := p.read_text().count("\n")) > MAX_MODULE}
    assert not long, f"modules over {MAX_MODULE} lines: {long}"


def test_no_function_over_100_lines():
    long = {}
    for p in _files():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION:
                    long[f"{p.relative_to(ROOT)}:{node.name}"] = n
    assert not long, f"functions over {MAX_FUNCTION} lines: {long}"
