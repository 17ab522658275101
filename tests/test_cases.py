"""Diagnostics of malformed and ill-typed specs, as data-driven cases (tests/cases/, see its README.md).

One test per case: it is compiled through the driver and the diagnostics reported must be exactly
the ones its markers (``% E: [frame]``) name, line by line. The dozen files of tests/cases/files/
that have a ``.out`` (and some a ``.json``) beside them are full-render goldens of the renderer:
``pytest --update-golden`` rewrites those.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from casefile import (
    CASES_DIR,
    FILES_DIR,
    Case,
    CaseFormatError,
    Expected,
    all_cases,
    compare,
    compile_case,
    expected_of,
    failure_message,
    load_test_file,
    parse_markers,
    prelude_text,
    rewrite_markers,
)
from conftest import ROOT, check_golden

from easpec.compiler.cli import main
from easpec.compiler.diagnostics import CODES, Severity, render_json, render_text
from easpec.compiler.driver import compile_paths, compile_sources
from easpec.compiler.source import SourceFile

CASES = all_cases()
PRELUDE = prelude_text()
GOLDENS = sorted(FILES_DIR.glob("*.out"))
JSON_GOLDENS = sorted(FILES_DIR.glob("*.json"))

#: Codes no case can carry, with the test that exercises each instead.
EXERCISED_ELSEWHERE = {
    "io": "test_unreadable_file",  # a file that cannot be read has no lines to write a marker on
}

_HEADER = re.compile(r"^(?P<file>[^\s:][^:]*):(?P<line>\d+):(?P<col>\d+): (?P<sev>error|warning): .*  \[(?P<code>[a-z-]+)\]$")
_CARET = re.compile(r"^    *\^~*$")
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def _param(case: Case):
    marks = [pytest.mark.xfail(reason=case.xfail, strict=True)] if case.xfail else []
    return pytest.param(case, id=case.name, marks=marks)


@pytest.mark.parametrize("case", [_param(c) for c in CASES])
def test_case(case: Case, in_root, update_golden):
    result, reported = compile_case(case, PRELUDE)
    expected = expected_of(case, result)  # with the markers of the files it uses
    missing, unexpected = compare(expected, reported)
    if update_golden and (missing or unexpected) and not case.xfail:
        rewrite_markers(case, missing, unexpected)
        return
    assert not missing and not unexpected, failure_message(case, expected, reported, missing, unexpected)
    assert result.ok == all(e.severity is Severity.WARNING for e in expected)
    for d in result.diagnostics:  # every diagnostic points into the text it is about
        assert d.span.line >= 1 and d.span.column >= 1, d
        if case.file_based:
            assert d.span.file == case.path.relative_to(ROOT).as_posix()


def test_the_cases_are_all_there():
    names = [c.name for c in CASES]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
    assert len(CASES) >= 140, "the corpus of tests/bad_specs/ had 143 cases"
    # a no-prelude case with no marker of its own uses files (`use`) that hold its markers, or none
    assert all(c.file_based or c.prelude or c.expected or re.search(r"^use ", c.text, re.M) for c in CASES)
    assert {c.path.name for c in CASES if not c.file_based} >= {"parse.test", "check-frames.test"}


def test_every_code_is_exercised():
    exercised = {e.code for c in CASES if not c.xfail for e in c.expected}
    missing = set(CODES) - exercised - set(EXERCISED_ELSEWHERE)
    assert not missing, f"codes with no case in tests/cases: {sorted(missing)}"
    assert not set(EXERCISED_ELSEWHERE) & exercised, "a code listed as exercised elsewhere has a case now"
    assert all(callable(globals().get(test)) for test in EXERCISED_ELSEWHERE.values())


def test_the_prelude_is_clean():
    assert compile_paths([CASES_DIR / "prelude.spec"], generate=False).diagnostics == []


# ---- the format itself: a marker that does not hold must fail --------------------------------

def test_markers_are_read_with_offset_column_and_substring():
    lines = ["x  % E: [frame]", "y  % W: [unconnected]  % E@-1:12: [type] got real", "% xfail: a known bug"]
    expected, xfail = parse_markers(lines, 10)
    assert expected == (Expected(10, Severity.ERROR, "frame"),
                        Expected(11, Severity.WARNING, "unconnected"),
                        Expected(10, Severity.ERROR, "type", 12, "got real"))
    assert xfail == "a known bug"


@pytest.mark.parametrize("marker, problem", [("% E: [no-such-code]", "unknown error code"),
                                             ("% W: [frame]", "is a error"),
                                             ("% E: [unconnected]", "is a warning")])
def test_a_wrong_marker_is_a_format_error(marker: str, problem: str):
    with pytest.raises(CaseFormatError, match=problem):
        parse_markers([marker], 1)


def test_a_marker_outside_its_case_is_a_format_error(tmp_path):
    path = tmp_path / "x.test"
    path.write_text("[case a]\n% E@+5: [frame]\n\n[case b]\n", encoding="utf-8")
    with pytest.raises(CaseFormatError, match="outside its case"):
        load_test_file(path)


def test_a_case_whose_markers_do_not_hold_fails(tmp_path, in_root):
    [good] = [c for c in CASES if c.name == "misframed_composition"]
    wrong = good.text.replace("% E: [frame]", "% E: [type]")
    path = tmp_path / "wrong.test"
    path.write_text("[case wrong]\n" + wrong, encoding="utf-8")
    [case] = load_test_file(path)
    _, reported = compile_case(case, PRELUDE)
    missing, unexpected = compare(case.expected, reported)
    assert [e.code for e in missing] == ["type"] and [d.code for d in unexpected] == ["frame"]
    message = failure_message(case, case.expected, reported, missing, unexpected)
    assert "missing:" in message and "unexpected:" in message and "[frame] cannot compose" in message
    # one marker line too high, a wrong column or substring: missing as well
    for marker in ("% E@-1: [frame]", "% E:3: [frame]", "% E: [frame] no such words"):
        path.write_text("[case wrong]\n" + good.text.replace("% E: [frame]", marker), encoding="utf-8")
        [case] = load_test_file(path)
        assert compare(case.expected, compile_case(case, PRELUDE)[1])[0], marker


def test_update_golden_rewrites_the_markers(tmp_path, in_root):
    [good] = [c for c in CASES if c.name == "misframed_composition"]
    path = tmp_path / "wrong.test"
    text = "-- head\n\n[case wrong]\n" + good.text.replace("% E: [frame]", "% E: [type] got real") + "\n[case next]\n"
    path.write_text(text, encoding="utf-8")
    [case, _] = load_test_file(path)
    rewrite_markers(case, *compare(case.expected, compile_case(case, PRELUDE)[1]))
    assert path.read_text(encoding="utf-8") == text.replace("% E: [type] got real", "% E: [frame]")
    [case, _] = load_test_file(path)
    assert compare(case.expected, compile_case(case, PRELUDE)[1]) == ([], [])


# ---- the renderer: full-render goldens ---------------------------------------------------------

@pytest.mark.parametrize("golden", GOLDENS, ids=lambda p: p.stem)
def test_render_text(golden: Path, in_root, update_golden):
    spec = golden.with_suffix(".spec")
    result = compile_paths([spec.relative_to(ROOT)])
    text = render_text(result.diagnostics, result.sources)
    check_golden(golden, text, update_golden)
    lines = text.splitlines()  # every diagnostic is shown with its source line and a marker under it
    headers = [i for i, ln in enumerate(lines) if _HEADER.match(ln)]
    assert len(headers) == len(result.diagnostics)
    for i in headers:
        assert i + 2 < len(lines) and _CARET.match(lines[i + 2]), f"no marker under {lines[i]!r}"


@pytest.mark.parametrize("golden", JSON_GOLDENS, ids=lambda p: p.stem)
def test_render_json(golden: Path, in_root, update_golden):
    result = compile_paths([golden.with_suffix(".spec").relative_to(ROOT)])
    check_golden(golden, render_json(result.diagnostics), update_golden)


@pytest.mark.parametrize("golden", GOLDENS, ids=lambda p: p.stem)
def test_cli_exit_status_and_output(golden: Path, in_root, capsys):
    spec = golden.with_suffix(".spec")
    status = main(["--check", spec.relative_to(ROOT).as_posix()])
    out, err = capsys.readouterr()
    only_warnings = all(e.severity is Severity.WARNING for e in parse_markers(
        spec.read_bytes().decode("utf-8", "replace").split("\n"), 1)[0])
    assert status == (0 if only_warnings else 1)
    assert out == golden.read_text(encoding="utf-8")
    assert "Traceback" not in out + err


@pytest.mark.parametrize("separator", ["\r", "\u2028", "\x1b"])
def test_messages_quote_spec_text_without_control_characters(separator: str):
    source = SourceFile("x.spec", f"constant \\Theta_{{a{separator}b}} : real = 1\n")
    result = compile_sources([source], generate=False)
    [d] = result.diagnostics
    assert d.code == "symbol"
    text = render_text(result.diagnostics, result.sources)
    assert not _CONTROL.search(text.replace("\n", "")), repr(text)


def test_cli_on_the_whole_folder(in_root, capsys):
    files = sorted(FILES_DIR.rglob("*.spec"))  # the folders of files that cases use, too
    status = main(["--check", "--diagnostics-format", "json", FILES_DIR.relative_to(ROOT).as_posix()])
    out, _ = capsys.readouterr()
    assert status == 1
    document = json.loads(out)
    assert document["version"] == 1 and document["tool"] == "spec-compile"
    items = document["diagnostics"]
    assert {i["file"] for i in items} <= {p.relative_to(ROOT).as_posix() for p in files}
    assert all(i["line"] >= 1 and i["code"] in CODES for i in items)
    # each file reports what it reports alone: files are checked one by one
    assert len(items) == sum(len(compile_paths([p.relative_to(ROOT)]).diagnostics) for p in files)


# ---- faults that no case file can hold --------------------------------------------------------

def test_unreadable_file(in_root):
    result = compile_paths([Path("tests/cases/files/no_such_file.spec")])
    [d] = result.diagnostics
    assert d.code == "io" and not result.ok
    assert d.span.line == 0  # nothing to point at: the report is the header line alone
    text = render_text(result.diagnostics, result.sources)
    assert text.startswith("tests/cases/files/no_such_file.spec:0:0: error: cannot read")
    assert len(text.splitlines()) == 1


def test_one_agent_in_two_files(tmp_path, monkeypatch):
    """Files are checked one by one, but their modules share a folder: generating both would let one
    replace the other (``--check`` alone writes nothing and reports nothing)."""
    monkeypatch.chdir(tmp_path)
    for name in ("x.spec", "y.spec"):
        (tmp_path / name).write_bytes((ROOT / "spec" / "a1.spec").read_bytes())
    result = compile_paths([Path("x.spec"), Path("y.spec")])
    [d] = result.diagnostics
    assert (d.code, d.span.file) == ("duplicate", "y.spec") and not result.ok
    assert d.message == "agent a_1 and agent a_1 would both be generated as a_1.py"
    assert d.hint.startswith("the other is declared at x.spec:")
    assert compile_paths([Path("x.spec"), Path("y.spec")], generate=False).diagnostics == []


def test_ten_megabyte_file(tmp_path, monkeypatch):
    """Written here rather than kept: 10 MB of test data."""
    monkeypatch.chdir(tmp_path)
    a1 = (ROOT / "spec" / "a1.spec").read_text(encoding="utf-8")
    filler = "% " + "x" * 97 + "\n"
    path = tmp_path / "huge.spec"
    path.write_text(a1 + filler * (10 * 1024 * 1024 // len(filler)), encoding="utf-8")
    assert path.stat().st_size >= 10 * 1024 * 1024
    result = compile_paths([Path("huge.spec")])
    text = render_text(result.diagnostics, result.sources)
    [d] = result.diagnostics
    assert d.code == "limit" and (d.span.line, d.span.column) == (1, 1)
    assert text.splitlines()[0] == "huge.spec:1:1: error: spec file is larger than 4 MiB  [limit]"
    assert _CARET.match(text.splitlines()[2])
