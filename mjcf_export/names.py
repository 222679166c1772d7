"""MJCF names: escaping of spec names and a registry that keeps names unique per object type.

MuJoCo 4.0.1 accepts any character in a name except that ``<tuple>`` splits object names on
whitespace (measured: a site named ``"p q"`` cannot be referenced from a tuple). We therefore
percent-encode whitespace, ``%`` and control characters only (NUL, BEL, ... cannot appear in
XML at all), so the canonical site of point ``P`` is named exactly
``P`` for every ordinary spec name. Derived names join encoded parts with ``:``; inside a part a
``:`` is encoded too, so a derived name splits back into its parts unambiguously.
"""

from __future__ import annotations

import re
from collections import defaultdict

from .text import CONTROL, percent, quote

_ESCAPED = re.compile(f"[%\\s{CONTROL}]")


def escape(name: str) -> str:
    """A spec name as an MJCF name: whitespace, ``%`` and the characters XML cannot carry or that are
    invisible (controls, lone surrogates, U+FFFE/U+FFFF; see :mod:`mjcf_export.text`) percent-encoded
    per UTF-8 byte, everything else verbatim. Injective: ``%`` itself is encoded."""
    return _ESCAPED.sub(lambda m: percent(m.group()), name) or "%00"  # an empty name means "unnamed"


def site_name(point: str) -> str:
    """The MJCF name of the canonical site of spec point ``point`` (what ``validate`` looks up)."""
    return escape(point)


def escape_part(name: str) -> str:
    """A component of a derived name: as :func:`escape`, and ``:`` encoded as ``%3A``."""
    return escape(name).replace(":", "%3A")


def derived(*parts: str) -> str:
    """``derived("P", "B")`` → ``"P:B"`` with each part escaped by :func:`escape_part`."""
    return ":".join(escape_part(p) for p in parts)


class Registry:
    """Names handed out per MJCF object type (MJCF names are unique per type, not globally)."""

    def __init__(self) -> None:
        self._used: dict[str, set[str]] = {}
        # next suffix to try per (type, name): a thousand clashes of one name cost a thousand
        # look-ups, not half a million
        self._next: dict[tuple[str, str], int] = defaultdict(lambda: 2)

    def claim(self, objtype: str, name: str, *, exact: bool = False) -> str:
        """Reserve ``name`` for ``objtype``; a clash gets ``#2``, ``#3``, ... appended.

        ``exact`` names (the canonical point sites, ``drive``) must not change: a clash is an
        error, because other tools look these names up verbatim.
        """
        used = self._used.setdefault(objtype, set())
        if name not in used:
            used.add(name)
            return name
        if exact:
            raise ValueError(f"MJCF {objtype} name {quote(name)} is needed twice")
        k = self._next[(objtype, name)]
        while f"{name}#{k}" in used:
            k += 1
        self._next[(objtype, name)] = k + 1
        used.add(f"{name}#{k}")
        return f"{name}#{k}"
