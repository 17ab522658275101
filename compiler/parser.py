"""Text -> parse tree, with Lark. Syntax errors become diagnostics here, at the parser boundary."""
from __future__ import annotations

import functools
import hashlib
import os
import re
import sys
import tempfile
import threading
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import lark
from lark import Lark, Token, Tree, UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken
from lark.exceptions import LarkError

from . import syntax
from .build_ast import Reductions, build_ast, lalr_callbacks
from .diagnostics import DiagnosticSink
from .source import SourceFile, Span

#: Inputs beyond these limits are refused with a located diagnostic instead of exhausting the machine.
MAX_FILE_BYTES = 4 * 1024 * 1024
MAX_NESTING = 200
#: Depth of the parse tree: MAX_NESTING levels of expression or type plus the declarations around
#: them. Chains without brackets (``- - - x``, ``a + b + ...``, ``x^{-1}^{-1}``, ``r.a.b``, nested
#: records) nest the tree as parentheses do; the passes after the parser recurse over it.
MAX_TREE_DEPTH = MAX_NESTING + 10
#: Longest number literal: Python refuses to convert integers of more than 4300 digits.
MAX_NUMBER_CHARS = 100
#: Tokens per file, counted by _TOKEN (comments and strings count one each, a symbol counts each of
#: its parts). Parsing and checking cost up to ~60 us per such token: this keeps any file under
#: ~1.5 s. spec/a1.spec, the whole system of the paper, has about 3000.
MAX_TOKENS = 25_000

_TOKEN = re.compile(r'%[^\n]*|"[^"\n]*"?|[A-Za-z0-9_\\\'.]+|\S')
_BRACKET = re.compile(r'%[^\n]*|"[^"\n]*"?|[(\[)\]]')  # comments and strings hide brackets

_TERMINAL_NAMES = {
    "SYMBOL": "a name or indexed symbol", "NUMBER": "a number", "STRING": "a string",
    "LBRACE": "'{'", "RBRACE": "'}'", "LPAR": "'('", "RPAR": "')'", "LSQB": "'['", "RSQB": "']'",
    "EQUAL": "'='", "COLON": "':'", "COMMA": "','", "DOT": "'.'", "STAR": "'*'", "SLASH": "'/'",
    "PLUS": "'+'", "MINUS": "'-'", "INVERSE": "'^{-1}'", "FRAME": "a frame",
    "ANY_DIM": "'?'", "UNIT": "a unit (ms, s, us, Hz)", "DIRECTION": "'input' or 'output'",
    "$END": "end of file", "__ANON_0": "'<-'", "__ANON_1": "'->'", "__ANON_2": "'??'",
}


@functools.lru_cache(maxsize=1)
def grammar_text() -> str:
    return resources.files("easpec.grammar").joinpath("espec.lark").read_text(encoding="utf-8")


#: The Lark options of the parser (the LALR tables do not depend on propagate_positions).
_OPTIONS: dict = {"parser": "lalr", "lexer": "contextual", "maybe_placeholders": True}


def cache_dir() -> Path | None:
    """Where the built parser is kept between runs: $EASPEC_CACHE_DIR (empty: nowhere), else the
    user's cache directory ($XDG_CACHE_HOME or ~/.cache, then easpec/). Never the install
    directory, which may be read-only, nor the shared temporary directory."""
    configured = os.environ.get("EASPEC_CACHE_DIR")
    if configured is not None:
        return Path(configured) if configured else None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    if not os.path.isabs(base):
        return None
    return Path(base) / "easpec"


def _cache_key(options: dict) -> str:
    """What the built parser depends on: the grammar, the options, Lark's and Python's versions."""
    text = "\n".join([grammar_text(), repr(sorted(options.items())), lark.__version__, sys.version])
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _load_lark(options: dict) -> Lark:
    """Lark's parser for the grammar, from the cache when a valid one is there (building the LALR
    tables costs ~250 ms at every start); a missing, stale or unreadable cache is rebuilt, and a
    cache that cannot be written is only skipped."""
    folder = cache_dir()
    key = _cache_key(options)
    path = None if folder is None else folder / f"grammar-{key[:16]}.lark"
    if path is not None:
        try:
            with open(path, "rb") as f:
                if f.readline().rstrip(b"\n") == key.encode("ascii"):
                    return Lark.load(f)
        except Exception:  # missing, truncated, corrupt, from another Lark: build it anew
            pass
    parser = Lark(grammar_text(), **options)
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(key.encode("ascii") + b"\n")
                    parser.save(f)
                os.replace(tmp, path)  # readers see the old file or the whole new one
            finally:
                if os.path.exists(tmp):
                    os.unlink(tmp)
        except OSError:  # read-only or full: parse without a cache
            pass
    return parser


@functools.lru_cache(maxsize=1)
def _lark() -> Lark:
    """The parser that builds a Lark parse tree with positions (see _fast for the usual one)."""
    return _load_lark({**_OPTIONS, "propagate_positions": True})


class _FastParser:
    """Lark's LALR parser and contextual lexer with callbacks that build the AST as the parser
    reduces (compiler.build_ast.lalr_callbacks): no parse tree, no positions propagated through
    it, no second walk. One parse at a time (the callbacks read the state of the current one)."""

    def __init__(self, parser: Lark) -> None:
        self.lark = parser
        self.current: list = [None]
        self.lock = threading.Lock()
        table = parser._callbacks  # the dict the LALR parser calls, keyed by rule
        table.clear()
        table.update(lalr_callbacks(parser.rules, self.current))

    def parse(self, text: str, file: str) -> tuple[Any, Reductions]:
        with self.lock:
            state = self.current[0] = Reductions(file, MAX_NUMBER_CHARS)
            try:
                return self.lark.parse(text), state
            finally:
                self.current[0] = None


@functools.lru_cache(maxsize=1)
def _fast() -> _FastParser | None:
    """None where this Lark's parser does not call the callbacks this way (another version):
    then every file is parsed through the tree."""
    parser = _load_lark(dict(_OPTIONS))
    table = getattr(parser, "_callbacks", None)
    frontend = getattr(getattr(parser, "parser", None), "parser", None)
    if not isinstance(table, dict) or getattr(getattr(frontend, "parser", None), "callbacks", None) is not table:
        return None
    return _FastParser(parser)


def _describe_expected(expected: set[str]) -> str:
    if expected == {"ANY_DIM", "FRAME"}:  # inside a sized type's brackets (see the grammar's dim)
        return "a size (a number, or ?), or the frame of real[A]"
    names = sorted({_TERMINAL_NAMES.get(e, f"'{e.lower()}'" if e.isupper() else e) for e in expected})
    if len(names) > 8:
        names = names[:8] + ["..."]
    return ", ".join(names)


def _line_col(text: str, pos: int) -> tuple[int, int]:
    return text.count("\n", 0, pos) + 1, pos - (text.rfind("\n", 0, pos) + 1) + 1


def _too_many_tokens(text: str, limit: int) -> tuple[int, int] | None:
    for n, m in enumerate(_TOKEN.finditer(text), 1):
        if n > limit:
            return _line_col(text, m.start())
    return None


def _nesting_too_deep(text: str) -> tuple[int, int] | None:
    depth = 0
    for m in _BRACKET.finditer(text):
        ch = m.group()
        if ch in "([":
            depth += 1
            if depth > MAX_NESTING:
                return _line_col(text, m.start())
        elif ch in ")]":
            depth = max(0, depth - 1)
    return None


def parse_source(source: SourceFile, sink: DiagnosticSink, *, max_file_bytes: int = MAX_FILE_BYTES,
                 max_tokens: int = MAX_TOKENS) -> syntax.Spec | None:
    """Parse one file; on a syntax error report it and return None. The input limits keep a
    hostile or generated file from taking minutes (tools such as the bench may lift them)."""
    if len(source.text.encode("utf-8", "surrogatepass")) > max_file_bytes:
        sink.report("limit", Span(source.name, 1, 1, 1, 2),
                    f"spec file is larger than {max_file_bytes / (1024 * 1024):g} MiB",
                    "split the system into several spec files")
        return None
    many = _too_many_tokens(source.text, max_tokens)
    if many is not None:
        line, col = many
        sink.report("limit", Span(source.name, line, col, line, col + 1),
                    f"spec file has more than {max_tokens} tokens",
                    "split the system into several spec files, e.g. one agent per file")
        return None
    deep = _nesting_too_deep(source.text)
    if deep is not None:
        line, col = deep
        sink.report("limit", Span(source.name, line, col, line, col + 1),
                    f"expressions nested more than {MAX_NESTING} levels deep",
                    "name intermediate values instead of nesting parentheses")
        return None
    fast = _fast()
    if fast is not None:
        parsed = _reporting(lambda: fast.parse(source.text, source.name), source, sink)
        if parsed is None:
            return None
        node, state = parsed
        if not (state.long_number or state.unexpected or node.height > MAX_TREE_DEPTH):
            return node.value
        # over a limit: the parse tree tells which node or number, as below
    tree = _reporting(lambda: _lark().parse(source.text), source, sink)
    if tree is None:
        return None
    if not _within_limits(tree, source, sink):
        return None
    return build_ast(tree, source.name)


def _reporting(parse: Callable[[], Any], source: SourceFile, sink: DiagnosticSink) -> Any:
    """``parse()``, or None with its syntax error reported (Lark's errors end here)."""
    try:
        return parse()
    except UnexpectedInput as exc:
        _report_syntax(exc, source, sink)
        return None
    except (LarkError, RecursionError) as exc:  # defensive: never let a parser failure escape
        sink.report("syntax", Span(source.name, 1, 1, 1, 2), f"cannot parse: {type(exc).__name__}")
        return None


def _within_limits(tree: Tree, source: SourceFile, sink: DiagnosticSink) -> bool:
    """Walk the parse tree without recursion: refuse trees the later passes cannot recurse over
    and number literals Python cannot convert."""
    stack: list[tuple[Tree, int]] = [(tree, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_TREE_DEPTH:
            line, col = _position(node, source)
            sink.report("limit", Span(source.name, line, col, line, col + 1),
                        f"expressions nested more than {MAX_NESTING} levels deep",
                        "name intermediate values instead of nesting or chaining operators")
            return False
        for child in reversed(node.children):  # in source order: report the leftmost offender
            if isinstance(child, Tree):
                stack.append((child, depth + 1))
            elif isinstance(child, Token) and (child.type == "NUMBER" or child.type == "FRAME" and child.isdigit()) \
                    and len(child) > MAX_NUMBER_CHARS:
                line, column = child.line or 1, child.column or 1
                sink.report("limit", Span(source.name, line, column, line, column + len(child)),
                            f"number literal of {len(child)} characters (at most {MAX_NUMBER_CHARS})",
                            "write the value with an exponent, e.g. 1.5e300")
                return False
    return True


def _position(node: Tree, source: SourceFile) -> tuple[int, int]:
    meta = node.meta
    if not getattr(meta, "empty", True):
        return meta.line, meta.column
    return 1, 1


def _report_syntax(exc: UnexpectedInput, source: SourceFile, sink: DiagnosticSink) -> None:
    line = getattr(exc, "line", 1) or 1
    col = getattr(exc, "column", 1) or 1
    if line < 1:
        line = max(1, source.text.count("\n") + 1)
        col = len(source.line(line)) + 1
    width = 1
    if isinstance(exc, UnexpectedToken):
        tok: Token = exc.token
        if tok.type == "$END":
            what = "unexpected end of file"
            line = max(1, source.text.rstrip().count("\n") + 1)
            col = len(source.line(line)) + 1
        else:
            what = f"unexpected {str(tok)!r}"
            width = max(1, len(str(tok)))
        expected = _describe_expected(set(exc.expected or ()))
        hint = f"expected {expected}" if expected else ""
    elif isinstance(exc, UnexpectedCharacters):
        pos = exc.pos_in_stream or 0
        ch = source.text[pos] if pos < len(source.text) else ""
        what = f"unexpected character {ch!r}"
        expected = _describe_expected(set(exc.allowed or ()))
        hint = f"expected {expected}" if expected else ""
        if ch == '"':  # a string is one STRING token: what did not match is its missing end
            what, hint = "unterminated string", 'a string ends with " on the same line'
    elif isinstance(exc, UnexpectedEOF):
        what = "unexpected end of file"
        expected = _describe_expected(set(exc.expected or ()))
        hint = f"expected {expected}" if expected else ""
    else:
        what, hint = "syntax error", ""
    sink.report("syntax", Span(source.name, line, col, line, col + width), what, hint)
