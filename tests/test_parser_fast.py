"""The parser's two ways to the AST give the same one, spans included: the LALR callbacks that
build it while parsing (compiler.build_ast.lalr_callbacks, the usual way) and the walk of Lark's
parse tree (compiler.build_ast.build_ast). And the cache of the built parser: used when valid,
rebuilt when missing, stale or corrupt, skipped when it cannot be written."""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import pytest
from casefile import all_cases

from easpec.compiler import parser
from easpec.compiler.diagnostics import DiagnosticSink
from easpec.compiler.source import SourceFile

ROOT = Path(__file__).resolve().parent.parent
SPEC_FILES = sorted(p for p in ROOT.glob("**/*.spec") if ".venv" not in p.parts and "build" not in p.parts)


def dump(x):
    """Every field of an AST, spans (and their ``via``) included, as nested tuples."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return (type(x).__name__,) + tuple((f.name, dump(getattr(x, f.name))) for f in dataclasses.fields(x))
    if isinstance(x, (tuple, list)):
        return tuple(dump(v) for v in x)
    return x


def parse_both(src: SourceFile, monkeypatch) -> tuple:
    results = []
    for fast in (True, False):
        with monkeypatch.context() as m:
            if not fast:
                m.setattr(parser, "_fast", lambda: None)
            sink = DiagnosticSink()
            tree = parser.parse_source(src, sink)
            results.append((dump(tree), [(d.code, str(d.span), d.span.end_line, d.span.end_column, d.message)
                                         for d in sink.sorted()]))
    return results[0], results[1]


def _sources() -> list[SourceFile]:
    sources = [SourceFile(p.relative_to(ROOT).as_posix(), p.read_text(encoding="utf-8", errors="replace"))
               for p in SPEC_FILES]
    for case in all_cases():
        if not case.file_based:
            sources.append(SourceFile(f"{case.name}.spec", case.text))  # the prelude is a file above
    return sources


def test_the_fast_parser_is_in_use():
    assert parser._fast() is not None  # else every file silently takes the slower way


def test_callbacks_build_the_tree_walks_ast(monkeypatch):
    """Every spec file of the repository and every diagnostic case: the same AST (spans
    included) and the same syntax and limit diagnostics, either way."""
    sources = _sources()
    assert len(sources) > 100
    parsed = 0
    for src in sources:
        fast, tree = parse_both(src, monkeypatch)
        assert fast == tree, src.name
        parsed += fast[0] is not None
    assert parsed > 50


@pytest.mark.parametrize("text, codes", [
    ("constant c : real = " + "(" * 150 + "1" + ")" * 150 + "\n", []),   # deep, under the bracket limit
    ("constant c : real = " + "- " * 250 + "1\n", ["limit"]),              # a deep tree without brackets
    ("constant c : real = 1" + " + 1" * 300 + "\n", ["limit"]),
    ("constant c : real = 1" + " + 1" * 200 + "\n", []),
    ("constant c : real = " + "1" * 150 + "\n", ["limit"]),                # a number literal too long
    ("constant c : vector[" + "9" * 120 + "] = [1]\n", ["limit"]),
    ("agent a_1 { virtual effector e_{1,1} { period " + "2" * 101 + " ms } }\n", ["limit"]),
    ("", []),
    ("% only a comment\n", []),
    ("constant c : real = (1 + 2) * 3\nconstant d : real = ((4))\n", []),
    ("constant c : real = (1 +\n", ["syntax"]),
])
def test_limits_and_edges_alike(text, codes, monkeypatch):
    """The tree's limits (depth, long numbers) checked in the reductions: over one, the file is
    parsed again into a tree, which locates the offender as before."""
    fast, tree = parse_both(SourceFile("t.spec", text), monkeypatch)
    assert fast == tree
    assert [d[0] for d in fast[1]] == codes


def test_parenthesised_operand_spans_its_brackets():
    """Lark's positions: a node starts at its first token, brackets included; the bracketed
    expression itself spans what is inside them."""
    sink = DiagnosticSink()
    spec = parser.parse_source(SourceFile("t.spec", "constant c : real = (1 + 2) * 3\n"), sink)
    assert spec is not None and not sink.sorted()
    product = spec.items[0].value
    assert (product.span.column, product.span.end_column) == (21, 32)
    assert (product.left.span.column, product.left.span.end_column) == (22, 27)


# ---- the cache of the built parser -------------------------------------------------------
def _fresh(cache: Path | str, monkeypatch) -> object:
    monkeypatch.setenv("EASPEC_CACHE_DIR", str(cache))
    return parser._load_lark(dict(parser._OPTIONS))


def _a1_tree(lark_parser) -> str:
    return lark_parser.parse((ROOT / "spec" / "a1.spec").read_text(encoding="utf-8")).pretty()


def test_cache_written_then_used(tmp_path, monkeypatch):
    built = _fresh(tmp_path, monkeypatch)
    files = list(tmp_path.glob("grammar-*.lark"))
    assert len(files) == 1 and not list(tmp_path.glob("*.tmp"))
    stamp = files[0].stat().st_mtime_ns
    loaded = _fresh(tmp_path, monkeypatch)
    assert files[0].stat().st_mtime_ns == stamp  # read, not written again
    assert _a1_tree(loaded) == _a1_tree(built)


@pytest.mark.parametrize("damage", ["truncated", "garbage", "stale_key", "empty"])
def test_damaged_cache_is_rebuilt(damage, tmp_path, monkeypatch):
    reference = _a1_tree(_fresh(tmp_path, monkeypatch))
    (cached,) = tmp_path.glob("grammar-*.lark")
    data = cached.read_bytes()
    cached.write_bytes({"truncated": data[:len(data) // 2], "garbage": data[:65] + b"\x00garbage" * 50,
                        "stale_key": b"0" * 64 + data[64:], "empty": b""}[damage])
    assert _a1_tree(_fresh(tmp_path, monkeypatch)) == reference
    rebuilt = cached.read_bytes()
    assert rebuilt[:64] == data[:64] and len(rebuilt) > len(data) // 2  # written again whole,
    stamp = cached.stat().st_mtime_ns
    assert _a1_tree(_fresh(tmp_path, monkeypatch)) == reference
    assert cached.stat().st_mtime_ns == stamp  # and then used


def test_unwritable_cache_is_skipped(tmp_path, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    reference = _a1_tree(_fresh(tmp_path / "ok", monkeypatch))
    assert _a1_tree(_fresh(blocked / "sub", monkeypatch)) == reference
    if os.geteuid() != 0:  # root writes anyway
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        assert _a1_tree(_fresh(ro, monkeypatch)) == reference
        assert not list(ro.iterdir())


def test_empty_cache_dir_means_no_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("EASPEC_CACHE_DIR", "")
    assert parser.cache_dir() is None
    monkeypatch.delenv("EASPEC_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert parser.cache_dir() == tmp_path / "easpec"
