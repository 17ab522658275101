"""The harness, the runtime, easpec.testing and the benchmarks know no particular spec: no device, camera,
element, behaviour or memory-field name of the paper's agent appears in their code (identifiers
and string constants other than docstrings; comments are free) outside the default world's own
files; and nothing outside runtime/scheduler.py touches a scheduler's private attributes."""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from conftest import ROOT

from easpec.generated import a_1
from easpec.runtime.scheduler import Scheduler

#: what the paper's spec names: its devices, elements, behaviours and distinctive memory fields
PAPER_NAMES = {"irp6", "R_1_1", "R_1_2", "E_1", "e_1_1", "r_1_1", "r_1_2", "c_1", "pb_eol_eih", "pb_eol_sac",
               "Theta_p", "E_T_dprime_p", "E_O_T_d", "s_0_C_T", "E_C_T", "lambda_H", "lambda_S", "lambda_P"}


#: module constants that are help text (documentation, like docstrings)
_HELP_TEXT = re.compile(r"^[A-Z_]*(HELP|DESCRIPTION|EPILOG)$")


def _docstrings(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant) and any(
                isinstance(t, ast.Name) and _HELP_TEXT.match(t.id) for t in node.targets):
            ids.add(id(node.value))
        if isinstance(node, ast.keyword) and node.arg == "help":  # argparse help
            ids.update(id(c) for c in ast.walk(node.value) if isinstance(c, ast.Constant))
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                ids.add(id(first.value))
    return ids


def names_in_code(path: Path, names: set[str]) -> list[str]:
    """Where ``names`` occur in ``path`` as identifiers, attributes or inside string constants
    (docstrings excepted), as "file:line: name"."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    docs = _docstrings(tree)
    found = []
    for node in ast.walk(tree):
        words: list[str] = []
        if isinstance(node, ast.Name):
            words = [node.id]
        elif isinstance(node, ast.Attribute):
            words = [node.attr]
        elif isinstance(node, ast.arg):
            words = [node.arg]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            words = re.findall(r"[A-Za-z_][A-Za-z0-9_]*", node.value)
        found += [f"{path.relative_to(ROOT)}:{node.lineno}: {w}" for w in words if w in names]
    return found


def python_files(*folders: str) -> list[Path]:
    return sorted(p for f in folders for p in (ROOT / f).rglob("*.py") if ".venv" not in p.parts)


def test_the_paper_names_are_what_the_spec_names():
    """The list above is checked against the generated agent, so it cannot silently go stale."""
    slots = {e.slot for e in a_1.AGENT.elements} | {e.device for e in a_1.AGENT.elements if e.device}
    fields = {f for e in a_1.AGENT.elements for f in e.definition.memory}
    assert PAPER_NAMES <= slots | set(a_1.AGENT.behaviours) | fields


@pytest.mark.parametrize("folder", ["harness", "runtime", "bench", "testing"])
def test_no_spec_names_in(folder):
    hits = [h for p in python_files(folder) for h in names_in_code(p, PAPER_NAMES)]
    assert not hits, "names of the paper's spec in general code:\n" + "\n".join(hits)


def _private_scheduler_attributes() -> set[str]:
    import inspect

    names = {n for n, _ in inspect.getmembers(Scheduler) if n.startswith("_") and not n.startswith("__")}
    source = inspect.getsource(Scheduler)
    names |= {n for n in ast.walk(ast.parse(source)) for n in
              ([n.attr] if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "self"
               else []) if n.startswith("_") and not n.startswith("__")}
    return names


def test_nobody_else_touches_the_scheduler_private_state():
    private = _private_scheduler_attributes()
    assert {"_elements", "_clock", "_transport", "_ready"} <= private
    hits = []
    for path in python_files("harness", "runtime", "testing", "bench", "tests"):
        if path == ROOT / "runtime" / "scheduler.py":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in private and not (
                    isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                hits.append(f"{path.relative_to(ROOT)}:{node.lineno}: .{node.attr}")
    assert not hits, "private attributes of the scheduler used outside runtime/scheduler.py:\n" + "\n".join(hits)
