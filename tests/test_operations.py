"""Operations written in the spec (issue 25): checked once, expanded where they are called.

The diagnostics are tests/cases/check-operations.test; here what the expansion computes, checked
by spec-test on drawn snapshots against the invariants of tests/specs/operations.spec (each says
by hand what a call is), and that spec/a1.spec writes each of its laws once.
"""
from __future__ import annotations

import re

from conftest import ROOT

from easpec.compiler import syntax
from easpec.compiler.diagnostics import DiagnosticSink
from easpec.compiler.driver import compile_paths
from easpec.compiler.parser import parse_source
from easpec.compiler.printer import print_spec
from easpec.compiler.source import SourceFile
from easpec.testing.cli import main as spec_test

SPEC = ROOT / "tests" / "specs" / "operations.spec"


def test_the_expanded_calls_compute_what_the_invariants_say(capsys):
    assert spec_test([str(SPEC), "--examples", "150"]) == 0
    assert "3 invariants held" in capsys.readouterr().out


def test_a_wrong_body_is_caught_by_the_invariants(tmp_path, capsys):
    """The property can fail: the body of doubled changed, its callers' invariant does not hold."""
    wrong = SPEC.read_text().replace("  y = x + x\n", "  y = x + x + 1\n")
    assert wrong != SPEC.read_text()
    (tmp_path / "operations.spec").write_text(wrong)
    assert spec_test([str(tmp_path / "operations.spec"), "--examples", "50"]) == 1
    assert "invariant expanded_as_written" in capsys.readouterr().out


def test_operations_print_and_parse_back():
    tree = parse_source(SourceFile("operations.spec", SPEC.read_text()), DiagnosticSink())
    assert tree is not None
    again = parse_source(SourceFile("operations.spec", print_spec(tree)), DiagnosticSink())
    assert again is not None and syntax.dump(again) == syntax.dump(tree)
    defined = [i for i in tree.items if isinstance(i, syntax.OperationDecl) and i.defined]
    assert [op.name.text for op in defined] == ["offset", "doubled"]


def test_the_paper_s_spec_writes_each_law_once():
    """Each call of the servos' laws in spec/a1.spec is the one in the operation that says it."""
    text = (ROOT / "spec" / "a1.spec").read_text()
    body = text[text.index("  control subsystem c_1 {"):]
    for law in ("realisable_increment", "tracking_increment", "limit_to_workspace", "aligned"):
        assert len(re.findall(rf"\b{law}\(", body)) == 1, law
    functions = re.findall(r"function (\^\{c,e\}f_\{1,[56]\}) \{\n(.*?)\n    \}", body, re.S)
    assert len(functions) == 2 and functions[0][1] == functions[1][1]  # the predictive law, called by both


BASE = """agent a_1 {
  control subsystem c_1 {
    period 2 ms
    memory ^c c_1 { n : real = 0  gain : real = 2 }
    operation law(x: real) -> real { return x * ^c c_1^i.gain }
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.n = law(^c c_1^i.n + 1)
    }
    behaviour b { ^{c,c}f_{1,1} }
  }
}
"""


def _step_of(tmp_path, name: str, text: str) -> str:
    (tmp_path / f"{name}.spec").write_text(text)
    result = compile_paths([tmp_path / f"{name}.spec"])
    assert result.ok, result.diagnostics
    module = result.modules["a_1.py"]
    return module[module.index("def f_c_c_1"):module.index("return out, mem")]


def test_an_element_like_another_may_write_an_operation_otherwise(tmp_path, monkeypatch):
    """`like base.c_1 { operation law ... }`: the copy's functions call its own law, where it is written."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "base.spec").write_text(BASE)
    copied = _step_of(tmp_path, "plain", 'use "base.spec" as base\nagent a_1 { control subsystem c_1 like base.c_1 {} }\n')
    mine = _step_of(tmp_path, "mine", 'use "base.spec" as base\nagent a_1 {\n  control subsystem c_1 like base.c_1 {\n'
                    '    operation law(x: real) -> real { return x + ^c c_1^i.gain }\n  }\n}\n')
    assert "* m.gain  # base.spec:5 (via plain.spec:2)" in copied
    assert "+ m.gain  # mine.spec:4" in mine and "* m.gain" not in mine
    none = tmp_path / "none.spec"
    none.write_text('use "base.spec" as base\nagent a_1 {\n  control subsystem c_1 like base.c_1 {\n'
                    '    operation other(x: real) -> real { return x }\n  }\n}\n')
    assert [(d.code, d.span.line) for d in compile_paths([none]).diagnostics] == [("like", 4)]
