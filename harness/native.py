"""``spec-run --native``: the steps the C++ target covers (compiler/cpp.py, on easpec.native's
operations) computed in C++ in place of the generated Python ones, the rest as they are. The spec is
compiled to C++ and built when the run starts (cached by content), and the scheduler's elements
whose current step has a C++ twin call it instead (``Scheduler.wrap_steps``): the same values, bit
for bit (tests/test_cpp_target.py), in less time."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from easpec.compiler import __version__
from easpec.compiler.cpp import Coverage, generate_cpp
from easpec.compiler.driver import compile_paths
from easpec.runtime.scheduler import Scheduler

from .loader import SpecError, spec_files
from .outputs import atomic_write_bytes


@dataclass(frozen=True)
class NativeSteps:
    """The C++ steps of a spec, by (element definition, step method), and what they cover."""

    steps: Mapping[tuple[str, str], Callable[..., Any]]
    coverage: tuple[tuple[str, Coverage], ...]  # (agent, coverage of one element definition)

    def summary(self) -> dict[str, Any]:
        """What metrics.json says of them: the steps computed in C++, and those not, with why."""
        return {"steps": sorted(f"{d}.{s}" for d, s in self.steps),
                "not_covered": {f"{a}.{c.definition}.{s}": why for a, c in self.coverage for s, why in c.missing}}


def build_native(path: Path | str) -> NativeSteps:
    """Compile the spec(s) at ``path`` to C++, build and load each agent's unit. SpecError for a
    spec that does not compile; easpec.native.BuildError (its message names what to install) for
    a missing toolchain."""
    from easpec import native  # (the native extra: nanobind and Eigen's headers, and a C++ compiler)

    files = spec_files(Path(path))
    if not files:
        raise SpecError(f"--native: {path}: no .spec file here (the C++ target is compiled from the spec)\n")
    result = compile_paths(files, generate=False)
    if not result.ok:
        raise SpecError("--native: the spec does not compile\n")
    steps: dict[tuple[str, str], Callable[..., Any]] = {}
    coverage: list[tuple[str, Coverage]] = []
    for spec in result.checked:
        for agent in spec.agents:
            text, covered = generate_cpp(spec, agent, __version__)
            coverage += [(agent.slot, c) for c in covered]
            source = _unit(agent.slot, text)
            steps.update(native.native_steps(native.load_generated(source, f"{agent.slot}_native")))
    return NativeSteps(steps, tuple(coverage))


def _unit(agent: str, text: str) -> Path:
    """The translation unit written where the native builds are cached, named by its content."""
    from easpec.native.build import cache_root

    source = cache_root() / "units" / hashlib.sha256(text.encode()).hexdigest()[:20] / f"{agent}_native.cpp"
    if not source.is_file():
        atomic_write_bytes(source, text.encode("utf-8"))
    return source


def attach(scheduler: Scheduler, native: NativeSteps) -> None:
    """Compute in C++ every step of the scheduler's elements that has a C++ twin (an element's
    definition class is named by its definition slot, as the C++ target names it)."""
    steps = native.steps

    def wrap(view, slot: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        cpp = steps.get((view.instance.definition.__name__, slot))
        if cpp is None:
            return fn

        def step(x, m, ctx):  # a run recording the values a step names (--record E.NAME) gets them from Python
            return fn(x, m, ctx) if ctx.named is not None else cpp(x, m, ctx)
        return step
    scheduler.wrap_steps(wrap)
