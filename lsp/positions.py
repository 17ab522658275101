"""Columns between the compiler and the editor.

The compiler counts 1-based columns in characters (Unicode code points, as Lark does); LSP counts
0-based columns in the code units of the encoding the client and the server agreed on, UTF-16
unless told otherwise. A Greek letter is one unit either way in UTF-16, but ``𝔸`` (beyond the
Basic Multilingual Plane) is two UTF-16 units and one character, and a ``θ`` is two UTF-8 bytes:
every column crosses here, in both directions.
"""
from __future__ import annotations

UTF8, UTF16, UTF32 = "utf-8", "utf-16", "utf-32"


def _units(char: str, encoding: str) -> int:
    code = ord(char)
    if encoding == UTF8:
        return 1 if code < 0x80 else 2 if code < 0x800 else 3 if code < 0x10000 else 4
    if encoding == UTF16:
        return 2 if code > 0xFFFF else 1
    return 1


def to_client(line: str, column: int, encoding: str = UTF16) -> int:
    """The LSP character offset of the compiler's 1-based ``column`` on ``line`` (a column past
    the end, as at the end of the file, counts one unit per missing character)."""
    chars = max(column - 1, 0)
    prefix = line[:chars]
    beyond = chars - len(prefix)
    if encoding == UTF32:
        return len(prefix) + beyond
    return sum(_units(c, encoding) for c in prefix) + beyond


def from_client(line: str, character: int, encoding: str = UTF16) -> int:
    """The compiler's 1-based column of the LSP ``character`` on ``line``: the character the
    offset falls in (an offset inside a surrogate pair is the pair's character)."""
    units = 0
    for index, c in enumerate(line):
        step = _units(c, encoding)
        if units + step > character:
            return index + 1
        units += step
    return len(line) + 1 + max(character - units, 0)


def encoding_name(kind: object) -> str:
    """The negotiated ``PositionEncodingKind`` (an enum or its string) as one of UTF8/16/32."""
    value = str(getattr(kind, "value", kind) or UTF16).lower()
    return value if value in (UTF8, UTF16, UTF32) else UTF16
