"""Get the generated module of an agent: compile the spec in memory, or import a module."""
from __future__ import annotations

import importlib
import linecache
import re
import sys
import types
from pathlib import Path

from easpec.compiler.diagnostics import render_text
from easpec.compiler.driver import compile_paths


class SpecError(Exception):
    """The spec does not compile; ``report`` holds the rendered diagnostics."""

    def __init__(self, report: str) -> None:
        super().__init__(report)
        self.report = report


def spec_files(path: Path) -> list[Path]:
    if path.is_dir():
        return sorted(path.rglob("*.spec"))
    return [path]


def load_agent_module(path: Path, agent: str | None = None) -> types.ModuleType:
    """Compile the .spec file(s) at ``path`` and load the module of ``agent`` (or the only one)."""
    files = spec_files(path)
    if not files or not all(f.is_file() for f in files):
        raise SpecError(f"spec-run: error: {path}: no .spec file here\n")
    result = compile_paths(files)
    if not result.ok:
        raise SpecError(render_text(result.diagnostics, result.sources))
    names = sorted(result.modules)
    if agent is not None:
        wanted = f"{agent.replace('{', '').replace('}', '').replace(',', '_')}.py"
        if wanted not in result.modules:
            raise SpecError(f"spec-run: error: no agent {agent} in {path} (agents: "
                            f"{', '.join(n[:-3] for n in names)})\n")
        names = [wanted]
    if len(names) != 1:
        raise SpecError(f"spec-run: error: {path} defines {len(names)} agents; choose one with --agent\n")
    name = names[0]
    source = ",".join(s.name for s in result.sources.values())
    tag = re.sub(r"\W", "_", f"{source}_{name[:-3]}")
    return module_from_source(f"easpec_spec_{tag}", result.modules[name], f"<{source}: generated {name}>")


def module_from_source(module_name: str, source: str, filename: str) -> types.ModuleType:
    """Execute generated source as a module; linecache keeps its lines for error re-pointing."""
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    module = types.ModuleType(module_name)
    module.__file__ = filename
    sys.modules[module_name] = module
    exec(compile(source, filename, "exec"), module.__dict__)
    return module


def import_module(name: str) -> types.ModuleType:
    return importlib.import_module(name)
