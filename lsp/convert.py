"""The compiler's diagnostics and the index's definitions as LSP values.

Every position goes through lsp/positions.py: the compiler's spans are 1-based lines and columns in
characters; LSP's are 0-based, in the agreed encoding's code units.
"""
from __future__ import annotations

from lsprotocol import types

from easpec.compiler.diagnostics import Diagnostic, Severity
from easpec.compiler.source import SourceFile, Span

from .analysis import Analysis
from .index import Definition, Index
from .positions import from_client, to_client

#: what the checker reports of code that does nothing: editors grey it out
UNNECESSARY = frozenset({"unused-memory", "unused-value", "unreachable"})
SOURCE = "easpec"


def position(source: SourceFile, line: int, column: int, encoding: str) -> types.Position:
    if line < 1:  # a span of no text (a builtin's): the start of the file
        return types.Position(0, 0)
    return types.Position(line - 1, to_client(source.line(line), column, encoding))


def span_range(source: SourceFile, span: Span, encoding: str) -> types.Range:
    start = position(source, span.line, span.column, encoding)
    if span.end_line < span.line or (span.end_line == span.line and span.end_column <= span.column):
        return types.Range(start, types.Position(start.line, start.character + (1 if span.line >= 1 else 0)))
    return types.Range(start, position(source, span.end_line, span.end_column, encoding))


def cursor(source: SourceFile, pos: types.Position, encoding: str) -> tuple[int, int]:
    """The compiler's (line, column) of an editor position."""
    line = pos.line + 1
    return line, from_client(source.line(line), pos.character, encoding)


def _in_document(span: Span, name: str) -> Span | None:
    """The span to show in the document ``name``: the span itself, or for text reused through
    ``like`` from another file, the ``like`` here; None when it is elsewhere."""
    here: Span | None = span
    while here is not None and here.file != name:
        here = here.via
    return here


def diagnostics(analysis: Analysis, uri: str, encoding: str, related: bool) -> list[types.Diagnostic]:
    """The checker's diagnostics of this document; those located in another file are dropped
    (one document is checked alone, so only a builtin's span could be there)."""
    out = []
    for d in analysis.diagnostics:
        span = _in_document(d.span, analysis.name) if d.span.line >= 1 else d.span
        if span is None:
            continue
        out.append(_diagnostic(d, span, analysis.source, uri, encoding, related))
    if analysis.failure:
        out.append(types.Diagnostic(types.Range(types.Position(0, 0), types.Position(0, 1)),
                                    "spec-lsp: the checker failed on this text: " + analysis.failure.splitlines()[0],
                                    severity=types.DiagnosticSeverity.Error, code="internal", source=SOURCE))
    return out


def _diagnostic(d: Diagnostic, span: Span, source: SourceFile, uri: str, encoding: str,
                related: bool) -> types.Diagnostic:
    where = span_range(source, span, encoding)
    message = d.message
    infos = []
    if d.hint and related:
        infos.append(types.DiagnosticRelatedInformation(types.Location(uri, where), f"hint: {d.hint}"))
    elif d.hint:
        message += f"\nhint: {d.hint}"
    if span is not d.span and d.span.via is not None:  # reused text: say where it is written
        message += f"\n(in {d.span.file}:{d.span.line}, reused here)"
    elif d.span.via is not None and d.span.via.file == source.name:
        via = span_range(source, d.span.via, encoding)
        infos.append(types.DiagnosticRelatedInformation(types.Location(uri, via), "reused here through `like`"))
    severity = types.DiagnosticSeverity.Error if d.severity is Severity.ERROR else types.DiagnosticSeverity.Warning
    tags = [types.DiagnosticTag.Unnecessary] if d.code in UNNECESSARY else None
    return types.Diagnostic(where, message, severity=severity, code=d.code, source=SOURCE,
                            related_information=infos or None, tags=tags)


# ---- symbols ---------------------------------------------------------------------------------
SYMBOL_KINDS = {
    "agent": types.SymbolKind.Namespace, "element": types.SymbolKind.Class,
    "buffer": types.SymbolKind.Field, "memory": types.SymbolKind.Struct, "field": types.SymbolKind.Property,
    "function": types.SymbolKind.Function, "behaviour": types.SymbolKind.Method,
    "condition": types.SymbolKind.Boolean, "invariant": types.SymbolKind.Boolean,
    "task": types.SymbolKind.Event, "operation": types.SymbolKind.Function,
    "constant": types.SymbolKind.Constant, "type": types.SymbolKind.TypeParameter,
    "library": types.SymbolKind.Package, "value": types.SymbolKind.Variable,
}


def document_symbols(index: Index, source: SourceFile, encoding: str) -> list[types.DocumentSymbol]:
    return [_symbol(d, source, encoding) for d in index.roots]


def _symbol(d: Definition, source: SourceFile, encoding: str) -> types.DocumentSymbol:
    whole = span_range(source, d.decl, encoding)
    name = span_range(source, d.span, encoding)
    if not _contains(whole, name):  # (a client may refuse a selection outside the range)
        whole = name
    return types.DocumentSymbol(d.name, SYMBOL_KINDS.get(d.kind, types.SymbolKind.Variable), whole, name,
                                detail=_detail(d), children=[_symbol(c, source, encoding) for c in d.children])


def _contains(outer: types.Range, inner: types.Range) -> bool:
    def key(p: types.Position) -> tuple[int, int]:
        return (p.line, p.character)
    return key(outer.start) <= key(inner.start) and key(inner.end) <= key(outer.end)


def _detail(d: Definition) -> str:
    if d.kind == "element":
        return d.label
    if d.kind in ("buffer", "field", "value", "constant"):
        return d.type or d.label
    return d.label


# ---- hover and completion --------------------------------------------------------------------
def hover_markdown(d: Definition) -> str:
    """Kind, name and declaration line, the declaration as written, its checked type and note."""
    owner = f" of `{d.owner}`" if d.owner else ""
    lines = [f"**{d.label}** `{d.name}`{owner} — declared on line {d.span.line}"]
    if d.declared:
        lines += ["```easpec", d.declared, "```"]
    if d.type and d.type not in d.declared:
        lines.append(f"checked type: `{d.type}`")
    if d.note:
        lines.append(d.note)
    return "\n\n".join(lines)


COMPLETION_KINDS = {
    "operation": types.CompletionItemKind.Function, "element": types.CompletionItemKind.Class,
    "behaviour": types.CompletionItemKind.Method, "buffer": types.CompletionItemKind.Field,
    "memory": types.CompletionItemKind.Struct, "field": types.CompletionItemKind.Property,
    "constant": types.CompletionItemKind.Constant, "type": types.CompletionItemKind.TypeParameter,
    "function": types.CompletionItemKind.Function, "task": types.CompletionItemKind.Event,
}


def completion_item(d: Definition) -> types.CompletionItem:
    detail = d.declared if d.kind == "operation" else (d.type or d.label) + (f" of {d.owner}" if d.owner else "")
    return types.CompletionItem(d.name, kind=COMPLETION_KINDS.get(d.kind, types.CompletionItemKind.Text),
                                detail=detail, documentation=d.note or None,
                                sort_text=f"{_ORDER.get(d.kind, 9)}{d.name}")


_ORDER = {"field": 0, "buffer": 1, "memory": 2, "operation": 3, "constant": 4, "behaviour": 5,
          "element": 6, "function": 7, "type": 8}
