"""The pytest file ``spec-test --emit`` writes: the same checks, one Hypothesis test per element
and behaviour, for a user to keep beside their spec and run with the rest of their tests."""
from __future__ import annotations

import os
from pathlib import Path

from .stepping import ElementRun

__all__ = ["pytest_source", "write_pytest_file"]


def pytest_source(spec_path: str, agent: str | None, runs: list[ElementRun], examples: int,
                  memory: str, libraries: list[str] | tuple[str, ...] = ()) -> str:
    """Source of the test module; ``spec_path`` is relative to the test file's folder."""
    name = runs[0].agent.name if runs else "the agent"
    lines = [
        f'"""Properties of the generated steps of agent {name}, written by spec-test --emit.',
        "",
        "Each test draws snapshots of one element's inputs and memory (Hypothesis) and checks that the",
        "step raises nothing, writes values of the declared types, is deterministic, that its fused",
        "step equals its functions one by one and that the spec's invariants hold of it. Regenerate",
        'with spec-test --emit after changing the spec."""',
        "from pathlib import Path",
        "",
        "from hypothesis import given, settings",
        "",
        "from easpec import testing as spt",
        "",
        f"MODULE = spt.load_agent(Path(__file__).parent / {spec_path!r}, {agent!r}"
        + (f", libraries={list(libraries)!r})" if libraries else ")"),
        "",
    ]
    for run in runs:
        var = f"RUN_{run.test_name}".upper()
        lines += [
            "",
            f"{var} = spt.run_of(MODULE.AGENT, {run.instance.slot!r}, {run.behaviour!r})",
            "",
            "",
            f"@settings(spt.SETTINGS, max_examples={examples})",
            f"@given({var}.snapshots({memory!r}))",
            f"def test_{run.test_name}(snapshot):",
            f'    """{run.label.replace(chr(92), chr(92) * 2)}."""',
            f"    spt.check_step({var}, snapshot)",
            "",
        ]
    return "\n".join(lines[:-1]) + "\n"


def write_pytest_file(path: Path, spec_path: str, agent: str | None, runs: list[ElementRun], examples: int,
                      memory: str, libraries: list[str] | tuple[str, ...] = ()) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    relative = os.path.relpath(Path(spec_path).resolve(), path.parent.resolve())
    path.write_text(pytest_source(relative, agent, runs, examples, memory, libraries), encoding="utf-8")
