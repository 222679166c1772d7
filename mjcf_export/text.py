"""User text on its way into an MJCF file: comments, ``<custom>`` text fields and error messages.

Every name and label in a spec is user text. XML 1.0 cannot carry some characters at all (NUL and
the other C0 controls but tab/newline/CR, lone surrogates, U+FFFE/U+FFFF), and a comment ends at
the first ``--``: written verbatim, a mechanism name ``x --> <worldbody><body .../>`` would close
the header comment and be parsed as MJCF. Attribute values are escaped by the XML serializer
(``xml.etree``); what it cannot fix (illegal characters, comment syntax) is handled here.
"""

from __future__ import annotations

import re

# characters XML 1.0 cannot hold (Char production) plus every other control character (C0 tab,
# newline and CR are legal XML but would break one-line metadata and comments; DEL and C1 are
# legal but invisible)
CONTROL = "\x00-\x1f\x7f-\x9f\ud800-\udfff\ufffe\uffff"
ILLEGAL = re.compile(f"[{CONTROL}]")
NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")  # outside XML 1.0 Char
_TEXT_ESCAPED = re.compile(f"[%{CONTROL}]")
_DASHES = re.compile(r"-(?=-)")


def percent(ch: str) -> str:
    """``ch`` as ``%XX`` per UTF-8 byte (a lone surrogate as its surrogatepass bytes)."""
    return "".join(f"%{b:02X}" for b in ch.encode("utf-8", "surrogatepass"))


def escape_text(text: str) -> str:
    """A ``<custom>`` text field: ``%`` and control / non-XML characters percent-encoded.

    Ordinary text (spaces included) stays verbatim, so the examples' metadata is unchanged; the
    mapping is reversible (``urllib.parse.unquote(s, errors="surrogatepass")``).
    """
    return _TEXT_ESCAPED.sub(lambda m: percent(m.group()), text)


def _visible(m: re.Match) -> str:
    o = ord(m.group())
    return f"\\x{o:02x}" if o < 0x100 else f"\\u{o:04x}"


def comment(text: str) -> str:
    """Text that is safe inside ``<!-- -->``: controls shown as ``\\xNN`` / ``\\uXXXX`` (visible, one
    line), no ``--`` (a space goes between two dashes) and no trailing ``-`` (it would make ``--->``)."""
    text = _DASHES.sub("- ", ILLEGAL.sub(_visible, text))
    return text + " " if text.endswith("-") else text


def one_line(text: str, limit: int = 200) -> str:
    """Another component's message made fit for an ExportError line: whitespace runs become one space,
    controls are shown as ``\\xNN``, and it is cut to ``limit`` characters."""
    text = ILLEGAL.sub(_visible, " ".join(str(text).split()))
    return text if len(text) <= limit else text[:limit] + "…"


def quote(name: object, limit: int = 80) -> str:
    """``repr`` of a name for a one-line error message, cut to about ``limit`` characters: a
    100,000-character name must not become a 100,000-character message."""
    s = str(name)
    if len(s) <= limit:
        return repr(s)
    return f"{s[:limit]!r}… ({len(s)} characters)"
