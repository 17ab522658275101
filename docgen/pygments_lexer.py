"""A Pygments lexer for `.spec` files, so that docs, READMEs and ``pygmentize -l easpec`` highlight
the paper's notation (``^{c,e}f_{1,1}``, ``^e_x c_{1,1}^i``, ``T[0 <- C]``).

Registered through the ``pygments.lexers`` entry point (pyproject.toml, the ``highlight`` extra).
Nothing else in easpec imports this module: it is the only one that needs Pygments.

The regular expressions follow grammar/espec.lark (its SYMBOL, FRAME, NUMBER, STRING and COMMENT
terminals and its keywords; tests/test_highlight.py keeps the keywords in step). A symbol is one
token whose kind its shape tells: a transition function, a buffer, a memory, an element, or any
other named value; its trailing instant (``^i``, ``^{i+1}``) is a token of its own, and ``^{-1}``
is the inverse operator, as the compiler reads a right superscript ``-1``.
"""
from __future__ import annotations

import re

# Pygments ships no type information (types-Pygments is not a dependency)
from pygments.lexer import RegexLexer, bygroups, default  # type: ignore[import-untyped]
from pygments.token import (  # type: ignore[import-untyped]
    Comment,
    Keyword,
    Name,
    Number,
    Operator,
    Punctuation,
    String,
    Whitespace,
)

__all__ = ["EaspecLexer"]

# ---- the pieces of a SYMBOL (grammar/espec.lark), without capturing groups ---------------------
_BRACED = r"\{[^{}\n]*\}"
_LEFT = rf"(?:(?:\^(?:{_BRACED}|[A-Za-z0-9])(?:_(?:{_BRACED}|[A-Za-z0-9]+))?|_(?:{_BRACED}|[A-Za-z0-9]+))[ \t]*)"
_MAIN = r"(?:\\[A-Za-z]+|[A-Za-z\u0370-\u03ff][A-Za-z0-9\u0370-\u03ff]*)"
_SUB = rf"(?:_(?:{_BRACED}|[A-Za-z0-9'_]+))"
#: the right superscript, an instant: never ``-1``, which is the inverse operator
_INSTANT = rf"(?:\^(?!\{{[ \t]*-|-)(?:{_BRACED}|[A-Za-z0-9]))"
#: a whole symbol, as the compiler's SYMBOL but for the inverse
SYMBOL = rf"{_LEFT}?{_MAIN}{_SUB}?"
#: a transition function ^{c,e}f_{1,2}: the element kind and the buffers it produces for
FUNCTION = rf"\^\{{[ \t]*[A-Za-z][ \t]*,[ \t]*[A-Za-z][ \t]*\}}[ \t]*f_(?:{_BRACED}|[A-Za-z0-9]+)"
#: a buffer ^{peer}_{x|y} L_{indices}
BUFFER = rf"\^(?:[A-Za-z]|{_BRACED})_(?:[xy]|\{{[xy]\}})[ \t]*[cerER]_(?:{_BRACED}|[0-9]+)"
#: a memory: ^c c_1, ^e e_{1,1}, ^r r_{1,1}
MEMORY = rf"\^(?:c[ \t]*c|e[ \t]*e|r[ \t]*r)_(?:{_BRACED}|[0-9]+)"
#: an agent or element: a_1, E_1, R_{1,2}, e_{1,1}, r_{1,2}, c_1 (numeric indices only)
ELEMENT = r"\b[aceErR]_(?:\{[ \t]*[0-9]+(?:[ \t]*,[ \t]*[0-9]+)*[ \t]*\}|[0-9]+)(?![\w'{^])"
#: a frame, or a frame variable ?e (FRAME)
FRAME = r"(?:a_(?:\{[0-9]+\}|[0-9]+)\.)?[A-Za-z0-9]+(?:_(?:\{[^{}\n]*\}|[A-Za-z0-9']+))?"
NUMBER = r"[0-9]+(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?"

# ---- the grammar's keywords, by what they do ---------------------------------------------------
DECLARATIONS = ("use", "library", "type", "constant", "operation", "agent", "function", "memory", "behaviour",
                "invariant", "task", "virtual", "effector", "receptor", "control", "subsystem")
MODIFIERS = ("as", "input", "output", "phase", "device", "init", "like", "unchecked", "within", "history")
TASK_WORDS = ("initial", "final", "on", "when", "return")  # (and the result of an operation written in the spec)
OPERATOR_WORDS = ("and", "or", "not", "is", "if", "then", "else")
CONSTANTS = ("none", "true", "false")
#: T, P, V before a [: the frame types; elsewhere a T is a symbol's letter (^0_C T)
FRAME_TYPES = ("T", "P", "V")
TYPE_WORDS = ("optional", "trajectory", "record", "opaque")
#: the types every spec knows (docs/language.md, "Types"): symbols to the parser, types to a
#: reader where a type stands (after `:`, `->` or `[`); `real` is also a keyword (`real effector`)
BUILTIN_TYPES = ("real", "int", "bool", "string", "vector", "matrix", "image", "binary")
UNITS = ("ms", "us", "Hz", "s")
#: the time expressions of functions and conditions (docs/language.md, "Time"), called like operations
TIME_FUNCTIONS = ("new", "age", "origin", "at")


def _word(names: tuple[str, ...]) -> str:
    """A regular expression for any of the words, none of them part of a longer name (no group,
    so that it can stand inside ``bygroups`` rules)."""
    return r"\b(?:" + "|".join(sorted(names, key=len, reverse=True)) + r")\b(?!')"


def _declared(keywords: str, keyword_token, name_token) -> tuple:
    """A declaration keyword and the name it declares (``type CameraFrame``): the name gets the
    kind the keyword gives it, which its shape alone does not tell."""
    return rf"\b({keywords})(\s+)({SYMBOL})", bygroups(keyword_token, Whitespace, name_token)


class EaspecLexer(RegexLexer):
    """The `.spec` notation of easpec (grammar/espec.lark)."""

    name = "easpec"
    aliases = ["easpec", "spec"]
    filenames = ["*.spec"]
    mimetypes = ["text/x-easpec"]
    #: Pygments' RPM spec lexer claims *.spec too: by file name alone, easpec's is chosen; with the
    #: text (pygmentize, guess_lexer), analyse_text tells the two apart
    priority = 0.1

    tokens = {
        "root": [
            (r"\s+", Whitespace),
            (r"%[^\n]*", Comment.Single),
            (r'"[^"\n]*"', String.Double),
            (rf"\b(library)(\s+)({SYMBOL})(\s*)(=)(\s*)([A-Za-z_][\w.]*)",
             bygroups(Keyword.Declaration, Whitespace, Name.Namespace, Whitespace, Operator, Whitespace,
                      Name.Namespace)),
            _declared("type", Keyword.Declaration, Name.Class),
            _declared("operation", Keyword.Declaration, Name.Function),
            _declared("constant", Keyword.Declaration, Name.Constant),
            _declared("behaviour|task|invariant", Keyword.Declaration, Name.Label),
            _declared("initial", Keyword, Name.Label),
            # a transition of a task: from one behaviour to another, on a condition or when an expression holds
            (rf"({SYMBOL})([ \t]*)(->)([ \t]*)({SYMBOL})([ \t]+)(on|when)\b",
             bygroups(Name.Label, Whitespace, Operator, Whitespace, Name.Label, Whitespace, Keyword)),
            (rf"(?<![\w\\'}}])({'|'.join(FRAME_TYPES)})(\[)", bygroups(Keyword.Type, Punctuation), "frame"),
            (rf"(:|->|\[)(\s*)({_word(BUILTIN_TYPES)})", bygroups(Punctuation, Whitespace, Keyword.Type)),
            (rf"({NUMBER})([ \t]*)({_word(UNITS)})", bygroups(Number, Whitespace, Keyword.Pseudo)),
            (r"[0-9]+(?:\.[0-9]+|(?=[eE][+-]?[0-9]))(?:[eE][+-]?[0-9]+)?", Number.Float),
            (r"[0-9]+", Number.Integer),
            (r"\^\{-1\}|\^-1", Operator),
            (rf"({FUNCTION})({_INSTANT}?)", bygroups(Name.Function, Name.Constant)),
            (rf"({BUFFER})({_INSTANT}?)", bygroups(Name.Variable.Instance, Name.Constant)),
            (rf"({MEMORY})({_INSTANT}?)", bygroups(Name.Variable.Class, Name.Constant)),
            (r"\breal(?=\s+(?:effector|receptor)\b)", Keyword.Declaration),
            (r"\bperiod(?=[ \t]+[0-9])", Keyword),
            (_word(DECLARATIONS), Keyword.Declaration),
            (_word(MODIFIERS + TASK_WORDS), Keyword),
            (_word(OPERATOR_WORDS), Operator.Word),
            (_word(CONSTANTS), Keyword.Constant),
            (_word(("now", "period")), Name.Builtin.Pseudo),
            (_word(TYPE_WORDS), Keyword.Type),
            (ELEMENT, Name.Class),
            (rf"{_word(TIME_FUNCTIONS)}(?=\s*\()", Name.Builtin),
            (rf"{SYMBOL}(?=\s*\()", Name.Function),
            (rf"(\.)([ \t]*)({SYMBOL})({_INSTANT}?)",
             bygroups(Punctuation, Whitespace, Name.Attribute, Name.Constant)),
            (rf"({SYMBOL})({_INSTANT}?)", bygroups(Name.Variable, Name.Constant)),
            (r"<-|->|\?\?|<=|>=|==|!=|[<>=+\-*/?]", Operator),
            (r"[()\[\]{},.:;]", Punctuation),
        ],
        # inside T[...], P[...], V[...]: frames, frame variables and the arrow between them
        "frame": [
            (r"[ \t]+", Whitespace),
            (r"<-", Operator),
            (r"\?[a-z][A-Za-z0-9]*", Name.Variable),
            (FRAME, Name.Label),
            (r",", Punctuation),
            (r"\]", Punctuation, "#pop"),
            default("#pop"),
        ],
    }

    @staticmethod
    def analyse_text(text: str) -> float:
        """How surely the text is a `.spec` of easpec: an agent, a transition function or an easpec
        library, none of which an RPM spec file has."""
        if re.search(r"^[ \t]*agent[ \t]+a_", text, re.M) or re.search(FUNCTION, text):
            return 0.9
        if re.search(r"^[ \t]*library[ \t]+\S+[ \t]*=[ \t]*easpec\.", text, re.M):
            return 0.8
        return 0.0
