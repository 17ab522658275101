"""``spec-run --native``: the steps the C++ target covers (compiler/cpp.py, on easpec.native's
operations) computed in C++ in place of the generated Python ones, the rest as they are. The spec is
compiled to C++ and built when the run starts (cached by content), and the scheduler's elements
whose current step has a C++ twin call it instead (``Scheduler.wrap_steps``): the same values, bit
for bit (tests/test_cpp_target.py), in less time. A C++ step also checks the invariants the monitor
requires of it (:meth:`Attached.check_invariants`), on the values it computed, and the monitor counts
its verdicts as its own (harness/monitor.py): the same counts, without the Python checks."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping

from easpec.compiler import __version__
from easpec.compiler.cpp import Coverage, generate_cpp
from easpec.compiler.driver import compile_paths
from easpec.runtime.scheduler import Scheduler

from .loader import SpecError, spec_files
from .outputs import atomic_write_bytes

if TYPE_CHECKING:
    from easpec.native import NativeStep


@dataclass(frozen=True)
class NativeSteps:
    """The C++ steps of a spec, by (element definition, step method), and what they cover."""

    steps: Mapping[tuple[str, str], "NativeStep"]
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

    files = [f for f in spec_files(Path(path)) if f.suffix == ".spec"]
    if not files:
        raise SpecError(f"--target cpp: {path}: no .spec file here (the C++ target is compiled from the spec: "
                        "give its .spec file or folder)\n")
    result = compile_paths(files, generate=False)
    if not result.ok:
        raise SpecError("--target cpp: the spec does not compile\n")
    steps: dict[tuple[str, str], NativeStep] = {}
    coverage: list[tuple[str, Coverage]] = []
    for spec in result.checked:
        for agent in spec.agents:
            text, covered = generate_cpp(spec, agent, __version__)
            coverage += [(agent.slot, c) for c in covered]
            source = _unit(agent.slot, text)
            steps.update(native.native_steps(native.load_generated(source, f"{agent.slot}_native")))
    return NativeSteps(steps, tuple(coverage))


class NativeUnavailable(Exception):
    """Why a command cannot have the C++ steps: one line (what to install, or what the spec lacks)."""


def native_for_run(path: Path | str) -> NativeSteps:
    """:func:`build_native` for a command (spec-run, spec-agent): NativeUnavailable with one line
    when the native extra, the toolchain or a compiling spec is missing."""
    from .extras import install_hint

    try:
        from easpec.native import BuildError
    except ModuleNotFoundError as exc:
        raise NativeUnavailable(f"--target cpp needs {exc.name}: {install_hint('native')}") from None
    try:
        return build_native(path)
    except (BuildError, SpecError) as exc:
        raise NativeUnavailable(str(exc).rstrip()) from None


def _unit(agent: str, text: str) -> Path:
    """The translation unit written where the native builds are cached, named by its content."""
    from easpec.native.build import cache_root

    source = cache_root() / "units" / hashlib.sha256(text.encode()).hexdigest()[:20] / f"{agent}_native.cpp"
    if not source.is_file():
        atomic_write_bytes(source, text.encode("utf-8"))
    return source


@dataclass
class Attached:
    """The C++ steps a scheduler computes (:func:`attach`), each with where it leaves its
    invariants' verdicts (``[mask, outputs, verdicts, tally]``, by element slot and step method)
    and the callable the scheduler was given for it."""

    native: NativeSteps
    checks: dict[tuple[str, str], tuple[Any, list, Callable[..., Any]]]  # (element, method) -> (C++ step, checks, step)

    def check_invariants(self, scheduler: Scheduler, monitor: Any, named: frozenset[str] = frozenset()) -> list[str]:
        """Let the C++ steps check the invariants the monitor requires of them: a step computing one
        behaviour only, whose invariants (all of them) have C++ twins, and which the scheduler
        still computes (not delegated to another process since), evaluates them as the monitor
        would and counts them itself (the monitor adds its counts: harness/monitor.py), unless the
        run records the values the element's steps name (``named``: then the Python steps compute
        those, and the monitor checks them from their records) or stops at a violation
        (``--strict``: the monitor counts the C++ step's verdicts from its records, to report it).
        The others the monitor evaluates in Python. Returns the ``element.behaviour`` checked in C++."""
        installed: dict[tuple[str, str], Any] = {}

        def look(view, slot: str, fn: Callable[..., Any]) -> Callable[..., Any]:
            installed[(view.slot, slot)] = fn
            return fn  # (nothing changed)
        scheduler.wrap_steps(look)
        done = []
        for (slot, method), (cpp, checks, step) in self.checks.items():
            behaviours = [b for b in _behaviours(scheduler, slot) if _method(scheduler, slot, b) == method]
            infos = monitor.required_invariants(slot, behaviours[0]) if len(behaviours) == 1 else None
            mask = cpp.mask_for(tuple(i.name for i in infos)) if infos else None
            if mask is None or installed.get((slot, method)) is not step:
                continue
            if monitor.use_native_checks(slot, behaviours[0], checks, count_there=slot not in named):
                checks[0] = mask
                done.append(f"{slot}.{behaviours[0]}" if behaviours[0] else slot)
        return sorted(done)


def _behaviours(scheduler: Scheduler, slot: str) -> tuple[str, ...]:
    name = scheduler.plan.behaviour_of(slot)
    task = scheduler.elements[slot].instance.definition.tasks.get(name) if name else None
    return task.states if task is not None else (name,)


def _method(scheduler: Scheduler, slot: str, behaviour: str) -> str | None:
    """The method computing an element's step under ``behaviour`` (its fused step or its one function)."""
    step = scheduler.plan.step(slot, behaviour or None)  # (a task's state, else its behaviour's step)
    return step.fused or (step.functions[0] if len(step.functions) == 1 else None)


def attach(scheduler: Scheduler, native: NativeSteps) -> Attached:
    """Compute in C++ every step of the scheduler's elements that has a C++ twin (an element's
    definition class is named by its definition slot, as the C++ target names it). What they check
    of the invariants is decided once the monitor is there (:meth:`Attached.check_invariants`)."""
    steps = native.steps
    checks: dict[tuple[str, str], tuple[Any, list, Callable[..., Any]]] = {}

    def wrap(view, slot: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        cpp = steps.get((view.instance.definition.__name__, slot))
        if cpp is None:
            return fn
        found = checks.get((view.slot, slot))
        if found is None:  # (a method a task's states share: one step, one checks list)
            holder: list = [0, None, None, None]
            found = checks[(view.slot, slot)] = (cpp, holder, cpp.bound(fn, holder))
        return found[2]
    scheduler.wrap_steps(wrap)
    return Attached(native, checks)
