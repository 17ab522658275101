"""The properties every step of a generated element must have, whatever the spec: it raises
nothing (a missing value is the spec's to handle, with ``??``), every value it writes is of its
declared type and shape, it is deterministic, and the fused step the compiler generates computes
what the functions compute one by one; and the properties the spec states of it, its invariants
(each under its assumption). A violation names buffers and memory by their spec symbols."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from easpec.runtime import invariants as _invariants
from easpec.runtime.invariants import describe_value
from easpec.runtime.value_types import BufferTypeError
from easpec.runtime.values import Record, Segments

from . import _generated
from .stepping import ElementRun, Snapshot, StepResult

__all__ = ["TARGETS_AGREE", "Parting", "PropertyViolation", "check_step", "equal_values", "describe_exactly",
           "describe_value", "describe_snapshot", "first_difference"]


class PropertyViolation(AssertionError):
    """A step broke a property; ``run`` and ``snapshot`` say where, ``prop`` which one; ``target``
    which step broke it: the Python one (``"python"``), its C++ twin (``"cpp"``), or the two
    together (``"both"``: they do not agree, ``parting`` says where they part)."""

    def __init__(self, run: ElementRun, snapshot: Snapshot, prop: str, message: str,
                 where: str | None = None, after: StepResult | None = None, target: str = "python",
                 parting: Parting | None = None) -> None:
        self.run, self.snapshot, self.prop, self.message, self.where = run, snapshot, prop, message, where
        self.after = after  # for an invariant: the step it does not hold of
        self.target, self.parting = target, parting
        super().__init__(self.report())

    @property
    def title(self) -> str:
        """The property, and which step broke it when it is the C++ one."""
        return self.prop + (" (the C++ step)" if self.target == "cpp" else "")

    def counterexample(self) -> str:
        """The snapshot in spec vocabulary, and where the targets part if they do."""
        text = describe_snapshot(self.run, self.snapshot, self.after)
        return text if self.parting is None else text + "\n" + self.parting.describe()

    def report(self) -> str:
        head = f"{self.where + ': ' if self.where else ''}{self.run.label}: {self.title}: {self.message}"
        return head + "\n" + self.counterexample()


@dataclass(frozen=True)
class Parting:
    """The first place where the Python step and its C++ twin part on a snapshot: an output buffer
    or memory field (``kind`` "output" or "memory", ``slot``, its spec ``symbol``), the count of a
    ``??`` fallback ("fallbacks", the site's line as ``symbol``), or an exception raised by one
    and not the other, or of another type ("exception"); the two values as described, the spec
    line that wrote the value (``where``) and, for arrays and reals, the first entry that differs
    at full precision (``entry``)."""

    kind: str
    slot: str | None
    symbol: str
    python: str
    cpp: str
    where: str | None = None
    entry: str | None = None

    def describe(self) -> str:
        """The lines a counterexample ends with: the field, the spec line, the two values."""
        if self.kind in ("output", "memory"):
            head = f"{self.kind} {self.symbol}{'   (written at ' + self.where + ')' if self.where else ''}"
        elif self.kind == "exception" and self.where:
            head = f"{self.symbol}   (the Python step raised at {self.where})"
        else:  # "exception", or "?? fallbacks at FILE:LINE"
            head = self.symbol
        lines = ["  where the targets part:", f"    {head}",
                 f"      Python: {_indent(self.python, 14)}", f"      C++:    {_indent(self.cpp, 14)}"]
        if self.entry:
            lines.append(f"      {self.entry}")
        return "\n".join(lines)

    def as_json(self) -> dict:
        return {"kind": self.kind, "field": self.symbol, "slot": self.slot, "written_at": self.where,
                "python": self.python, "cpp": self.cpp, "entry": self.entry}


def _indent(text: str, by: int) -> str:
    return text.replace("\n", "\n" + " " * by)


def check_step(run: ElementRun, snapshot: Snapshot) -> StepResult:
    """Step ``run`` from ``snapshot`` and check the properties; returns the (fused) step's result
    or raises :class:`PropertyViolation`. A run with a C++ twin (``run.cpp``) has the same
    properties checked of the C++ step, and "targets agree": the two steps give the same outputs,
    memory writes and ``??`` fallbacks, bit for bit (NaN equal to NaN), or raise the same type of
    exception."""
    first, cpp_outcome = _first_steps(run, snapshot)
    _check_types(run, snapshot, first)
    again = _guarded(run, snapshot, fused=True)
    _compare(run, snapshot, first, again, "determinism", "the same snapshot gave a different {what}")
    separate = None
    if run.fused:
        separate = _guarded(run, snapshot, fused=False)
        _compare(run, snapshot, separate, first, "fused step",
                 f"{run.fused} gave a different {{what}} than {', '.join(run.functions)} one by one")
    if isinstance(cpp_outcome, Exception):  # the Python step raised nothing
        raise _exceptions_part(run, snapshot, None, cpp_outcome) from cpp_outcome
    if cpp_outcome is not None:
        _check_types(run, snapshot, cpp_outcome, "cpp")
        cpp_again = _guarded(run, snapshot, fused=True, target="cpp")
        _compare(run, snapshot, cpp_outcome, cpp_again, "determinism", "the same snapshot gave a different {what}",
                 "cpp")
        _check_agreement(run, snapshot, first, cpp_outcome)
        if separate is not None:
            _compare(run, snapshot, separate, cpp_outcome, "fused step",
                     f"the C++ {run.fused} gave a different {{what}} than {', '.join(run.functions)} "
                     "(Python) one by one", "cpp")
    _check_invariants(run, snapshot, first)
    if cpp_outcome is not None:
        _check_invariants(run, snapshot, cpp_outcome, "cpp")
    _check_guards(run, snapshot, first)
    return first


TARGETS_AGREE = "targets agree"


def _first_steps(run: ElementRun, snapshot: Snapshot) -> tuple[StepResult, StepResult | Exception | None]:
    """The Python step from ``snapshot`` and, when the run has one, its C++ twin's result or the
    exception it raised. The Python step raising is "no exception" when the C++ step raises the
    same type of exception (they agree), else "targets agree"."""
    try:
        first = run.step(snapshot, fused=True)
    except Exception as exc:  # any exception out of generated code is a finding
        if run.cpp is not None:
            try:
                run.step(snapshot, target="cpp")
            except Exception as cpp_exc:
                if type(cpp_exc) is not type(exc):
                    raise _exceptions_part(run, snapshot, exc, cpp_exc) from exc
            else:
                raise _exceptions_part(run, snapshot, exc, None) from exc
        raise PropertyViolation(run, snapshot, "no exception", f"{type(exc).__name__}: {exc}",
                                _generated.spec_location(exc)) from exc
    if run.cpp is None:
        return first, None
    try:
        return first, run.step(snapshot, target="cpp")
    except Exception as cpp_exc:  # said once the Python step's own properties are checked
        return first, cpp_exc


def _exceptions_part(run: ElementRun, snapshot: Snapshot, exc: Exception | None,
                     cpp_exc: Exception | None) -> PropertyViolation:
    def said(e: Exception | None) -> str:
        return "raised nothing" if e is None else f"raised {type(e).__name__}: {e}"

    where = None if exc is None else _generated.spec_location(exc)
    parting = Parting("exception", None, "exception", said(exc), said(cpp_exc), where)
    return PropertyViolation(run, snapshot, TARGETS_AGREE,
                             f"the Python step {said(exc)}{' (at ' + where + ')' if where else ''}; "
                             f"the C++ step {said(cpp_exc)}", where, target="both", parting=parting)


def _check_agreement(run: ElementRun, snapshot: Snapshot, py: StepResult, cpp: StepResult) -> None:
    """Targets agree: the first output buffer, then memory field, then ``??`` site where the C++
    step's result is not the Python one's, bit for bit, is a violation naming it, both values and
    the spec line that wrote it."""
    inst = run.instance
    out_at, mem_at = _invariants.written_at(inst, run.behaviour or None)
    for kind, x, y, symbols, lines in (("output", py.outputs, cpp.outputs, inst.buffers, out_at),
                                       ("memory", py.memory, cpp.memory, inst.memory_symbols, mem_at)):
        for k in [*x, *(k for k in y if k not in x)]:
            if k in x and k in y and equal_values(x[k], y[k]):
                continue
            symbol = symbols.get(k, k)
            a = describe_exactly(x[k]) if k in x else "(not written)"
            b = describe_exactly(y[k]) if k in y else "(not written)"
            entry = first_difference(x[k], y[k]) if k in x and k in y else None
            where = lines.get(k)
            raise PropertyViolation(run, snapshot, TARGETS_AGREE,
                                    f"the Python and the C++ step part at {kind} {symbol}", where, target="both",
                                    parting=Parting(kind, k, symbol, a, b, where, entry))
    for site in sorted(set(py.fallbacks) | set(cpp.fallbacks)):
        a, b = py.fallbacks.get(site, 0), cpp.fallbacks.get(site, 0)
        if a != b:
            raise PropertyViolation(run, snapshot, TARGETS_AGREE,
                                    f"the Python and the C++ step part at the ?? fallbacks of {site}", site,
                                    target="both",
                                    parting=Parting("fallbacks", None, f"?? fallbacks at {site}", f"{a} times",
                                                    f"{b} times", site))


def describe_exactly(v: Any) -> str:
    """A value as :func:`describe_value` gives it, but every float in as many digits as tell it
    from its neighbours (two values 1 ulp apart read differently)."""
    if isinstance(v, np.ndarray) and v.dtype.kind in "fc":
        return np.array2string(v, separator=", ", floatmode="unique", max_line_width=100)
    if isinstance(v, Record):
        return "{" + ", ".join(f"{k}: {describe_exactly(x)}" for k, x in v.items()) + "}"
    if isinstance(v, tuple):
        return "(" + ", ".join(describe_exactly(x) for x in v) + ")"
    return describe_value(v)


def first_difference(a: Any, b: Any, path: str = "") -> str | None:
    """Where two values that are not :func:`equal_values` first differ, at full precision: an
    array's first entry (with how many units in the last place apart), a record's field, a
    tuple's item, or the types; None when they are equal."""
    if equal_values(a, b):
        return None
    if isinstance(a, Record) and isinstance(b, Record) and tuple(a) == tuple(b):
        return next((d for k in a if (d := first_difference(a[k], b[k], f"{path}.{k}")) is not None), None)
    if isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b):
        return next((d for i, (u, v) in enumerate(zip(a, b))
                     if (d := first_difference(u, v, f"{path}[{i}]")) is not None), None)
    if isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape:
        differs = ~((a == b) | (np.isnan(a) & np.isnan(b))) if a.dtype.kind in "fc" else a != b
        index = tuple(int(i) for i in np.argwhere(differs)[0])
        u, v = a[index], b[index]
        at = f"{path}[{', '.join(map(str, index))}]"
        return f"entry {at.lstrip('.')}: {_exact(u)} (Python) vs {_exact(v)} (C++){_ulps(u, v)}"
    if isinstance(a, float) and isinstance(b, float):
        return f"{'value ' + path.lstrip('.') if path else 'value'}: {_exact(a)} (Python) vs {_exact(b)} (C++)" \
               f"{_ulps(a, b)}"
    what = f"{path.lstrip('.')}: " if path else ""
    return f"{what}{type(a).__name__} {a!r} (Python) vs {type(b).__name__} {b!r} (C++)"


def _ordered(f: np.float64) -> int:
    """A float64's place in the order of all float64 values (adjacent values: adjacent ints)."""
    i = int(np.array(f).view(np.int64))
    return i if i >= 0 else -(i & 0x7FFFFFFFFFFFFFFF)


def _exact(v: Any) -> str:
    return repr(float(v)) if isinstance(v, (float, np.floating)) else repr(v.item() if hasattr(v, "item") else v)


def _ulps(u: Any, v: Any) -> str:
    """How many float64 values lie between two finite floats (", N ulp apart"), else nothing."""
    if not isinstance(u, (float, np.floating)) or not isinstance(v, (float, np.floating)):
        return ""
    x, y = np.float64(u), np.float64(v)
    if not (np.isfinite(x) and np.isfinite(y)):
        return ""
    n = abs(_ordered(x) - _ordered(y))
    return f", {n} ulp{'s' * (n != 1)} apart"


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


def _check_invariants(run: ElementRun, snapshot: Snapshot, result: StepResult, target: str = "python") -> None:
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
                                    _generated.spec_location(exc.error) or info.where, result, target) from None
        result.required[info.name] = holds is not None
        result.defaulted[info.name] = holds is not None and bool(defaults)
        if holds is False:
            assuming = f"\n  assuming {info.assumes}, which holds" if info.assumes else ""
            raise PropertyViolation(run, snapshot, f"invariant {info.name}",
                                    f"invariant {info.name} does not hold:\n  {info.text}{assuming}", info.where, result,
                                    target)


def _guarded(run: ElementRun, snapshot: Snapshot, fused: bool, target: str = "python") -> StepResult:
    try:
        return run.step(snapshot, fused=fused, target=target)
    except Exception as exc:  # any exception out of generated code is a finding
        raise PropertyViolation(run, snapshot, "no exception", f"{type(exc).__name__}: {exc}",
                                _generated.spec_location(exc), target=target) from exc


def _check_types(run: ElementRun, snapshot: Snapshot, result: StepResult, target: str = "python") -> None:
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
                                    f"{'written but not declared: ' + ', '.join(extra) if extra else ''}",
                                    target=target)
        for k, v in written.items():
            try:
                types[k].check(v, f"{kind} {symbols.get(k, k)}")
            except BufferTypeError as exc:
                symbol, where = _writer(run, kind, k)
                raise PropertyViolation(run, snapshot, "declared type", f"{exc} (written by {symbol})",
                                        where, target=target) from None


def _writer(run: ElementRun, kind: str, slot: str) -> tuple[str, str | None]:
    """The running function that writes an output buffer or memory field, and its spec line."""
    for f in run.functions:
        symbol, outs, mems = _generated.function_writes(run.definition, f)
        if slot in (outs if kind == "output" else mems):
            return symbol, _generated.function_line(run.definition, f)
    return "?", None


def _compare(run: ElementRun, snapshot: Snapshot, a: StepResult, b: StepResult, prop: str, message: str,
             target: str = "python") -> None:
    inst = run.instance
    for kind, x, y, symbols in (("output", a.outputs, b.outputs, inst.buffers),
                                ("memory", a.memory, b.memory, inst.memory_symbols)):
        for k in sorted(set(x) | set(y)):
            if k not in x or k not in y or not equal_values(x[k], y[k]):
                raise PropertyViolation(
                    run, snapshot, prop,
                    message.format(what=f"{kind} {symbols.get(k, k)}") +
                    f": {describe_value(x.get(k))} vs {describe_value(y.get(k))}", target=target)
    if a.fallbacks != b.fallbacks:
        raise PropertyViolation(run, snapshot, prop, message.format(what="count of ?? fallbacks") +
                                f": {a.fallbacks} vs {b.fallbacks}", target=target)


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
