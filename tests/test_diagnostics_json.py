"""``spec-compile --diagnostics-format json``: a versioned document whose JSON Schema (draft 2020-12)
ships with the package (compiler/schemas/diagnostics.schema.json, docs/usage.md "Diagnostics as
JSON"). What the command prints validates against it, with errors, warnings, reused text and none;
the schema is a valid schema, and documents broken by hand fail it."""
from __future__ import annotations

import copy
import io
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from conftest import ROOT
from jsonschema import Draft202012Validator, ValidationError

from easpec.compiler import __version__
from easpec.compiler.cli import main as spec_compile
from easpec.compiler.diagnostics import (
    CODES,
    DIAGNOSTICS_SCHEMA_PATH,
    DIAGNOSTICS_SCHEMA_VERSION,
    diagnostics_schema,
)

#: a warning in text reused through `like`: the copy's diagnostic names the `like` as its via
LIKE_SPEC = """\
agent a_1 {
  virtual receptor r_{1,1} {
    period 40 ms
    memory ^r r_{1,1} {
      spare : real = 1
    }
  }
  virtual receptor r_{1,2} like r_{1,1} {
  }
}
"""


@pytest.fixture(scope="module")
def validator() -> Draft202012Validator:
    return Draft202012Validator(diagnostics_schema())


def _json_check(capsys, *paths: str) -> tuple[int, dict]:
    status = spec_compile(["--check", "--diagnostics-format", "json", *paths])
    return status, json.loads(capsys.readouterr().out)


def test_the_schema_is_a_draft_2020_12_schema_shipped_with_the_package():
    schema = diagnostics_schema()
    Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["properties"]["version"]["const"] == DIAGNOSTICS_SCHEMA_VERSION
    assert DIAGNOSTICS_SCHEMA_PATH.is_file() and DIAGNOSTICS_SCHEMA_PATH.parent.parent.name == "compiler"
    package_data = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    assert "schemas/*.json" in package_data["package-data"]["easpec.compiler"]  # in the wheel too


def test_every_code_of_the_registry_is_a_code_the_schema_allows(validator):
    pattern = diagnostics_schema()["$defs"]["diagnostic"]["properties"]["code"]["pattern"]
    assert all(re.fullmatch(pattern, code) for code in CODES)


def test_a_spec_with_errors(capsys, in_root, validator):
    status, document = _json_check(capsys, "tests/cases/files")
    assert status == 1
    validator.validate(document)
    assert (document["version"], document["tool"], document["tool_version"]) == (1, "spec-compile", __version__)
    assert (document["position_base"], document["columns"], document["end"]) == (1, "unicode code points", "exclusive")
    severities = {d["severity"] for d in document["diagnostics"]}
    assert severities == {"error", "warning"}


def test_a_clean_spec(capsys, in_root, validator):
    status, document = _json_check(capsys, "spec/")
    assert status == 0
    validator.validate(document)
    assert document["diagnostics"] == []


def test_as_a_process_from_standard_input(in_root, validator):
    """What an editor does: run the command on the buffer's text and read its stdout."""
    proc = subprocess.run([sys.executable, "-m", "easpec.compiler.cli", "--check", "--diagnostics-format", "json", "-"],
                          input="agent a_1 {\n  oops\n}\n", capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    document = json.loads(proc.stdout)
    validator.validate(document)
    [d] = document["diagnostics"]
    assert (d["file"], d["line"], d["column"], d["code"], d["via"]) == ("<stdin>", 2, 3, "syntax", [])


def test_text_reused_through_like_names_the_like(capsys, monkeypatch, validator):
    monkeypatch.setattr("sys.stdin", io.TextIOWrapper(io.BytesIO(LIKE_SPEC.encode("utf-8"))))
    status, document = _json_check(capsys, "-")
    assert status == 0  # warnings only
    validator.validate(document)
    base, copy_ = document["diagnostics"]
    assert base["code"] == copy_["code"] == "unused-memory"
    assert (base["line"], copy_["line"]) == (5, 5) and base["via"] == []
    assert copy_["via"] == [{"file": "<stdin>", "line": 8, "column": 28, "end_line": 8, "end_column": 40}]


def test_a_file_that_cannot_be_read_has_position_0(capsys, in_root, validator, monkeypatch):
    from easpec.compiler import cli

    monkeypatch.setattr(cli, "collect_spec_files", lambda paths: ([Path("tests/cases/files/no_such_file.spec")], []))
    status, document = _json_check(capsys, "whatever.spec")
    assert status == 1
    validator.validate(document)
    [d] = document["diagnostics"]
    assert (d["code"], d["line"], d["column"]) == ("io", 0, 0)


def test_the_timing_report_writes_the_same_document_to_stderr(capsys, in_root, validator):
    assert spec_compile(["--timing", "--diagnostics-format", "json", "spec/"]) == 0
    validator.validate(json.loads(capsys.readouterr().err))


def _broken(document: dict) -> list[tuple[str, dict]]:
    def edit(how):
        d = copy.deepcopy(document)
        how(d)
        return d

    first = lambda d: d["diagnostics"][0]  # noqa: E731
    return [
        ("no version", edit(lambda d: d.pop("version"))),
        ("version 2", edit(lambda d: d.update(version=2))),
        ("a bare list, as before version 1", document["diagnostics"]),
        ("another tool", edit(lambda d: d.update(tool="mypy"))),
        ("columns in UTF-16", edit(lambda d: d.update(columns="utf-16 code units"))),
        ("a line as a string", edit(lambda d: first(d).update(line="2"))),
        ("a negative column", edit(lambda d: first(d).update(column=-1))),
        ("an unknown severity", edit(lambda d: first(d).update(severity="fatal"))),
        ("a code in capitals", edit(lambda d: first(d).update(code="Syntax"))),
        ("no message", edit(lambda d: first(d).pop("message"))),
        ("a hint of null", edit(lambda d: first(d).update(hint=None))),
        ("a field nobody documented", edit(lambda d: first(d).update(fix="remove it"))),
        ("a via without its line", edit(lambda d: first(d).update(via=[{"file": "a.spec", "column": 1,
                                                                        "end_line": 1, "end_column": 2}]))),
        ("the diagnostics as an object", edit(lambda d: d.update(diagnostics={}))),
    ]


def test_documents_broken_by_hand_fail_validation(capsys, monkeypatch, validator):
    monkeypatch.setattr("sys.stdin", io.TextIOWrapper(io.BytesIO(b"agent a_1 {\n  oops\n}\n")))
    _, document = _json_check(capsys, "-")
    validator.validate(document)  # the original is valid: what breaks it below is the edit
    for what, broken in _broken(document):
        with pytest.raises(ValidationError):
            validator.validate(broken)
        assert not validator.is_valid(broken), what
