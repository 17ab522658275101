"""The glue stays readable: no function or method of harness/ or runtime/ has a cyclomatic
complexity above 30 (radon's measure: each branch, loop, boolean operator and comprehension
counts), so that each can be read at once."""
from __future__ import annotations

from conftest import ROOT
from radon.complexity import cc_visit
from radon.visitors import Function

LIMIT = 30
GLUE = ("harness", "runtime")


def _blocks():
    for folder in GLUE:
        for path in sorted((ROOT / folder).rglob("*.py")):
            for block in cc_visit(path.read_text(encoding="utf-8")):  # (methods among them)
                if isinstance(block, Function):
                    yield path.relative_to(ROOT), block


def test_no_function_of_the_glue_is_above_the_limit():
    over = [f"{path}:{b.lineno} {b.fullname} ({b.complexity})" for path, b in _blocks() if b.complexity > LIMIT]
    assert not over, f"complexity above {LIMIT}: split them into functions that say what they do:\n" + "\n".join(over)


def test_the_measure_sees_the_functions():
    """(A test that could pass by reading nothing would say nothing.)"""
    blocks = [b.fullname for _, b in _blocks()]
    assert "Scheduler.tick" in blocks and "load_world" in blocks and len(blocks) > 300
