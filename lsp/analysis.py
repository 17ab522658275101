"""One look at a document: the checker's diagnostics and the symbol index of its text.

The diagnostics come from the compiler's own entry point (``compile_sources``, no code
generated), so the editor shows exactly what ``spec-compile --check`` prints. The index needs the
AST, which ``compile_sources`` does not return: the text is parsed once more for it (~30 ms for
spec/a1.spec), only when it parsed the first time.
"""
from __future__ import annotations

import traceback
from dataclasses import dataclass, field
from pathlib import Path

from easpec.compiler import syntax
from easpec.compiler.diagnostics import Diagnostic, DiagnosticSink
from easpec.compiler.driver import compile_sources, display_name, source_of
from easpec.compiler.parser import parse_source
from easpec.compiler.source import SourceFile

from .index import Index, build_index


@dataclass(frozen=True)
class Analysis:
    name: str  # how the compiler names the document in its spans
    text: str
    source: SourceFile
    diagnostics: tuple[Diagnostic, ...]
    index: Index | None  # None: the text does not parse (or the checker failed)
    failure: str = ""  # the compiler's own crash, which the editor is told of instead of dying
    #: the files the document uses (``use``), by the compiler's name: where a definition may be
    others: dict[str, SourceFile] = field(default_factory=dict)


def analyse(name: str, text: str) -> Analysis:
    """Check ``text`` as the spec file ``name``; a crash of the compiler is caught and reported
    (a language server that dies on one keystroke loses every open document)."""
    sink = DiagnosticSink()
    source = source_of(name, text.encode("utf-8", "surrogatepass"), sink)
    try:
        result = compile_sources([source], generate=False, sink=sink)
    except Exception as exc:  # a compiler bug: say so, keep serving
        return Analysis(name, text, source, tuple(sink.sorted()), None, _crash(exc))
    checked = result.checked[0] if result.checked else None
    others = {k: v for k, v in result.sources.items() if k != name}
    index = None
    if checked is not None:
        try:
            tree = parse_source(source, DiagnosticSink())
            index = build_index(tree, source, checked, _used(tree, others)) if tree is not None else None
        except Exception as exc:
            return Analysis(name, text, source, tuple(result.diagnostics), None, _crash(exc), others)
    return Analysis(name, text, source, tuple(result.diagnostics), index, others=others)


def _used(tree: syntax.Spec, others: dict[str, SourceFile]) -> dict[str, syntax.Spec]:
    """The files the document uses, parsed, by the name it uses them as (``use ... as paper``)."""
    here = Path(tree.file).resolve().parent
    found = {}
    for use in (i for i in tree.items if isinstance(i, syntax.UseDecl)):
        source = others.get(display_name((here / use.path).resolve()))
        parsed = parse_source(source, DiagnosticSink()) if source is not None else None
        if parsed is not None:
            found[use.name.key()] = parsed
    return found


def _crash(exc: Exception) -> str:
    return "".join(traceback.format_exception_only(type(exc), exc)).strip() + "\n" + traceback.format_exc(limit=8)
