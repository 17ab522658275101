"""The properties every step of a generated element must have, whatever the spec: it raises
nothing (a missing value is the spec's to handle, with ``??``), every value it writes is of its
declared type and shape, it is deterministic, and the fused step the compiler generates computes
what the functions compute one by one; and the properties the spec states of it, its invariants
(each under its assumption). A violation names buffers and memory by their spec symbols."""
from __future__ import annotations

from typing import Any

import numpy as np

from easpec.runtime import invariants as _invariants
from easpec.runtime.invariants import describe_value
from easpec.runtime.value_types import BufferTypeError
from easpec.runtime.values import Record, Segments

from . import _generated
from .stepping import ElementRun, Snapshot, StepResult

__all__ = ["PropertyViolation", "check_step", "equal_values", "describe_value", "describe_snapshot"]


class PropertyViolation(AssertionError):
    """A step broke a property; ``run`` and ``snapshot`` say where, ``prop`` which one."""

    def __init__(self, run: ElementRun, snapshot: Snapshot, prop: str, message: str,
                 where: str | None = None, after: StepResult | None = None) -> None:
        self.run, self.snapshot, self.prop, self.message, self.where = run, snapshot, prop, message, where
        self.after = after  # for an invariant: the step it does not hold of
        super().__init__(self.report())

    def report(self) -> str:
        head = f"{self.where + ': ' if self.where else ''}{self.run.label}: {self.prop}: {self.message}"
        return head + "\n" + describe_snapshot(self.run, self.snapshot, self.after)


def check_step(run: ElementRun, snapshot: Snapshot) -> StepResult:
    """Step ``run`` from ``snapshot`` and check the properties; returns the (fused) step's result
    or raises :class:`PropertyViolation`."""
    first = _guarded(run, snapshot, fused=True)
    _check_types(run, snapshot, first)
    again = _guarded(run, snapshot, fused=True)
    _compare(run, snapshot, first, again, "determinism", "the same snapshot gave a different {what}")
    if run.fused:
        separate = _guarded(run, snapshot, fused=False)
        _compare(run, snapshot, separate, first, "fused step",
                 f"{run.fused} gave a different {{what}} than {', '.join(run.functions)} one by one")
    _check_invariants(run, snapshot, first)
    _check_guards(run, snapshot, first)
    return first


def _check_guards(run: ElementRun, snapshot: Snapshot, result: StepResult) -> None:
    """The guards of the task transitions leaving the run's behaviour, on the snapshot the step
    read (as the scheduler evaluates them): each gives a truth value without raising, and no two
    leaving one state hold at once (the checker proves them exclusive; a drawn snapshot on which
    two hold contradicts it). Which held is left in ``result.guards``."""
    d = run.definition
    held = []
    for t in run.transitions():
        name = f"{t.source} -> {t.target}"
        try:
            value = _generated.guard(d, t, Record(snapshot.inputs), Record(snapshot.memory), run.period)
        except Exception as exc:
            raise PropertyViolation(run, snapshot, f"guard of {name}", f"the condition of {name} ({t.condition}) "
                                    f"raised {type(exc).__name__}: {exc}", t.where) from exc
        if not isinstance(value, (bool, np.bool_)):
            raise PropertyViolation(run, snapshot, f"guard of {name}", f"the condition of {name} gave "
                                    f"{describe_value(value)}, not a truth value", t.where)
        result.guards[name] = bool(value)
        if value:
            held.append(t)
    if len(held) > 1:
        raise PropertyViolation(run, snapshot, "exclusive guards", "the conditions of "
                                + " and ".join(f"{t.source} -> {t.target} ({t.where})" for t in held)
                                + " hold at once", held[1].where)


def _check_invariants(run: ElementRun, snapshot: Snapshot, result: StepResult) -> None:
    """Each invariant of the run's behaviour, on the step from ``snapshot`` to ``result``; which
    ones were required (their assumption held) is left in ``result.required``, which of those a
    ``??`` default decided (e.g. ``in_front(p) ?? true`` with no estimate) in ``result.defaulted``."""
    d = run.definition
    memory_after = {**snapshot.memory, **result.memory}
    for info in _invariants.applicable(d, run.behaviour):
        defaults = _generated.FallbackCounter()
        try:
            holds = _invariants.evaluate(d, info, snapshot.inputs, snapshot.memory, result.outputs,
                                         memory_after, run.period, defaults)
        except _invariants.InvariantFailure as exc:
            raise PropertyViolation(run, snapshot, f"invariant {info.name}",
                                    f"{type(exc.error).__name__}: {exc.error}",
                                    _generated.spec_location(exc.error) or info.where, result) from None
        result.required[info.name] = holds is not None
        result.defaulted[info.name] = holds is not None and bool(defaults)
        if holds is False:
            assuming = f"\n  assuming {info.assumes}, which holds" if info.assumes else ""
            raise PropertyViolation(run, snapshot, f"invariant {info.name}",
                                    f"invariant {info.name} does not hold:\n  {info.text}{assuming}", info.where, result)


def _guarded(run: ElementRun, snapshot: Snapshot, fused: bool) -> StepResult:
    try:
        return run.step(snapshot, fused=fused)
    except Exception as exc:  # any exception out of generated code is a finding
        raise PropertyViolation(run, snapshot, "no exception", f"{type(exc).__name__}: {exc}",
                                _generated.spec_location(exc)) from exc


def _check_types(run: ElementRun, snapshot: Snapshot, result: StepResult) -> None:
    d, inst = run.definition, run.instance
    outs, mems = run.writes()
    for kind, written, declared, types in (("output", result.outputs, outs, d.outputs),
                                           ("memory", result.memory, mems, d.memory)):
        symbols = inst.buffers if kind == "output" else inst.memory_symbols
        missing = [symbols.get(k, k) for k in declared if k not in written]
        extra = [symbols.get(k, k) for k in written if k not in declared]
        if missing or extra:
            raise PropertyViolation(run, snapshot, "declared writes",
                                    f"{kind} {'not written: ' + ', '.join(missing) if missing else ''}"
                                    f"{'; ' if missing and extra else ''}"
                                    f"{'written but not declared: ' + ', '.join(extra) if extra else ''}")
        for k, v in written.items():
            try:
                types[k].check(v, f"{kind} {symbols.get(k, k)}")
            except BufferTypeError as exc:
                symbol, where = _writer(run, kind, k)
                raise PropertyViolation(run, snapshot, "declared type", f"{exc} (written by {symbol})",
                                        where) from None


def _writer(run: ElementRun, kind: str, slot: str) -> tuple[str, str | None]:
    """The running function that writes an output buffer or memory field, and its spec line."""
    for f in run.functions:
        symbol, outs, mems = _generated.function_writes(run.definition, f)
        if slot in (outs if kind == "output" else mems):
            return symbol, _generated.function_line(run.definition, f)
    return "?", None


def _compare(run: ElementRun, snapshot: Snapshot, a: StepResult, b: StepResult, prop: str, message: str) -> None:
    inst = run.instance
    for kind, x, y, symbols in (("output", a.outputs, b.outputs, inst.buffers),
                                ("memory", a.memory, b.memory, inst.memory_symbols)):
        for k in sorted(set(x) | set(y)):
            if k not in x or k not in y or not equal_values(x[k], y[k]):
                raise PropertyViolation(
                    run, snapshot, prop,
                    message.format(what=f"{kind} {symbols.get(k, k)}") +
                    f": {describe_value(x.get(k))} vs {describe_value(y.get(k))}")
    if a.fallbacks != b.fallbacks:
        raise PropertyViolation(run, snapshot, prop, message.format(what="count of ?? fallbacks") +
                                f": {a.fallbacks} vs {b.fallbacks}")


def equal_values(a: Any, b: Any) -> bool:
    """Equality of buffer values: arrays by dtype, shape and entries (NaN equal to NaN)."""
    if a is None or b is None:
        return a is b
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)) or a.dtype != b.dtype:
            return False
        return np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")
    if isinstance(a, Record) and isinstance(b, Record):
        return tuple(a) == tuple(b) and all(equal_values(a[k], b[k]) for k in a)
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(equal_values(u, v) for u, v in zip(a, b))
    if isinstance(a, Segments) and isinstance(b, Segments):
        return all(equal_values(getattr(a, f), getattr(b, f)) for f in ("labels", "stats", "centroids"))
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    return a is b or (type(a) is type(b) and a == b)


def describe_snapshot(run: ElementRun, snapshot: Snapshot, after: StepResult | None = None) -> str:
    """The snapshot in spec vocabulary: buffer and memory symbols with their values; memory fields
    still at the spec's initial value say so (what is left is what the counterexample needs). With
    ``after``, also the outputs and memory fields the step wrote for instant i+1."""
    try:
        initial = run.initial_memory()
    except Exception:  # the description must not fail where the memory cannot be built
        initial = {}
    unchanged = {k: v for k, v in snapshot.memory.items() if k in initial and equal_values(v, initial[k])}
    return _invariants.describe_step(run.instance, snapshot.inputs, snapshot.memory, unchanged,
                                     None if after is None else after.outputs,
                                     None if after is None else after.memory, run.behaviour or None)
