"""spec-lsp end to end: the server runs in its own process and is driven over stdio by pytest-lsp,
as an editor drives it. One server for the module (it starts in ~0.5 s); each test opens its own
document, so that none depends on another's."""
from __future__ import annotations

import asyncio
import sys

import pytest
import pytest_lsp
from conftest import ROOT
from lsprotocol import types
from pytest_lsp import ClientServerConfig, LanguageClient, client_capabilities

A1 = (ROOT / "spec" / "a1.spec").read_text(encoding="utf-8")
TIMEOUT = 20.0

pytestmark = pytest.mark.asyncio(loop_scope="module")


@pytest_lsp.fixture(scope="module", config=ClientServerConfig(server_command=[sys.executable, "-m", "easpec.lsp.server"]))
async def client(lsp_client: LanguageClient):
    await lsp_client.initialize_session(types.InitializeParams(
        capabilities=client_capabilities("visual-studio-code"), root_uri=ROOT.as_uri()))
    yield
    await asyncio.wait_for(lsp_client.shutdown_session(), TIMEOUT)


def _uri(name: str) -> str:
    return (ROOT / "build" / "lsp-test" / name).as_uri()  # never written: the text is sent


async def _diagnostics(client: LanguageClient, uri: str) -> list[types.Diagnostic]:
    """Wait for the server's next diagnostics of ``uri`` (the caller removed the last ones)."""
    async def arrived() -> None:
        while uri not in client.diagnostics:
            await client.wait_for_notification(types.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS)
    await asyncio.wait_for(arrived(), TIMEOUT)
    return list(client.diagnostics[uri])


async def _open(client: LanguageClient, name: str, text: str) -> tuple[str, list[types.Diagnostic]]:
    uri = _uri(name)
    client.diagnostics.pop(uri, None)
    client.text_document_did_open(types.DidOpenTextDocumentParams(
        text_document=types.TextDocumentItem(uri=uri, language_id="easpec", version=1, text=text)))
    return uri, await _diagnostics(client, uri)


def _position(text: str, line_containing: str, token: str, skip: int = 0) -> types.Position:
    """The LSP position (UTF-16 columns) of ``token`` in the first line that contains
    ``line_containing`` (its ``skip``-th occurrence there)."""
    lines = text.split("\n")
    line = next(n for n, ln in enumerate(lines) if line_containing in ln)
    start = -1
    for _ in range(skip + 1):
        start = lines[line].index(token, start + 1)
    return types.Position(line, _utf16(lines[line][:start]))


def _utf16(text: str) -> int:
    return len(text.encode("utf-16-le")) // 2


def _line_of(text: str, containing: str) -> int:
    return next(n for n, ln in enumerate(text.split("\n")) if containing in ln)


async def test_a1_has_no_error(client: LanguageClient):
    _, found = await _open(client, "a1.spec", A1)
    errors = [d for d in found if d.severity == types.DiagnosticSeverity.Error]
    assert errors == [], errors


#: a frame error in the servos' desired pose (the inverse of ^E_O T_d dropped, as in docs/usage.md) on a line that
#: first names a value with a Greek letter and gives it a string of two characters beyond the BMP:
#: the error's UTF-16 column is two more than its column in characters (and its UTF-8 one more still).
SAC_LINE = "      return aligned(^E_O P_p) * ^c c_1^i.^E_O T_d^{-1}\n"
SAC_NEXT = "    }\n    % a desired pose kept inside the workspace"
BAD_LINE = '      σ_x = "𝔸😀"; return aligned(^E_O P_p) * ^c c_1^i.^E_O T_d\n'
assert A1.count(SAC_LINE + SAC_NEXT) == 1
MISFRAMED = A1.replace(SAC_LINE + SAC_NEXT, BAD_LINE + SAC_NEXT)


async def test_a_frame_error_has_its_code_line_and_utf16_column(client: LanguageClient):
    _, found = await _open(client, "misframed.spec", MISFRAMED)
    frame = [d for d in found if d.code == "frame"]
    assert len(frame) == 1, found
    d = frame[0]
    line = _line_of(MISFRAMED, '"𝔸😀"')
    text = MISFRAMED.split("\n")[line]
    start = text.index("aligned(^E_O P_p) * ^c c_1^i.^E_O T_d")
    end = start + len("aligned(^E_O P_p) * ^c c_1^i.^E_O T_d")
    assert _utf16(text[:start]) == start + 2  # (the test means something: two astral characters before)
    assert d.range == types.Range(types.Position(line, _utf16(text[:start])), types.Position(line, _utf16(text[:end])))
    assert d.severity == types.DiagnosticSeverity.Error
    assert "inner frames" in d.message and d.source == "easpec"
    hints = [r.message for r in d.related_information or []]
    assert any(h.startswith("hint:") and "^{-1}" in h for h in hints), hints


async def test_a_position_after_astral_characters_finds_its_name(client: LanguageClient):
    """From the editor's UTF-16 column back to the compiler's character column."""
    uri, _ = await _open(client, "misframed-definition.spec", MISFRAMED)
    pos = _position(MISFRAMED, '"𝔸😀"', "^E_O T_d")
    pos = types.Position(pos.line, pos.character + len("^E_O T_d") - 1)  # its last character: a column
    # counted in characters (two fewer) would fall after the name
    found = await client.text_document_definition_async(types.DefinitionParams(
        text_document=types.TextDocumentIdentifier(uri=uri), position=pos))
    assert isinstance(found, list) and len(found) == 1
    assert found[0].range.start.line == _line_of(MISFRAMED, "^E_O T_d : T[E_d <- O_c] = pose(")


async def test_a_parse_error_is_a_diagnostic_and_the_server_still_answers(client: LanguageClient):
    broken = A1.replace("    behaviour pb_eol_sac { ^{c,e}f_{1,2} ^{c,c}f_{1,2} }",
                        "    behaviour pb_eol_sac { ^{c,e}f_{1,2} ^{c,c}f_{1,2} = }")
    assert broken != A1
    uri, found = await _open(client, "broken.spec", broken)
    assert [d.code for d in found] == ["syntax"], found
    line = _line_of(broken, "^{c,c}f_{1,2} = }")
    assert found[0].range.start == types.Position(line, broken.split("\n")[line].index("= }"))
    assert "unexpected" in found[0].message
    symbols = await client.text_document_document_symbol_async(types.DocumentSymbolParams(
        text_document=types.TextDocumentIdentifier(uri=uri)))
    assert symbols == []  # no tree, no symbols: but an answer
    # fixed, after the pause the server waits for: the error goes
    client.diagnostics.pop(uri, None)
    client.text_document_did_change(types.DidChangeTextDocumentParams(
        text_document=types.VersionedTextDocumentIdentifier(version=2, uri=uri),
        content_changes=[types.TextDocumentContentChangeWholeDocument(text=A1)]))
    assert await _diagnostics(client, uri) == []


def _named(symbols, name: str):
    return next(s for s in symbols if s.name == name)


async def test_document_symbols_list_c1_and_its_behaviours(client: LanguageClient):
    uri, _ = await _open(client, "symbols.spec", A1)
    symbols = await client.text_document_document_symbol_async(types.DocumentSymbolParams(
        text_document=types.TextDocumentIdentifier(uri=uri)))
    assert symbols is not None
    agent = _named(symbols, "a_1")
    c1 = _named(agent.children, "c_1")
    assert c1.kind == types.SymbolKind.Class and c1.detail == "control subsystem"
    assert c1.selection_range.start == types.Position(_line_of(A1, "control subsystem c_1 {"), 20)
    children = {s.name: s for s in c1.children}
    behaviours = [s.name for s in c1.children if s.kind == types.SymbolKind.Method]
    assert behaviours == ["position", "pb_eol_sac", "pb_eol_sac_predictive", "pb_eol_eih_predictive",
                          "pb_eol_eih", "pb_eol_eih_ff"]
    assert children["track_ball"].kind == types.SymbolKind.Event
    assert children["^{c,e}f_{1,3}"].kind == types.SymbolKind.Function
    assert "k" in [f.name for f in children["^c c_1"].children]
    assert "pose" in [s.name for s in symbols if s.kind == types.SymbolKind.Function]


async def _hover(client: LanguageClient, uri: str, pos: types.Position) -> str:
    found = await client.text_document_hover_async(types.HoverParams(text_document=types.TextDocumentIdentifier(uri=uri), position=pos))
    assert found is not None and isinstance(found.contents, types.MarkupContent)
    return found.contents.value


async def test_hover_on_an_element_a_buffer_and_an_operation(client: LanguageClient):
    uri, _ = await _open(client, "hover.spec", A1)
    element = await _hover(client, uri, _position(A1, "virtual effector e_{1,1} {", "e_{1,1}"))
    assert "**virtual effector** `e_{1,1}`" in element
    assert f"line {_line_of(A1, 'virtual effector e_{1,1} {') + 1}" in element
    buffer = await _hover(client, uri, _position(A1, "^E_O P_p = ^e_x c_{1,1,2}^i^{-1} * estimated_ball(", "^e_x c_{1,1,2}"))
    assert "**input buffer** `^e_x c_{1,1,2}` of `c_1`" in buffer and "optional[T[0 <- E_p]]" in buffer
    assert "from `^c_y e_{1,1,2}` of `e_{1,1}`" in buffer
    operation = await _hover(client, uri, _position(A1, "^C S   = segment(^C I_B)", "segment"))
    assert "operation segment(binary: binary[?, ?]) -> Segments = vision.segment" in operation
    # an operation written in c_1: its signature, where it is; its call leads to it
    written = await _hover(client, uri, _position(A1, "^E T_{d,p} = in_workspace(desired(seen_in_hand()))", "desired"))
    assert "operation desired(^E_O P_p: optional[P[E_p <- O_c]]) -> optional[T[E_p <- E_d]]" in written, written
    assert "of `c_1`" in written and "written in the spec" in written
    found = await client.text_document_definition_async(types.DefinitionParams(
        text_document=types.TextDocumentIdentifier(uri=uri),
        position=_position(A1, "^E T_{d,p} = in_workspace(desired(seen_in_hand()))", "seen_in_hand")))
    assert isinstance(found, list) and [f.range.start.line for f in found] == [_line_of(A1, "operation seen_in_hand()")]
    # a parameter read in the body leads to the parameter
    found = await client.text_document_definition_async(types.DefinitionParams(
        text_document=types.TextDocumentIdentifier(uri=uri),
        position=_position(A1, "return aligned(^E_O P_p) * ^c c_1^i.^E_O T_d^{-1}", "^E_O P_p")))
    assert isinstance(found, list) and [f.range.start.line for f in found] == [_line_of(A1, "operation desired(")]


async def test_definition_and_references_of_a_memory_field(client: LanguageClient):
    uri, _ = await _open(client, "definition.spec", A1)
    use = _position(A1, "^0_E T_d : T[0 <- E_d] = waypoint(^c c_1^i.trajectory, ^c c_1^i.k)", ".k", 0)
    use = types.Position(use.line, use.character + 1)
    found = await client.text_document_definition_async(types.DefinitionParams(text_document=types.TextDocumentIdentifier(uri=uri), position=use))
    declared = _line_of(A1, "k          : int = 0")
    assert isinstance(found, list) and [f.range.start for f in found] == [types.Position(declared, 6)]
    refs = await client.text_document_references_async(types.ReferenceParams(
        text_document=types.TextDocumentIdentifier(uri=uri), position=use,
        context=types.ReferenceContext(include_declaration=False)))
    assert refs is not None
    lines = sorted({r.range.start.line for r in refs})
    assert use.line in lines and declared not in lines
    assert _line_of(A1, "terminal: ^c c_1.k == 2") in lines  # in a behaviour's condition too
    assert _line_of(A1, "holds: 0 <= ^c c_1^{i+1}.k") in lines  # and in an invariant


async def test_completion_offers_operations_and_memory_fields(client: LanguageClient):
    uri, _ = await _open(client, "completion.spec", A1)
    anywhere = await client.text_document_completion_async(types.CompletionParams(
        text_document=types.TextDocumentIdentifier(uri=uri),
        position=_position(A1, "^C S   = segment(^C I_B)", "segment")))
    assert isinstance(anywhere, types.CompletionList)
    by_label = {i.label: i for i in anywhere.items}
    assert by_label["ball_position"].kind == types.CompletionItemKind.Function
    assert by_label["ball_position"].detail and "plane: vector[4]" in by_label["ball_position"].detail
    assert "c_1" in by_label and "pb_eol_eih" in by_label
    after_dot = _position(A1, "^C F_O = select_ball(^C F, ^r r_{1,1}^i.min_area", "min_area")
    fields = await client.text_document_completion_async(types.CompletionParams(
        text_document=types.TextDocumentIdentifier(uri=uri), position=after_dot))
    assert isinstance(fields, types.CompletionList)
    assert {"hsv_low", "min_area", "plane"} <= {i.label for i in fields.items}
    assert "pose" not in {i.label for i in fields.items}


USING = """use "../../tests/cases/files/imports/arm.spec" as arm
agent a_1 {
  real effector E_1 like arm.E_1 {}
  virtual effector e_{1,1} like arm.e_{1,1} {}
  control subsystem c_1 like arm.c_1 {
    init target = pose(0.6, 0.0, 0.5, 3.14159265, 0.0, 0.0)
  }
}
"""


async def test_a_document_that_uses_another_file_is_checked_with_it(client: LanguageClient):
    """`use` is resolved from the document's own folder; an error of an element copied from the used
    file is shown at this document's line."""
    _, found = await _open(client, "using.spec", USING)
    assert found == [], found
    wrong = USING.replace("init target = pose(0.6, 0.0, 0.5, 3.14159265, 0.0, 0.0)", "init target = 1")
    _, found = await _open(client, "using-wrong.spec", wrong)
    assert [(d.code, d.range.start.line) for d in found] == [("type", _line_of(wrong, "init target = 1"))], found


async def test_an_error_in_a_copied_element_is_shown_at_its_like_naming_the_used_file(client: LanguageClient):
    """A memory that makes the used file's functions ill-typed (v_max a vector): the error of the
    copied function is at this document's `like` line, and its message names the used file's line."""
    wrong = USING.replace("    init target = pose(0.6, 0.0, 0.5, 3.14159265, 0.0, 0.0)\n", """    memory ^c c_1 {
      target      : T[0 <- E_d] = pose(0.80, 0.00, 0.55, 3.14159265, 0.0, 0.0)
      ^E T_{d',p} : T[E_{pp} <- E_p] = pose(0, 0, 0, 0, 0, 0)
      \\lambda     : real = 40
      v_max       : vector[3] = [1, 2, 3]
    }
""")
    assert wrong != USING
    _, found = await _open(client, "using-copied.spec", wrong)
    assert found and all(d.range.start.line == _line_of(wrong, "like arm.c_1") for d in found), found
    assert all("tests/cases/files/imports/arm.spec:" in d.message and "reused here" in d.message for d in found)


async def test_the_base_of_like_in_a_used_file_leads_to_that_file(client: LanguageClient):
    """Go to definition on ``c_1`` of ``like arm.c_1``: the element in the used file, at its line."""
    uri, _ = await _open(client, "using-definition.spec", USING)
    found = await client.text_document_definition_async(types.DefinitionParams(
        text_document=types.TextDocumentIdentifier(uri=uri), position=_position(USING, "like arm.c_1", "c_1", 1)))
    used = ROOT / "tests" / "cases" / "files" / "imports" / "arm.spec"
    assert isinstance(found, list) and len(found) == 1 and found[0].uri == used.as_uri()
    assert found[0].range.start.line == _line_of(used.read_text(encoding="utf-8"), "  control subsystem c_1 {")
