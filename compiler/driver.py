"""Compile sources in memory: read -> parse -> check -> generate. Returns strings; writes nothing."""
from __future__ import annotations

import gc
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from . import model
from .check import check_spec
from .check_agents import check_agents
from .diagnostics import Diagnostic, DiagnosticSink
from .imports import Imports
from .parser import parse_source
from .source import SourceFile, Span


@dataclass(frozen=True)
class CompileResult:
    sources: dict[str, SourceFile]
    diagnostics: list[Diagnostic]
    checked: tuple[model.CheckedSpec, ...]
    modules: dict[str, str]  # module file name -> Python source

    @property
    def ok(self) -> bool:
        return not any(d.severity.value == "error" for d in self.diagnostics)


def display_name(path: Path) -> str:
    """Relative to the working directory where possible: no absolute paths in output."""
    try:
        return path.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return path.as_posix()


def read_source(path: Path, sink: DiagnosticSink) -> SourceFile | None:
    name = display_name(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        sink.report("io", Span(name, 0, 0, 0, 0), f"cannot read {name}: {exc.strerror or exc}")
        return None
    return source_of(name, data, sink)


#: how a spec read from standard input is named in diagnostics and generated modules
STDIN_NAME = "<stdin>"


def source_of(name: str, data: bytes, sink: DiagnosticSink) -> SourceFile:
    """A spec's text from its bytes (a file's, or standard input's): UTF-8, a BOM dropped; bytes
    that are not UTF-8 are an [encoding] error at their line and column."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        line_start = data.rfind(b"\n", 0, exc.start) + 1
        col = len(data[line_start:exc.start].decode("utf-8")) + 1  # in characters, as the parser counts
        sink.report("encoding", Span(name, line, col, line, col + 1),
                    f"byte 0x{data[exc.start]:02x} is not valid UTF-8", "save the file as UTF-8")
        return SourceFile(name, data.decode("utf-8", "replace"))
    if text.startswith("\ufeff"):
        text = text[1:]
    return SourceFile(name, text)


@contextmanager
def _no_cyclic_gc():
    """The trees are acyclic and short-lived: collecting cycles while building them only rescans
    them over and over (superlinear on large specs). Reference counting still frees everything."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def compile_sources(sources: list[SourceFile], generate: bool = True,
                    sink: DiagnosticSink | None = None) -> CompileResult:
    with _no_cyclic_gc():
        return _compile_sources(sources, generate, sink or DiagnosticSink())


def _compile_sources(sources: list[SourceFile], generate: bool, sink: DiagnosticSink) -> CompileResult:
    if generate:
        from .codegen import generate_module  # Jinja2 is not needed to only check
    checked: list[model.CheckedSpec] = []
    clean: list[bool] = []  # whether each checked file had no error of its own
    modules: dict[str, str] = {}
    undecodable = {d.span.file for d in sink.items if d.code == "encoding"}
    agents: dict[str, model.AgentDef] = {}  # module name -> the agent generated as it, across files
    imports = Imports(sink)  # the files they use (compiler/imports.py): read and checked once
    for src in sources:
        if src.name in undecodable:  # shown with replacement characters, but not parsed: no cascade
            continue
        before = sink.error_count()
        parsed = parse_source(src, sink)
        tree = None if parsed is None else imports.resolve(parsed)
        if tree is None:
            continue
        try:
            cs = check_spec(tree, sink)
        except RecursionError:  # defensive: a chain of constants, each nested deep in the next, gets here
            sink.report("limit", Span(src.name, 1, 1, 1, 2), "the specification is nested too deeply to check",
                        "name intermediate values; define types and constants directly")
            continue
        checked.append(cs)
        clean.append(sink.error_count() == before)
    before = sink.error_count()
    check_agents([a for cs in checked for a in cs.agents], sink)  # the links between agents, over the unit
    if generate and sink.error_count() == before:
        for cs, ok in zip(checked, clean):
            if not ok:
                continue
            for agent in cs.agents:
                first = agents.setdefault(f"{agent.slot}.py", agent)
                if first is not agent:  # in another file: one module would silently replace the other
                    sink.report("duplicate", agent.span, f"agent {agent.symbol} and agent {first.symbol} "
                                f"would both be generated as {agent.slot}.py",
                                f"the other is declared at {first.span}; number the agents apart")
                    continue
                try:
                    modules[f"{agent.slot}.py"] = generate_module(cs, agent)
                except RecursionError:  # defensive, as above
                    sink.report("limit", Span(cs.source, 1, 1, 1, 2), "the specification is nested too deeply "
                                "to generate", "name intermediate values; define types and constants directly")
    shown = {s.name: s for s in sources}
    for name, used in imports.sources.items():  # the used files: their lines shown under their diagnostics
        shown.setdefault(name, used)
    return CompileResult(shown, sink.sorted(), tuple(checked), modules)


def compile_paths(paths: list[Path], generate: bool = True, stdin: bytes | None = None) -> CompileResult:
    """Compile the files ``paths`` together, and ``stdin`` (a spec's bytes, read from standard
    input: named <stdin>) first when given."""
    sink = DiagnosticSink()
    sources = [source_of(STDIN_NAME, stdin, sink)] if stdin is not None else []
    sources += [s for s in (read_source(p, sink) for p in paths) if s is not None]
    return compile_sources(sources, generate, sink)
