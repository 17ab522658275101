"""The words the Lark grammar reserves, as the parser Lark builds reads them: what the editor
grammar and the Pygments lexer must know as keywords (tests/test_editor_grammar.py,
tests/test_highlight.py)."""
from __future__ import annotations

import importlib.resources

import lark
from lark.lexer import PatternStr


def lark_keywords() -> set[str]:
    """The words the Lark grammar reserves: its string terminals and the alternatives of DIRECTION
    and UNIT (`"input" | "output"`), read from the parser Lark builds."""
    text = (importlib.resources.files("easpec.grammar") / "espec.lark").read_text(encoding="utf-8")
    found: set[str] = set()
    for terminal in lark.Lark(text, parser="lalr").terminals:
        value = terminal.pattern.value
        if isinstance(terminal.pattern, PatternStr):
            found.update([value] if value.isalpha() else [])
        elif value.startswith("(?:") and value[3:-1].replace("|", "").isalpha():
            found.update(value[3:-1].split("|"))
    return found
