"""Text from files made safe to print: no terminal escape sequence or control character reaches the terminal."""

from __future__ import annotations

import unicodedata

#: Longest text printed for one value read from a file (a name of megabytes is cut, saying so).
MAX_PRINTED = 200

# Control (Cc), format (Cf: bidirectional overrides, zero-width characters), line and paragraph
# separators (Zl, Zp), surrogates (Cs: undecodable file names) and unassigned (Cn) characters.
_UNSAFE = {"Cc", "Cf", "Zl", "Zp", "Cs", "Cn"}


def printable(value, limit: int = MAX_PRINTED) -> str:
    """``str(value)`` with every unsafe character escaped (``\\x1b``, ``\\u202e``) and cut to ``limit`` characters.

    The result is one line of text that shows what the file holds without the
    terminal acting on it (an ESC sequence could retitle the window, hide text
    or rewrite earlier lines; a right-to-left override could reorder what is
    shown).
    """
    text = value if isinstance(value, str) else str(value)
    if len(text) > limit:
        text = text[:limit] + f"... ({len(text) - limit:,} more characters)"
    if text.isprintable() and text.isascii():
        return text
    return "".join(_escaped(c) if unicodedata.category(c) in _UNSAFE else c for c in text)


_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escaped(c: str) -> str:
    if c in _NAMED:
        return _NAMED[c]
    code = ord(c)
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"


def one_line(message, limit: int = 2000) -> str:
    """An error message as one safe line: newlines and control characters escaped, long ones cut."""
    return printable(message, limit)
