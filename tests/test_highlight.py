"""The Pygments lexer of `.spec` (docgen/pygments_lexer.py): Pygments finds it through the entry
point, it reads the project's specs without an error token and gives their text back exactly, the
paper's symbols get the kinds a reader expects, and it knows every keyword of the Lark grammar."""
from __future__ import annotations

import importlib.metadata
import importlib.resources
import subprocess
import sys

import pytest
from conftest import ROOT
from lark_words import lark_keywords
from pygments.lexers import get_lexer_by_name, get_lexer_for_filename
from pygments.token import Comment, Error, Keyword, Name, Number, Operator, String

from easpec.docgen.pygments_lexer import EaspecLexer

SPECS = sorted([*(ROOT / "spec").glob("*.spec"), *(ROOT / "examples").glob("*/*.spec")])


def tokens(text: str) -> list[tuple[object, str]]:
    """The lexer's tokens of a text, whitespace left out."""
    return [(t, v) for t, v in EaspecLexer().get_tokens(text) if v.strip()]


def kind(text: str, part: str):
    """The token type of `part`, which must be one whole token of `text`."""
    found = [t for t, v in tokens(text) if v == part]
    assert found, f"{part!r} is no token of {text!r}: {tokens(text)}"
    return found[0]


def test_pygments_finds_the_lexer_through_the_entry_point():
    names = {e.name: e.value for e in importlib.metadata.entry_points(group="pygments.lexers")}
    assert names.get("easpec") == "easpec.docgen.pygments_lexer:EaspecLexer"
    assert isinstance(get_lexer_by_name("easpec"), EaspecLexer)


def test_a_spec_file_is_given_the_lexer_by_its_name_and_text():
    """RPM's spec lexer claims *.spec as well: easpec's text must still pick easpec's lexer."""
    text = (ROOT / "spec" / "a1.spec").read_text(encoding="utf-8")
    assert isinstance(get_lexer_for_filename("a1.spec", text), EaspecLexer)
    assert not isinstance(get_lexer_for_filename("foo.spec", "Name: foo\nVersion: 1\n%build\nmake\n"),
                          EaspecLexer)


@pytest.mark.parametrize("path", SPECS, ids=lambda p: str(p.relative_to(ROOT)))
def test_a_spec_lexes_without_an_error_and_round_trips(path):
    text = path.read_text(encoding="utf-8")
    lexed = list(get_lexer_by_name("easpec").get_tokens(text))
    errors = [(i, v) for i, (t, v) in enumerate(lexed) if t in Error]
    assert errors == [], errors[:10]
    assert "".join(v for _, v in lexed) == text


def test_specs_to_lex_are_found():
    assert {p.name for p in SPECS} >= {"a1.spec", "a2.spec"}


def test_a_character_outside_the_language_is_an_error_token():
    """The error check above can fail: text no rule reads is an Error token."""
    assert kind("x = y $ z", "$") in Error


@pytest.mark.parametrize("text, part, expected", [
    ("agent a_1 {}", "agent", Keyword),
    ("virtual effector e_{1,1} {}", "effector", Keyword),
    ("x = y is not none", "none", Keyword.Constant),
    ("period 2 ms", "period", Keyword),
    ("x = period * 2", "period", Name.Builtin.Pseudo),
    ("x : real = 1", "real", Keyword.Type),
    ("% Fig. 11: PB-EOL-EIH", "% Fig. 11: PB-EOL-EIH", Comment),
    ("x = 1 % the gain", "% the gain", Comment),
    ("gain : real = 0.25", "0.25", Number),
    ("x = 1e-9", "1e-9", Number),
    ("period 40 ms", "40", Number),
    ('device "irp6"', '"irp6"', String),
    ("agent a_1 {}", "a_1", Name),
    ("virtual effector e_{1,1} {}", "e_{1,1}", Name.Class),
    ("control subsystem c_1 {}", "c_1", Name.Class),
    ("function ^{c,e}f_{1,1} {}", "^{c,e}f_{1,1}", Name.Function),
    ("x = ^e_x c_{1,1}^i", "^e_x c_{1,1}", Name.Variable),
    ("x = ^e_x c_{1,1}^i", "^i", Name),
    ("x = ^c c_1^i.^E_O T_d^{-1}", "^c c_1", Name.Variable),
    ("x = ^c c_1^i.^E_O T_d^{-1}", "^E_O T_d", Name.Attribute),
    ("x = ^c c_1^i.^E_O T_d^{-1}", "^{-1}", Operator),
    ("^E_O P_c = y", "^E_O P_c", Name.Variable),
    ("x : T[0 <- C] = y", "T", Keyword.Type),
    ("x : T[0 <- E_c] = y", "E_c", Name.Label),
    ("x : T[0 <- E_c] = y", "<-", Operator),
    ("x : P[a_2.0 <- a_2.O_c] = y", "a_2.O_c", Name.Label),
    ("x = a ?? b", "??", Operator),
    ("x = a * b", "*", Operator),
    ("x = new(^r_x c_{1,3})", "new", Name.Builtin),
    ("x = select_ball(y)", "select_ball", Name.Function),
])
def test_spot_checks(text, part, expected):
    assert kind(text, part) in expected


def test_a_symbol_is_one_token():
    """The paper's symbols are not split at their indices: ^{c,e}f_{1,1} is one name."""
    assert [v for _, v in tokens("^e e_{1,1}^{i+1}.\\Theta_p = ^{c,e}f_{1,1}")] == [
        "^e e_{1,1}", "^{i+1}", ".", "\\Theta_p", "=", "^{c,e}f_{1,1}"]


def sample(word: str) -> str:
    """A short text where the grammar reads `word` as its keyword."""
    if word in ("T", "P", "V"):
        return f"x : {word}[0] = y"
    if word in ("ms", "us", "s", "Hz"):
        return f"period 2 {word}"
    return {"real": "real effector E_1 {}", "period": "period 2 ms"}.get(word, word)


def test_the_grammar_has_keywords():
    assert {"agent", "function", "behaviour", "input", "ms", "T", "none"} <= lark_keywords()


@pytest.mark.parametrize("word", sorted(lark_keywords()))
def test_every_keyword_of_the_grammar_is_a_keyword_to_the_lexer(word):
    """A keyword added to grammar/espec.lark and not to the lexer fails here (it would lex as a name)."""
    found = kind(sample(word), word)
    assert any(found in k for k in (Keyword, Operator.Word, Name.Builtin.Pseudo)), found


def test_docgen_imports_without_pygments():
    """Only the lexer needs Pygments: every other docgen module imports with it absent."""
    code = ("import sys, pkgutil, importlib; sys.modules['pygments'] = None\n"
            "import easpec.docgen as d\n"
            "for m in pkgutil.iter_modules(d.__path__):\n"
            "    if m.name != 'pygments_lexer': importlib.import_module('easpec.docgen.' + m.name)\n"
            "try:\n    import easpec.docgen.pygments_lexer\nexcept ImportError:\n    print('blocked')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "blocked"  # the block works: the lexer itself does need Pygments
