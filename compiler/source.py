"""Source files and spans: every AST node and diagnostic points back into the user's text."""
from __future__ import annotations

import functools
from dataclasses import dataclass, field


@dataclass(frozen=True)
class SourceFile:
    """A spec file as the compiler saw it. ``name`` is how it is shown (relative, never absolute)."""

    name: str
    text: str

    @functools.cached_property
    def _lines(self) -> list[str]:
        # Only "\n" ends a line, as for the parser: str.splitlines() would also split at \f, \v,
        # \x1c-\x1e, \x85, \u2028, \u2029 and show the wrong source line under a diagnostic.
        return [ln.removesuffix("\r") for ln in self.text.split("\n")]

    def line(self, number: int) -> str:
        lines = self._lines
        return lines[number - 1] if 1 <= number <= len(lines) else ""


@dataclass(frozen=True)
class Span:
    """1-based line/column of the first character and of the character after the last.

    ``via`` is the instantiation site of text written once and used again: the ``like`` declaration
    through which an element reuses its base's members (whose spans stay those of the base, where
    the text is). It is not part of a span's identity: two spans of the same text are equal.
    """

    file: str
    line: int
    column: int
    end_line: int
    end_column: int
    via: Span | None = field(default=None, compare=False, repr=False)

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"

    def location(self) -> str:
        """``file:line``, followed by the instantiation site when there is one."""
        here = f"{self.file}:{self.line}"
        return here if self.via is None else f"{here} (via {self.via.file}:{self.via.line})"


NO_SPAN = Span("<builtin>", 0, 0, 0, 0)


def printable(text: str) -> str:
    """Spec text (a file name, a symbol) for a one-line comment of a generated file: printable
    ASCII as it is, anything else escaped, so that no line break or control character can end the
    comment and let the rest be read as code (Python's, TeX's)."""
    return "".join(c if " " <= c <= "~" else ascii(c)[1:-1] for c in text)
