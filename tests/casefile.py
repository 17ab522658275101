"""Data-driven diagnostic cases, after mypy's test-data: the format is in tests/cases/README.md.

A case is a spec fragment with the diagnostics it must produce written as comments on the
offending lines (``% E: [frame]``). Codes and lines are the contract, not the wording: a marker
may pin a message substring, but none has to. This module reads the case files, compiles each
case through ``easpec.compiler.driver`` and compares what is reported with what is marked.
"""
from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

from easpec.compiler.diagnostics import CODES, Severity
from easpec.compiler.driver import CompileResult, compile_paths, compile_sources
from easpec.compiler.source import SourceFile
from easpec.compiler.timing import timing_of

CASES_DIR = Path(__file__).resolve().parent / "cases"
PRELUDE = CASES_DIR / "prelude.spec"
FILES_DIR = CASES_DIR / "files"

_HEADER = re.compile(r"\[case (?P<name>[a-z0-9_]+)(?P<no_prelude> no-prelude)?(?P<timing> timing)?\]")
_MARKER = re.compile(r"%\s*(?P<sev>[EW])(?:@(?P<offset>[+-]\d+))?(?::(?P<column>\d+))?:\s*"
                     r"\[(?P<code>[a-z0-9-]+)\](?P<substring>[^%]*)")
_XFAIL = re.compile(r"%\s*xfail:\s*(?P<reason>.+?)\s*$")
_SEVERITY = {"E": Severity.ERROR, "W": Severity.WARNING}


class CaseFormatError(ValueError):
    """A case file that does not follow the format: a mistake in the test data, not in the compiler."""


@dataclass(frozen=True)
class Expected:
    """One marker: a diagnostic of ``code`` at ``line`` of the case file (and ``column``, if given)."""

    line: int
    severity: Severity
    code: str
    column: int | None = None
    substring: str | None = None
    written: tuple[int, str] = field(default=(0, ""), compare=False)  # (line it is written on, its text)
    file: str = ""  # a file the case uses (`use`), where the marker is written; "" the case itself

    def matches(self, d: Reported) -> bool:
        return ((d.file, d.line, d.severity, d.code) == (self.file, self.line, self.severity, self.code)
                and self.column in (None, d.column)
                and (self.substring is None or self.substring in d.message))

    def __str__(self) -> str:
        col = f":{self.column}" if self.column is not None else ""
        sub = f" {self.substring!r}" if self.substring else ""
        where = f"{self.file}:" if self.file else "line "
        return f"{where}{self.line}{col}: {self.severity.value} [{self.code}]{sub}"


@dataclass(frozen=True)
class Reported:
    """A diagnostic as the compiler reported it, with its line moved into case-file coordinates."""

    line: int
    column: int
    severity: Severity
    code: str
    message: str
    in_prelude: bool = False
    file: str = ""  # a file the case uses, for a diagnostic in it; "" the case itself

    def __str__(self) -> str:
        where = f"prelude line {self.line}" if self.in_prelude else f"{self.file}:{self.line}" if self.file \
            else f"line {self.line}"
        return f"{where}:{self.column}: {self.severity.value} [{self.code}] {self.message}"


@dataclass(frozen=True)
class Case:
    name: str
    path: Path          # the .test file holding it, or the file-based case itself
    first_line: int     # line of ``path`` where the spec text starts
    text: str           # the spec text (for a file-based case, as read with bad bytes replaced)
    expected: tuple[Expected, ...]
    prelude: bool
    xfail: str | None = None
    timing: bool = False  # compiled as ``spec-compile --timing`` checks: with the timing warnings

    @property
    def file_based(self) -> bool:
        return self.path.suffix == ".spec"

    @property
    def location(self) -> str:
        root = CASES_DIR.parent.parent
        shown = self.path.relative_to(root) if self.path.is_relative_to(root) else self.path
        return f"{shown.as_posix()}:{self.first_line}"


def parse_markers(lines: Iterable[str], first_line: int) -> tuple[tuple[Expected, ...], str | None]:
    """The expectations written on ``lines`` (numbered from ``first_line``) and an xfail reason."""
    expected: list[Expected] = []
    xfail = None
    for number, line in enumerate(lines, first_line):
        if (m := _XFAIL.search(line)) is not None:
            xfail = m["reason"]
        for m in _MARKER.finditer(line):
            code, severity = m["code"], _SEVERITY[m["sev"]]
            if code not in CODES:
                raise CaseFormatError(f"line {number}: unknown error code [{code}]")
            if CODES[code].severity is not severity:
                raise CaseFormatError(f"line {number}: [{code}] is a {CODES[code].severity.value}, "
                                      f"mark it {'E' if CODES[code].severity is Severity.ERROR else 'W'}")
            substring = m["substring"].strip() or None
            expected.append(Expected(number + int(m["offset"] or 0), severity, code,
                                     int(m["column"]) if m["column"] else None, substring, (number, m[0])))
    return tuple(expected), xfail


def _check_in_range(path: Path, expected: Iterable[Expected], first: int, last: int) -> None:
    for e in expected:
        if not first <= e.line <= last:
            raise CaseFormatError(f"{path.name}: a marker points at line {e.line}, outside its case "
                                  f"(lines {first}-{last})")


def load_test_file(path: Path) -> list[Case]:
    """The cases of one ``.test`` file: ``[case name]`` headers, each followed by its spec text."""
    lines = path.read_text(encoding="utf-8").split("\n")
    starts = [(i, m) for i, line in enumerate(lines) if (m := _HEADER.fullmatch(line))]
    if not starts:
        raise CaseFormatError(f"{path.name}: no [case name] header")
    stray = [i + 1 for i, line in enumerate(lines) if line.startswith("[case") and not _HEADER.fullmatch(line)]
    if stray:
        raise CaseFormatError(f"{path.name}:{stray[0]}: malformed header, write [case name], "
                              "[case name no-prelude] or [case name timing]")
    cases = []
    for k, (i, m) in enumerate(starts):
        end = starts[k + 1][0] if k + 1 < len(starts) else len(lines)
        body = lines[i + 1:end]
        while body and not body[-1].strip():  # the blank lines between cases are no part of either
            body.pop()
        expected, xfail = parse_markers(body, i + 2)
        _check_in_range(path, expected, i + 2, i + 1 + len(body))
        cases.append(Case(m["name"], path, i + 2, "\n".join(body) + "\n", expected,
                          prelude=not m["no_prelude"], xfail=xfail, timing=bool(m["timing"])))
    return cases


def load_file_case(path: Path) -> Case:
    """A case that must be a whole file of its own (bytes, line ends, size): markers in the file."""
    text = path.read_bytes().decode("utf-8", "replace").removeprefix("\ufeff")
    lines = [ln.removesuffix("\r") for ln in text.split("\n")]
    expected, xfail = parse_markers(lines, 1)
    _check_in_range(path, expected, 1, len(lines))
    return Case(path.stem, path, 1, text, expected, prelude=False, xfail=xfail)


def all_cases() -> list[Case]:
    cases = [c for p in sorted(CASES_DIR.glob("*.test")) for c in load_test_file(p)]
    cases += [load_file_case(p) for p in sorted(FILES_DIR.glob("*.spec"))]
    return cases


def prelude_text() -> str:
    return PRELUDE.read_text(encoding="utf-8")


def compile_case(case: Case, prelude: str, generate: bool = True) -> tuple[CompileResult, list[Reported]]:
    """Compile through the driver; a file-based case by its path (run from the repository root)."""
    if case.file_based:
        result = compile_paths([case.path.relative_to(CASES_DIR.parent.parent)], generate)
        offset, prelude_lines = 0, 0
    else:
        head = prelude if case.prelude else ""
        prelude_lines = head.count("\n")
        offset = case.first_line - 1 - prelude_lines
        result = compile_sources([SourceFile(f"{case.name}.spec", head + case.text)], generate)
    if case.timing:
        _, diagnostics = timing_of(result)
        result = CompileResult(result.sources, diagnostics, result.checked, result.modules)
    reported = []
    own = case.path.relative_to(CASES_DIR.parent.parent).as_posix() if case.file_based else f"{case.name}.spec"
    for d in result.diagnostics:
        if d.span.file != own:  # in a file the case uses: at that file's line
            reported.append(Reported(d.span.line, d.span.column, d.severity, d.code, d.message, file=d.span.file))
            continue
        in_prelude = d.span.line <= prelude_lines
        reported.append(Reported(d.span.line if in_prelude else d.span.line + offset, d.span.column,
                                 d.severity, d.code, d.message, in_prelude))
    return result, reported


def expected_of(case: Case, result: CompileResult) -> tuple[Expected, ...]:
    """The case's markers and those of the files it uses (``use``), which every case that uses
    such a file expects: a file with markers is used by one case."""
    own = case.path.relative_to(CASES_DIR.parent.parent).as_posix() if case.file_based else f"{case.name}.spec"
    used = []
    for name, source in result.sources.items():
        if name != own:
            marks, _ = parse_markers(source.text.split("\n"), 1)
            used += [replace(e, file=name) for e in marks]
    return case.expected + tuple(used)


def compare(expected: Iterable[Expected], reported: Iterable[Reported]) -> tuple[list[Expected], list[Reported]]:
    """What was expected but not reported, and what was reported but not expected (as multisets:
    two markers for two diagnostics of one code on one line). The most specific markers pick first."""
    left = list(reported)
    missing = []
    for e in sorted(expected, key=lambda e: (e.column is None, e.substring is None)):
        match = next((d for d in left if e.matches(d)), None)
        if match is None:
            missing.append(e)
        else:
            left.remove(match)
    return missing, left


def failure_message(case: Case, expected: Iterable[Expected], reported: Iterable[Reported],
                    missing: list[Expected], unexpected: list[Reported]) -> str:
    out = [f"case {case.name} ({case.location}): the diagnostics differ from the markers", "expected:"]
    out += [f"  {e}" for e in sorted(expected, key=lambda e: e.line)] or ["  (none)"]
    out.append("reported:")
    out += [f"  {d}" for d in reported] or ["  (none)"]
    if missing:
        out += ["missing:"] + [f"  {e}" for e in missing]
    if unexpected:
        out += ["unexpected:"] + [f"  {d}" for d in unexpected]
    lines = case.text.split("\n")
    shown = sorted({e.line for e in missing if not e.file}
                   | {d.line for d in unexpected if not d.in_prelude and not d.file})
    out += [f"{n:5} | {lines[n - case.first_line]}" for n in shown if 0 <= n - case.first_line < len(lines)]
    return "\n".join(out)


def rewrite_markers(case: Case, missing: list[Expected], unexpected: list[Reported]) -> None:
    """``--update-golden`` for a case of a ``.test`` file: drop the markers that did not match and
    mark what was reported instead, on its own line; matched markers stay as written. No line is
    added or removed, so the other cases of the file keep their lines. Review the diff."""
    if case.file_based or any(d.in_prelude or d.file for d in unexpected) or any(e.file for e in missing):
        raise CaseFormatError(f"{case.location}: cannot be rewritten (a file-based case, or a report "
                              "in the prelude): edit it by hand")
    lines = case.path.read_text(encoding="utf-8").split("\n")
    for e in missing:
        number, text = e.written
        lines[number - 1] = lines[number - 1].replace(text, "", 1).rstrip()
    for d in unexpected:
        sev = "E" if d.severity is Severity.ERROR else "W"
        lines[d.line - 1] = f"{lines[d.line - 1].rstrip()}  % {sev}: [{d.code}]"
    case.path.write_text("\n".join(lines), encoding="utf-8")
