"""``spec-test --target cpp``: the C++ twins of the runs' steps, from the native steps
``easpec.harness.native.build_native`` builds (the steps spec-run --target cpp runs), and the
runs the C++ target does not cover, with why (the coverage the build reports)."""
from __future__ import annotations

import dataclasses
from typing import Any

from .stepping import ElementRun

__all__ = ["attach", "python_only_lines"]


def attach(runs: list[ElementRun], native: Any) -> list[tuple[ElementRun, str | None]]:
    """Each run with its C++ twin (``run.cpp``: the native step of the Python step ``run.fused``,
    by definition and method as the C++ target names them), or as it is with the reason it has
    none. ``native``: what build_native returned (``steps``: (definition, method) -> step;
    ``coverage``: (agent, Coverage) pairs)."""
    attached: list[tuple[ElementRun, str | None]] = []
    for run in runs:
        cpp = native.steps.get((run.definition.__name__, run.fused)) if run.fused else None
        if cpp is not None:
            attached.append((dataclasses.replace(run, cpp=cpp), None))
        else:
            attached.append((run, _why_not(run, native.coverage)))
    return attached


def _why_not(run: ElementRun, coverage: Any) -> str:
    for _agent, c in coverage:
        if c.definition == run.definition.__name__:
            for step, why in c.missing:
                if step == run.fused:
                    return why
            return f"the C++ target has no step {run.fused or '(none: no fused step)'} of {c.definition}"
    return f"the C++ build has no element definition {run.definition.__name__}"


def python_only_lines(attached: list[tuple[ElementRun, str | None]]) -> list[str]:
    """One line per element tested in Python only: "r_{1,1}: Python only (why)"; an element some
    of whose behaviours the C++ target covers has one line per behaviour it does not."""
    lines: list[str] = []
    by_element: dict[str, list[tuple[ElementRun, str | None]]] = {}
    for run, why in attached:
        by_element.setdefault(run.instance.slot, []).append((run, why))
    for pairs in by_element.values():
        missing = [(run, why) for run, why in pairs if why is not None]
        if not missing:
            continue
        reasons = {why for _, why in missing}
        if len(missing) == len(pairs) and len(reasons) == 1:
            lines.append(f"{missing[0][0].instance.symbol}: Python only ({missing[0][1]})")
        else:
            lines += [f"{run.label}: Python only ({why})" for run, why in missing]
    return lines
