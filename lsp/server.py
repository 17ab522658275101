"""spec-lsp: a language server for `.spec` files over stdio (pygls).

It checks each open document as ``spec-compile --check`` would, alone, as it is typed (after a
pause of DEBOUNCE seconds), and answers from the symbol index of its text: document symbols,
hover, go to definition, references and completion. The checker runs in one worker thread, so
requests are answered while a long check runs; each answer is computed from the document's
current text (a stale analysis is never used for positions, only, while the text does not parse,
for completion's names). docs/editors.md says how to hook it into an editor.
"""
from __future__ import annotations

import argparse
import asyncio
import re
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from lsprotocol import types
from pygls.lsp.server import LanguageServer
from pygls.uris import to_fs_path

from easpec.compiler import __version__
from easpec.compiler.driver import display_name
from easpec.compiler.source import Span

from . import convert
from .analysis import Analysis, analyse
from .index import Definition, Index
from .positions import encoding_name

#: seconds of quiet after a change before the document is checked again
DEBOUNCE = 0.3


class SpecLanguageServer(LanguageServer):
    """The server with its state: the last analysis of each document, and the checks pending."""

    def __init__(self) -> None:
        super().__init__("spec-lsp", __version__, text_document_sync_kind=types.TextDocumentSyncKind.Full)
        self.analyses: dict[str, Analysis] = {}
        self.last_index: dict[str, Index] = {}  # the last text that parsed, for completion's names
        self.pending: dict[str, asyncio.Task[None]] = {}
        self.running: dict[str, tuple[str, asyncio.Future[Analysis]]] = {}  # text -> its analysis
        self.open: set[str] = set()
        self.checker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="spec-check")

    # ---- analyses ----
    def encoding(self) -> str:
        return encoding_name(self.workspace.position_encoding)

    def related_information(self) -> bool:
        caps = self.client_capabilities.text_document
        publish = caps.publish_diagnostics if caps is not None else None
        return bool(publish is not None and publish.related_information)

    def text(self, uri: str) -> str:
        return self.workspace.get_text_document(uri).source

    async def analysis(self, uri: str) -> Analysis:
        """The analysis of the document's current text: the kept one, the one under way for
        the same text, or a new one (shielded: a check cancelled by a newer keystroke does not
        cancel it for the request that waits on it too)."""
        text = self.text(uri)
        kept = self.analyses.get(uri)
        if kept is not None and kept.text == text:
            return kept
        running = self.running.get(uri)
        if running is None or running[0] != text:
            future = asyncio.get_running_loop().run_in_executor(self.checker, analyse, _name_of(uri), text)
            future.add_done_callback(lambda f: self._keep(uri, f))
            running = self.running[uri] = (text, future)
        return await asyncio.shield(running[1])

    def _keep(self, uri: str, future: asyncio.Future[Analysis]) -> None:
        """Keep a finished analysis while it is of the document's current text."""
        if self.running.get(uri, ("", None))[1] is future:
            del self.running[uri]
        if future.cancelled() or future.exception() is not None:
            return
        fresh = future.result()
        if fresh.failure:
            self.window_log_message(types.LogMessageParams(
                type=types.MessageType.Error, message=f"spec-lsp: checking {fresh.name} failed:\n{fresh.failure}"))
        if uri in self.open and self.text(uri) == fresh.text:
            self.analyses[uri] = fresh
            if fresh.index is not None:
                self.last_index[uri] = fresh.index

    async def check(self, uri: str, delay: float) -> None:
        """Check the document after ``delay`` seconds and publish its diagnostics, unless a newer
        change has replaced this check by then."""
        await asyncio.sleep(delay)
        document = self.workspace.get_text_document(uri)
        result = await self.analysis(uri)
        if uri not in self.open or self.text(uri) != result.text:
            return  # the text changed while it was checked: the newer check publishes
        found = convert.diagnostics(result, uri, self.encoding(), self.related_information())
        self.text_document_publish_diagnostics(
            types.PublishDiagnosticsParams(uri=uri, diagnostics=found, version=document.version))

    def schedule(self, uri: str, delay: float) -> None:
        previous = self.pending.pop(uri, None)
        if previous is not None:
            previous.cancel()
        task = asyncio.get_running_loop().create_task(self._check_logged(uri, delay))
        self.pending[uri] = task
        task.add_done_callback(lambda t: self.pending.pop(uri, None) if self.pending.get(uri) is t else None)

    async def _check_logged(self, uri: str, delay: float) -> None:
        try:
            await self.check(uri, delay)
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # never lose the server to one document
            self.window_log_message(types.LogMessageParams(type=types.MessageType.Error,
                                                           message=f"spec-lsp: {uri}: {exc!r}"))

    def forget(self, uri: str) -> None:
        self.open.discard(uri)
        task = self.pending.pop(uri, None)
        if task is not None:
            task.cancel()
        self.analyses.pop(uri, None)
        self.last_index.pop(uri, None)
        self.text_document_publish_diagnostics(types.PublishDiagnosticsParams(uri=uri, diagnostics=[]))

    async def definition_at(self, uri: str, pos: types.Position) -> tuple[Analysis, Definition | None]:
        result = await self.analysis(uri)
        if result.index is None:
            return result, None
        line, column = convert.cursor(result.source, pos, self.encoding())
        occ = result.index.at(line, column)
        return result, occ.target if occ is not None else None


def _name_of(uri: str) -> str:
    """How the compiler names the document in messages: its path (relative to the working
    directory where it can be), or the URI of a document that is no file."""
    path = to_fs_path(uri)
    return display_name(Path(path)) if path else uri


def location(result: Analysis, uri: str, span: Span, encoding: str) -> types.Location:
    """Where ``span`` is: in the document, or in a file it uses (``like paper.c_1``)."""
    other = result.others.get(span.file) if span.file != result.source.name else None
    if other is not None:
        return types.Location(Path(span.file).resolve().as_uri(), convert.span_range(other, span, encoding))
    return types.Location(uri, convert.span_range(result.source, span, encoding))


# ---- completion ----------------------------------------------------------------------------
_PARTIAL = re.compile(r"[A-Za-z0-9_\\\u0370-\u03ff']*$")
_INSTANT = re.compile(r"\^(\{[^{}\n]*\}|[A-Za-z0-9])\s*$")


def completions(index: Index, line_before: str) -> list[types.CompletionItem]:
    """After ``memory.`` (at any instant): that memory's fields; anywhere else, every
    operation, element, behaviour, buffer, memory, constant and type of the document."""
    partial = _PARTIAL.search(line_before)
    before = line_before[:partial.start() if partial else len(line_before)].rstrip()
    if before.endswith("."):
        obj = _INSTANT.sub("", before[:-1].rstrip()).rstrip()
        for d in index.walk():
            if d.kind == "memory" and obj.endswith(d.name):
                return [convert.completion_item(f) for f in d.children]
    wanted = ("operation", "element", "behaviour", "buffer", "memory", "constant", "type")
    seen: set[tuple[str, str]] = set()
    items = []
    for d in index.walk():
        if d.kind in wanted and (d.kind, d.name) not in seen:
            seen.add((d.kind, d.name))
            items.append(convert.completion_item(d))
    return items


# ---- the features ----------------------------------------------------------------------------
def create_server() -> SpecLanguageServer:
    server = SpecLanguageServer()

    @server.feature(types.TEXT_DOCUMENT_DID_OPEN)
    async def did_open(ls: SpecLanguageServer, params: types.DidOpenTextDocumentParams) -> None:
        ls.open.add(params.text_document.uri)
        ls.schedule(params.text_document.uri, 0.0)

    @server.feature(types.TEXT_DOCUMENT_DID_CHANGE)
    async def did_change(ls: SpecLanguageServer, params: types.DidChangeTextDocumentParams) -> None:
        ls.schedule(params.text_document.uri, DEBOUNCE)

    @server.feature(types.TEXT_DOCUMENT_DID_CLOSE)
    async def did_close(ls: SpecLanguageServer, params: types.DidCloseTextDocumentParams) -> None:
        ls.forget(params.text_document.uri)

    @server.feature(types.TEXT_DOCUMENT_DOCUMENT_SYMBOL)
    async def document_symbol(ls: SpecLanguageServer,
                              params: types.DocumentSymbolParams) -> list[types.DocumentSymbol]:
        result = await ls.analysis(params.text_document.uri)
        if result.index is None:
            return []
        return convert.document_symbols(result.index, result.source, ls.encoding())

    @server.feature(types.TEXT_DOCUMENT_HOVER)
    async def hover(ls: SpecLanguageServer, params: types.HoverParams) -> types.Hover | None:
        uri = params.text_document.uri
        _, target = await ls.definition_at(uri, params.position)
        if target is None:
            return None
        content = types.MarkupContent(types.MarkupKind.Markdown, convert.hover_markdown(target))
        return types.Hover(content)

    @server.feature(types.TEXT_DOCUMENT_DEFINITION)
    async def definition(ls: SpecLanguageServer, params: types.DefinitionParams) -> list[types.Location]:
        uri = params.text_document.uri
        result, target = await ls.definition_at(uri, params.position)
        return [] if target is None else [location(result, uri, target.span, ls.encoding())]

    @server.feature(types.TEXT_DOCUMENT_REFERENCES)
    async def references(ls: SpecLanguageServer, params: types.ReferenceParams) -> list[types.Location]:
        uri = params.text_document.uri
        result, target = await ls.definition_at(uri, params.position)
        if target is None or result.index is None:
            return []
        found = result.index.references(target, params.context.include_declaration)
        return [location(result, uri, o.span, ls.encoding()) for o in found]

    @server.feature(types.TEXT_DOCUMENT_COMPLETION, types.CompletionOptions(trigger_characters=["."]))
    async def completion(ls: SpecLanguageServer, params: types.CompletionParams) -> types.CompletionList:
        uri = params.text_document.uri
        result = await ls.analysis(uri)
        index = result.index or ls.last_index.get(uri)
        if index is None:
            return types.CompletionList(is_incomplete=False, items=[])
        line, column = convert.cursor(result.source, params.position, ls.encoding())
        return types.CompletionList(is_incomplete=False,
                                    items=completions(index, result.source.line(line)[:column - 1]))

    return server


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="spec-lsp", description="Language server for .spec files, over stdio.")
    parser.add_argument("--stdio", action="store_true", help="talk over standard input and output (the default)")
    parser.add_argument("--version", action="version", version=f"spec-lsp {__version__}")
    parser.parse_args(argv)
    create_server().start_io()
    return 0


if __name__ == "__main__":
    sys.exit(main())
