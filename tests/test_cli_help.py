"""Every argument of every command says what it is (issue 27 item 5), and the top-level help is a
user's, not the developer docstring."""

from __future__ import annotations

import argparse

from natsynth.cli import _extra
from natsynth.cli_synthesize import DESCRIPTION, build_parser


def _full_parser() -> argparse.ArgumentParser:
    return build_parser(lambda sub: _extra(sub))


def test_every_argument_has_help():
    p = _full_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    assert len(sub.choices) >= 13
    missing = [f"{name} {a.option_strings or a.dest}" for name, sp in sub.choices.items()
               for a in sp._actions if not isinstance(a, argparse._HelpAction) and not a.help]
    assert missing == []
    assert all(sub._choices_actions), "every command has a one-line help"
    assert all(c.help for c in sub._choices_actions)


def test_top_level_help_is_for_users():
    text = _full_parser().format_help()
    assert DESCRIPTION.split(":")[0] in text and "``" not in text and "natsynth.cli_synthesize" not in text
