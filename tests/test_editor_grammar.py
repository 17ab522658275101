"""The VS Code extension's TextMate grammar (editors/vscode/): valid JSON whose every rule gives a
scope, regular expressions Python can read too (the grammar keeps to what Oniguruma and `re` share,
so that this file can test them), every keyword of the Lark grammar matched by a keyword rule, and
the scope tests of editors/vscode/tests/ run with vscode-tmgrammar-test where npm has installed it."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import ROOT
from lark_words import lark_keywords

EXTENSION = ROOT / "editors" / "vscode"
GRAMMAR = EXTENSION / "syntaxes" / "easpec.tmLanguage.json"
#: the scopes a keyword may get: a keyword, a declaration word, a type, a language constant or variable
KEYWORD_SCOPES = ("keyword.", "storage.", "support.type.", "constant.language.", "variable.language.")


def load(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def rules(node: dict | list):
    """Every rule of the grammar, nested ones (a begin/end rule's patterns, a capture's) included."""
    for rule in node if isinstance(node, list) else [node]:
        yield rule
        yield from rules(rule.get("patterns", []))
        for key in ("captures", "beginCaptures", "endCaptures"):
            for capture in rule.get(key, {}).values():
                yield from rules(capture.get("patterns", []))


def all_rules(grammar: dict) -> list[dict]:
    return [*rules(grammar["patterns"]), *(r for entry in grammar["repository"].values() for r in rules(entry))]


def group_scopes(rule: dict) -> dict[int, str]:
    """The scope of each group of a rule's match (or begin) expression; 0 is the whole match."""
    scopes = {int(k): v["name"] for k, v in {**rule.get("captures", {}), **rule.get("beginCaptures", {})}.items()
              if "name" in v}
    if "name" in rule and "match" in rule:
        scopes.setdefault(0, rule["name"])
    return scopes


@pytest.fixture(scope="module")
def grammar() -> dict:
    return load(GRAMMAR)


def test_the_extension_contributes_the_language_and_its_grammar(grammar):
    contributes = load(EXTENSION / "package.json")["contributes"]
    [language] = contributes["languages"]
    [entry] = contributes["grammars"]
    assert language["id"] == entry["language"] == "easpec" and language["extensions"] == [".spec"]
    assert entry["scopeName"] == grammar["scopeName"] == "source.easpec"
    assert (EXTENSION / entry["path"]).resolve() == GRAMMAR
    configuration = load(EXTENSION / language["configuration"])
    assert configuration["comments"]["lineComment"] == "%"  # the Lark grammar's COMMENT: /%[^\n]*/
    assert ["{", "}"] in configuration["brackets"] and {"open": "(", "close": ")"} in configuration["autoClosingPairs"]


def test_every_regular_expression_compiles_in_python(grammar):
    expressions = [r[k] for r in all_rules(grammar) for k in ("match", "begin", "end") if k in r]
    assert len(expressions) > 40
    for expression in expressions:
        re.compile(expression)  # raises re.error naming the expression's fault


def test_every_rule_gives_a_scope_and_every_include_exists(grammar):
    for rule in all_rules(grammar):
        if "include" in rule:
            assert rule["include"][1:] in grammar["repository"], rule
        elif "match" in rule or "begin" in rule:
            assert "name" in rule or group_scopes(rule), rule
        else:
            assert rule.get("patterns"), rule  # a container of rules


def test_every_scope_is_the_languages(grammar):
    scopes = [s for r in all_rules(grammar) for s in [r.get("name"), *group_scopes(r).values()] if s]
    assert scopes and all(s.endswith(".easpec") for s in scopes), [s for s in scopes if not s.endswith(".easpec")]


def sample(word: str) -> str:
    """A short text where the grammar reads `word` as its keyword."""
    if word in ("T", "P", "V"):
        return f"x : {word}[0] = y"
    if word in ("ms", "us", "s", "Hz"):
        return f"period 2 {word}"
    return {"real": "real effector E_1 {", "period": "period 2 ms"}.get(word, word)


def keyword_rule_matches(grammar: dict, text: str, start: int, end: int) -> list[str]:
    """The keyword scopes that the grammar's rules give to exactly text[start:end]."""
    found = []
    for rule in all_rules(grammar):
        expression = rule.get("match", rule.get("begin"))
        for match in re.finditer(expression, text) if expression else ():
            found += [scope for group, scope in group_scopes(rule).items()
                      if match.span(group) == (start, end) and scope.startswith(KEYWORD_SCOPES)]
    return found


def test_the_grammar_has_keywords():
    assert {"agent", "function", "behaviour", "input", "ms", "T", "none"} <= lark_keywords()


@pytest.mark.parametrize("word", sorted(lark_keywords()))
def test_every_keyword_of_the_lark_grammar_is_a_keyword_of_the_editor_grammar(grammar, word):
    """A keyword added to grammar/espec.lark and not to the tmLanguage fails here."""
    text = sample(word)
    start = re.search(rf"(?<![\w^]){word}\b", text).start()
    assert keyword_rule_matches(grammar, text, start, start + len(word)), f"no keyword rule reads {word!r} in {text!r}"


def test_a_name_is_no_keyword(grammar):
    """The check above can fail: a plain name is matched by no keyword rule."""
    assert keyword_rule_matches(grammar, "gear", 0, 4) == []


def test_the_scope_tests_exist_with_the_languages_comment_token():
    tests = sorted((EXTENSION / "tests").glob("*.spec.test"))
    assert len(tests) >= 4
    for path in tests:
        header = path.read_text(encoding="utf-8").splitlines()[0]
        assert re.fullmatch(r'% SYNTAX TEST "source\.easpec" "[^"]+"', header), (path.name, header)


def test_the_scope_tests_pass_in_vscode_textmate():
    """The grammar as VS Code runs it (vscode-textmate with Oniguruma): CI does not run npm, so this
    runs only where `npm ci` has been run in editors/vscode."""
    npx = shutil.which("npx")
    if not (EXTENSION / "node_modules" / "vscode-tmgrammar-test").is_dir() or npx is None:
        pytest.skip("editors/vscode/node_modules is absent: run `npm ci` in editors/vscode to test the grammar")
    out = subprocess.run([npx, "--no-install", "vscode-tmgrammar-test", "tests/*.test"], cwd=EXTENSION,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    passed = out.stdout.count("run successfuly")  # sic: the tool's spelling
    assert passed == len(list((EXTENSION / "tests").glob("*.test"))), out.stdout
