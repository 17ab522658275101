"""Error codes and diagnostics, reported mypy-style.

``file:line:col: error: message  [code]`` then the source line, a ``^~~~`` marker under the
offending text and a ``hint:`` line. Every rule of the checker has one code in :data:`CODES`;
the JSON form carries the same fields for editors and other tools: a versioned document
(:data:`DIAGNOSTICS_SCHEMA_VERSION`) whose JSON Schema ships with the package
(:data:`DIAGNOSTICS_SCHEMA_PATH`, :func:`diagnostics_schema`; docs/usage.md, "Diagnostics as JSON").
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Iterable

from . import __version__
from .source import SourceFile, Span


class Severity(str, Enum):
    ERROR = "error"
    WARNING = "warning"


@dataclass(frozen=True)
class ErrorCode:
    code: str
    severity: Severity
    summary: str


def _registry(*codes: ErrorCode) -> dict[str, ErrorCode]:
    return {c.code: c for c in codes}


E, W = Severity.ERROR, Severity.WARNING

#: Every diagnostic the compiler can emit, by code. docs/language.md lists them too.
CODES: dict[str, ErrorCode] = _registry(
    ErrorCode("syntax", E, "the text does not follow the grammar"),
    ErrorCode("encoding", E, "the file is not valid UTF-8 text"),
    ErrorCode("io", E, "the file cannot be read"),
    ErrorCode("import", E, "a file named by `use` cannot be read, or has errors of its own"),
    ErrorCode("symbol", E, "an indexed symbol is malformed"),
    ErrorCode("undefined", E, "a name is used but never declared"),
    ErrorCode("duplicate", E, "a name is declared twice"),
    ErrorCode("index-arity", E, "a symbol has the wrong number of right-subscript indices"),
    ErrorCode("index-mismatch", E, "a symbol's indices do not match the element it belongs to"),
    ErrorCode("element-kind", E, "a declaration is not allowed in this kind of element"),
    ErrorCode("buffer-name", E, "a buffer's notation does not match its direction or peer"),
    ErrorCode("link-missing", E, "a consumer buffer has no producer"),
    ErrorCode("link-type", E, "a producer and its consumer buffer have different types"),
    ErrorCode("function-kind", E, "a transition function writes outside what its kind allows"),
    ErrorCode("read-output", E, "a function reads an output buffer"),
    ErrorCode("write-input", E, "a function writes an input buffer"),
    ErrorCode("foreign-buffer", E, "a function touches a buffer or memory of another element"),
    ErrorCode("instant", E, "a read of instant i+1, or a write not at instant i+1"),
    ErrorCode("multiple-writers", E, "an output buffer or memory field is written twice in one behaviour"),
    ErrorCode("not-written", E, "an output buffer is written by no function of a behaviour"),
    ErrorCode("type", E, "an expression has the wrong type"),
    ErrorCode("frame", E, "transformations composed or used with mismatched frames"),
    ErrorCode("frame-cast", E, "an operation converts between frame-typed values and untyped coordinates"),
    ErrorCode("call", E, "an operation is called with the wrong arguments"),
    ErrorCode("operation", E, "an operation written in the spec writes, or reads what it may not"),
    ErrorCode("library", E, "an operation is bound to a module the spec does not import"),
    ErrorCode("binding", E, "an operation's Python function does not exist or takes other parameters"),
    ErrorCode("behaviour", E, "a behaviour is malformed"),
    ErrorCode("condition", E, "a condition of a behaviour or task is not a bool"),
    ErrorCode("invariant", E, "an invariant (or its assumption) that is not a bool, or a malformed invariant block"),
    ErrorCode("task", E, "a task names a behaviour or condition that does not exist, or leaves a final state"),
    ErrorCode("period", E, "an element's period is missing or invalid"),
    ErrorCode("like", E, "an element cannot be derived from the one it is like"),
    ErrorCode("freshness", E, "a data age limit on a buffer that cannot take it"),
    ErrorCode("time", E, "new, age, origin or at applied to what is not an input buffer with what it needs"),
    ErrorCode("cycle", E, "declarations depend on each other in a cycle"),
    ErrorCode("limit", E, "the input exceeds a size limit of the compiler"),
    ErrorCode("unconnected", W, "a producer buffer has no consumer"),
    ErrorCode("confusable", W, "two names differ only in letters that look the same (a Greek omicron and a Latin o)"),
    ErrorCode("unused-memory", W, "a memory field is never read"),
    ErrorCode("unused-value", W, "a named intermediate value is never used"),
    ErrorCode("unreachable", W, "a state of a task cannot be reached from its initial state"),
    ErrorCode("no-exit", W, "a state of a task that is not final has no transition out of it"),
    ErrorCode("guard-overlap", W, "two transitions out of one state may both hold: the first written wins"),
    ErrorCode("guard-never", W, "a transition's condition can never hold"),
    ErrorCode("guard-always", W, "a transition's condition always holds"),
    ErrorCode("age-limit", W, "a data age limit that no value can meet (spec-compile --timing)"),
    ErrorCode("oversampling", W, "a consumer reads each value of its producer many times (spec-compile --timing)"),
)


@dataclass(frozen=True)
class Diagnostic:
    code: str
    message: str
    span: Span
    hint: str = ""

    @property
    def severity(self) -> Severity:
        return CODES[self.code].severity

    def sort_key(self) -> tuple:
        return (self.span.file, self.span.line, self.span.column, self.code, self.message)


@dataclass
class DiagnosticSink:
    """Collects diagnostics across passes so that one run reports many errors."""

    items: list[Diagnostic] = field(default_factory=list)

    def report(self, code: str, span: Span, message: str, hint: str = "") -> None:
        if code not in CODES:  # a compiler bug, not a user error
            raise KeyError(f"unregistered error code {code!r}")
        self.items.append(Diagnostic(code, message, span, hint))

    def error_count(self) -> int:
        return sum(1 for d in self.items if d.severity is Severity.ERROR)

    def has_errors(self) -> bool:
        return self.error_count() > 0

    def sorted(self) -> list[Diagnostic]:
        seen: set[Diagnostic] = set()
        out = []
        for d in sorted(self.items, key=Diagnostic.sort_key):
            if d not in seen:
                seen.add(d)
                out.append(d)
        return out


_LONG_WORD = re.compile(r"\S{161,}")
#: control characters (and line separators) in a source line would move the terminal's cursor
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def _clip(text: str) -> str:
    """Messages quote names: a name of thousands of characters is shown by its ends, and a
    control character in it (a raw CR would move the cursor back over file:line:col) as an escape."""
    text = _CONTROL.sub(lambda m: m[0].encode("unicode_escape").decode("ascii"), text)
    return _LONG_WORD.sub(lambda m: f"{m[0][:80]}...{m[0][-60:]}", text)


def render_text(diagnostics: Iterable[Diagnostic], sources: dict[str, SourceFile]) -> str:
    out: list[str] = []
    for d in diagnostics:
        s = d.span
        out.append(f"{s.file}:{s.line}:{s.column}: {d.severity.value}: {_clip(d.message)}  [{d.code}]")
        src = sources.get(s.file)
        if src is not None and s.line > 0:
            line = _CONTROL.sub(" ", src.line(s.line))  # one column each, as the parser counts
            if len(line) > 200:  # keep huge lines readable: show a window around the column
                start = max(0, s.column - 80)
                line, col = line[start:start + 160], s.column - start
            else:
                col = s.column
            out.append(f"    {line}")
            width = (s.end_column - s.column) if s.end_line == s.line else len(line) - col + 1
            width = max(1, min(width, len(line) - col + 1 if len(line) >= col else 1))
            out.append("    " + " " * (col - 1) + "^" + "~" * (width - 1))
        if d.hint:
            out.append(f"    hint: {_clip(d.hint)}")
    return "\n".join(out) + ("\n" if out else "")


#: The version of the JSON diagnostics document (``"version"``): a new one when a field changes
#: meaning or goes away; fields may be added within a version (readers ignore what they do not know).
DIAGNOSTICS_SCHEMA_VERSION = 1
#: The JSON Schema (draft 2020-12) of that document, shipped with the package.
DIAGNOSTICS_SCHEMA_PATH: Path = Path(__file__).resolve().with_name("schemas") / "diagnostics.schema.json"


def diagnostics_schema() -> dict[str, Any]:
    """The JSON Schema of :func:`render_json`'s document (``DIAGNOSTICS_SCHEMA_PATH``), parsed."""
    schema: dict[str, Any] = json.loads(DIAGNOSTICS_SCHEMA_PATH.read_text(encoding="utf-8"))
    return schema


def _location(span: Span) -> dict[str, Any]:
    return {"file": span.file, "line": span.line, "column": span.column,
            "end_line": span.end_line, "end_column": span.end_column}


def _via(span: Span) -> list[dict[str, Any]]:
    """Where text written once is reused (``like``), innermost first."""
    out = []
    site = span.via
    while site is not None:
        out.append(_location(site))
        site = site.via
    return out


def diagnostics_document(diagnostics: Iterable[Diagnostic], tool: str = "spec-compile",
                         tool_version: str = __version__) -> dict[str, Any]:
    """The diagnostics as the versioned JSON document (docs/usage.md, "Diagnostics as JSON"):
    lines and columns 1-based, columns in Unicode code points, an end one past the last
    character; 0 for no position (a file that cannot be read)."""
    items = [
        {
            **_location(d.span),
            "severity": d.severity.value,
            "code": d.code,
            "message": d.message,
            "hint": d.hint,
            "via": _via(d.span),
        }
        for d in diagnostics
    ]
    return {"version": DIAGNOSTICS_SCHEMA_VERSION, "tool": tool, "tool_version": tool_version,
            "position_base": 1, "columns": "unicode code points", "end": "exclusive",
            "diagnostics": items}


def render_json(diagnostics: Iterable[Diagnostic], tool: str = "spec-compile",
                tool_version: str = __version__) -> str:
    """:func:`diagnostics_document` as JSON text (``spec-compile --diagnostics-format json``)."""
    return json.dumps(diagnostics_document(diagnostics, tool, tool_version), indent=2) + "\n"


#: the SARIF version written (OASIS SARIF 2.1.0), and its schema
SARIF_VERSION = "2.1.0"
SARIF_SCHEMA = "https://json.schemastore.org/sarif-2.1.0.json"


def render_sarif(diagnostics: Iterable[Diagnostic], tool: str, version: str) -> str:
    """The diagnostics as a SARIF 2.1.0 log (code-scanning services, editors): the tool with one
    rule per error code of the registry, one result per diagnostic with its region. Columns count
    characters (Unicode code points), as the compiler does: said in the run's ``columnKind``."""
    codes = list(CODES)
    rules = [{"id": code, "shortDescription": {"text": CODES[code].summary},
              "defaultConfiguration": {"level": "error" if CODES[code].severity is Severity.ERROR else "warning"}}
             for code in codes]
    results = []
    for d in diagnostics:
        text = d.message + (f" (hint: {d.hint})" if d.hint else "")
        region = {"startLine": max(d.span.line, 1), "startColumn": max(d.span.column, 1),
                  "endLine": max(d.span.end_line, d.span.line, 1), "endColumn": max(d.span.end_column, 1)}
        results.append({"ruleId": d.code, "ruleIndex": codes.index(d.code),
                        "level": "error" if d.severity is Severity.ERROR else "warning",
                        "message": {"text": text},
                        "locations": [{"physicalLocation": {"artifactLocation": {"uri": d.span.file},
                                                            "region": region}}]})
    log = {"version": SARIF_VERSION, "$schema": SARIF_SCHEMA, "runs": [{
        "tool": {"driver": {"name": tool, "version": version, "rules": rules}},
        "columnKind": "unicodeCodePoints", "results": results}]}
    return json.dumps(log, indent=2) + "\n"


def summary_line(diagnostics: list[Diagnostic], files: int) -> str:
    errors = sum(1 for d in diagnostics if d.severity is Severity.ERROR)
    warnings = len(diagnostics) - errors
    if not diagnostics:
        return f"Success: no issues found in {files} spec file{'s' if files != 1 else ''}"
    return (f"Found {errors} error{'s' if errors != 1 else ''} and {warnings} "
            f"warning{'s' if warnings != 1 else ''} in {files} spec file{'s' if files != 1 else ''}")
