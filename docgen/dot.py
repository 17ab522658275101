"""Graphviz DOT strings as docgen writes them.

``label`` is spec text, which Graphviz reads as an escString (``\\l``, ``\\n`` are line breaks), so
its backslashes are doubled; ``texlbl`` is LaTeX for dot2tex, which takes the attribute as it
stands, so its backslashes stay single (only quotes are escaped, as DOT requires).
"""
from __future__ import annotations


def quote(text: str) -> str:
    """An ID or a label: ``"^c c_1.\\\\lambda_H"``."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def tex(math: str) -> str:
    """A texlbl of a formula: ``"$\\mathrm{aligned}$"``."""
    return '"$' + math.replace('"', '\\"') + '$"'
