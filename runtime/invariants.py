"""The invariants a spec states of its elements' steps, evaluated on one step, and the step
described in the spec's vocabulary: what ``spec-test`` (on drawn snapshots) and ``spec-run`` (at
every step of the closed loop) share. The generated methods' calling convention is known here only."""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from .agent import ElementDefinition, ElementInstance, FallbackCounter, InvariantInfo, StepContext
from .values import Record, Segments

__all__ = ["CompiledChecks", "InvariantFailure", "applicable", "check_step", "compiled_checks", "evaluate",
           "evaluate_all", "describe_value", "describe_step"]


class InvariantFailure(Exception):
    """Evaluating an invariant (or its assumption) raised ``error``."""

    def __init__(self, info: InvariantInfo, error: BaseException) -> None:
        self.info, self.error = info, error
        super().__init__(f"invariant {info.name} ({info.where}) raised {type(error).__name__}: {error}")


def applicable(definition: type[ElementDefinition], behaviour: str | None) -> tuple[InvariantInfo, ...]:
    """The invariants required of a step of ``definition`` computing ``behaviour`` (None or "":
    an element without behaviours): the element's own and those of that behaviour."""
    return tuple(i for i in definition.invariants.values() if i.applies(behaviour))


def evaluate(definition: type[ElementDefinition], info: InvariantInfo, x: Mapping[str, Any],
             m: Mapping[str, Any], y: Mapping[str, Any], n: Mapping[str, Any], period: float,
             fallbacks: FallbackCounter | None = None) -> bool | None:
    """Whether invariant ``info`` holds of the step from inputs ``x`` and memory ``m`` at instant i
    to outputs ``y`` and memory ``n`` (the whole memory) at i+1; None when its assumption does not
    hold of ``x``, ``m`` (nothing is required). Its ``??`` fallbacks are not the run's: they are
    counted in ``fallbacks`` when given (a step an invariant decided by a default says little).
    Raises :class:`InvariantFailure` when the evaluation raises."""
    return _evaluate(definition, info, _record(x), _record(m), _record(y), _record(n),
                     StepContext(period, fallbacks if fallbacks is not None else FallbackCounter()))


def evaluate_all(definition: type[ElementDefinition], infos: tuple[InvariantInfo, ...], x: Mapping[str, Any],
                 m: Mapping[str, Any], y: Mapping[str, Any], n: Mapping[str, Any],
                 period: float) -> list[tuple[InvariantInfo, bool | None, InvariantFailure | None]]:
    """:func:`evaluate` for each of ``infos`` on one step (its records built once): each with
    its result, or False and the failure when it raised."""
    xs, ms, ys, ns = _record(x), _record(m), _record(y), _record(n)
    ctx = StepContext(period, FallbackCounter())
    results: list[tuple[InvariantInfo, bool | None, InvariantFailure | None]] = []
    for info in infos:
        try:
            results.append((info, _evaluate(definition, info, xs, ms, ys, ns, ctx), None))
        except InvariantFailure as exc:
            results.append((info, False, exc))
    return results


def check_step(definition: type[ElementDefinition], behaviour: str, infos: tuple[InvariantInfo, ...],
               x: Record, m: Record, y: Mapping[str, Any], n: Record,
               period: float) -> list[tuple[InvariantInfo, bool | None, InvariantFailure | None]]:
    """:func:`evaluate_all` of the invariants a step of ``behaviour`` requires (``infos``, as
    :func:`applicable` gives them), through the method the compiler generated to check them
    together (``definition.checks``): one call, no fallback counted. If it raises, each is
    evaluated on its own, to say which raised."""
    checks = compiled_checks(definition, behaviour, infos, period)
    if checks is None:
        return evaluate_all(definition, infos, x, m, y, n, period)
    ys = Record.of(dict(y)) if not isinstance(y, Record) else y
    try:
        verdicts = checks(x, m, ys, n)
    except Exception:
        return evaluate_all(definition, infos, x, m, ys, n, period)
    return [(info, verdict, None) for info, verdict in zip(infos, verdicts)]


def compiled_checks(definition: type[ElementDefinition], behaviour: str,
                    infos: tuple[InvariantInfo, ...], period: float) -> "CompiledChecks | None":
    """The generated methods checking ``infos`` on a step of ``behaviour`` and the context they
    run in, for a caller checking every step (a monitor): None when the definition's table does
    not give exactly those (then :func:`evaluate_all`)."""
    checks = _compiled_checks(definition, behaviour, infos)
    return None if checks is None else CompiledChecks(checks, _quiet(period))


class CompiledChecks:
    """The generated check methods of one step's invariants (:func:`compiled_checks`): calling
    it on a step gives each invariant's verdict, in order (None: its assumption does not hold),
    or raises what a check raised."""

    __slots__ = ("checks", "ctx")

    def __init__(self, checks: tuple, ctx: StepContext) -> None:
        self.checks, self.ctx = checks, ctx

    def __call__(self, x: Record, m: Record, y: Record, n: Record) -> list:
        ctx = self.ctx
        if len(self.checks) == 1:
            return list(self.checks[0](x, m, y, n, ctx, ctx))
        return [v for check in self.checks for v in check(x, m, y, n, ctx, ctx)]


def _compiled_checks(definition: type[ElementDefinition], behaviour: str,
                     infos: tuple[InvariantInfo, ...]) -> tuple | None:
    """The generated methods checking ``infos`` on a step of ``behaviour``, in order (None: the
    definition's table does not give exactly those); kept per definition and behaviour."""
    key = (definition, behaviour)
    found = _CHECKS.get(key, _CHECKS)
    if found is _CHECKS:
        calls = definition.checks.get(behaviour, ())
        names = tuple(name for c in calls for name in c.invariants)
        found = tuple(getattr(definition, c.method) for c in calls) \
            if calls and names == tuple(i.name for i in infos) else None
        _CHECKS[key] = found
    return found


def _quiet(period: float) -> StepContext:
    """The context of a compiled check: the element's period, its fallbacks counted nowhere (those
    of an assumption never are; those of what holds are not the run's), at time 0 as
    :func:`evaluate_all` gives it."""
    ctx = _QUIET.get(period)
    if ctx is None:
        ctx = _QUIET[period] = StepContext(period, _UNCOUNTED)
    return ctx


def _evaluate(definition: type[ElementDefinition], info: InvariantInfo, x: Record, m: Record, y: Record,
              n: Record, ctx: StepContext) -> bool | None:
    try:  # the assumption's ?? defaults choose the steps; only those of what holds are counted
        if info.assume is not None and not getattr(definition, info.assume)(x, m, StepContext(ctx.period, _UNCOUNTED)):
            return None
        return bool(getattr(definition, info.holds)(x, m, y, n, ctx))
    except Exception as exc:  # an invariant that cannot be evaluated is a finding, at its line
        raise InvariantFailure(info, exc) from exc


class _Uncounted(FallbackCounter):
    """The fallbacks of an assumption: not counted anywhere (one shared, stateless)."""

    def count(self, site: str) -> None:
        pass


_UNCOUNTED = _Uncounted()
_QUIET: dict[float, StepContext] = {}
_CHECKS: dict = {}  # (definition, behaviour) -> its compiled checks (None: none that fit)


def _record(values: Mapping[str, Any]) -> Record:
    return values if isinstance(values, Record) else Record(dict(values))


def describe_value(v: Any) -> str:
    """A value as a reader of the spec would want to see it (images summarised)."""
    if v is None:
        return "none"
    if isinstance(v, np.ndarray):
        if v.dtype == np.uint8 and v.ndim >= 2:
            return f"{'image' if v.ndim == 3 else 'binary'} {'x'.join(map(str, v.shape))} uint8" \
                   f" (mean {np.round(v.reshape(-1, *v.shape[2:]).mean(axis=0), 1).tolist()})"
        return np.array2string(v, precision=6, separator=", ", suppress_small=True, max_line_width=100)
    if isinstance(v, Record):
        return "{" + ", ".join(f"{k}: {describe_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, tuple):
        return "(" + ", ".join(describe_value(x) for x in v) + ")"
    if isinstance(v, Segments):
        return f"segments ({len(v)})"
    return repr(v)


def describe_step(instance: ElementInstance, inputs: Mapping[str, Any], memory: Mapping[str, Any],
                  initial: Mapping[str, Any] | None = None, outputs: Mapping[str, Any] | None = None,
                  written: Mapping[str, Any] | None = None, behaviour: str | None = None) -> str:
    """A step in spec vocabulary: buffer and memory symbols with their values at instant i (memory
    fields still at ``initial`` say so), and, when given, the outputs and the memory fields
    ``written`` at i+1, each with the spec line that wrote it (under ``behaviour``: its functions')."""
    initial = initial or {}
    out_at, mem_at = written_at(instance, behaviour)
    lines = ["  inputs at instant i:"]
    lines += [f"    {instance.buffers.get(k, k)} = {_indent(describe_value(v))}" for k, v in inputs.items()]
    lines += ["    (none)"] * (not inputs)
    lines.append("  memory at instant i:")
    lines += [f"    {instance.memory_symbols.get(k, k)} = {_indent(describe_value(v))}"
              f"{'   (initial value)' if k in initial and _same(v, initial[k]) else ''}"
              for k, v in memory.items()]
    lines += ["    (none)"] * (not memory)
    if outputs is not None:
        lines.append("  outputs at instant i+1:")
        lines += [f"    {instance.buffers.get(k, k)} = {_indent(describe_value(v))}{_at(out_at, k)}"
                  for k, v in outputs.items()]
    if written:
        lines.append("  memory written for instant i+1:")
        lines += [f"    {instance.memory_symbols.get(k, k)} = {_indent(describe_value(v))}{_at(mem_at, k)}"
                  for k, v in written.items()]
    return "\n".join(lines)


def written_at(instance: ElementInstance, behaviour: str | None = None) -> tuple[dict[str, str], dict[str, str]]:
    """Where the element's functions (under ``behaviour``: those it runs) write each output and
    memory field: slot -> the spec lines (file:line, several when several functions write it)."""
    d = instance.definition
    slots = instance.behaviours.get(behaviour, tuple(d.functions)) if behaviour else tuple(d.functions)
    outputs: dict[str, str] = {}
    memory: dict[str, str] = {}
    for slot in slots:
        info = d.functions.get(slot)
        if info is None:
            continue
        for table, lines in ((outputs, info.output_lines), (memory, info.memory_lines)):
            for k, where in lines.items():
                table[k] = where if k not in table or table[k] == where else f"{table[k]}, {where}"
    return outputs, memory


def _at(lines: Mapping[str, str], slot: str) -> str:
    return f"   (written at {lines[slot]})" if slot in lines else ""


def _same(a: Any, b: Any) -> bool:
    """Whether a memory value is still its initial one (arrays by entries)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape and \
            a.dtype == b.dtype and bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(u, v) for u, v in zip(a, b))
    try:
        return a is b or (type(a) is type(b) and bool(a == b))
    except Exception:
        return False


def _indent(text: str) -> str:
    return text.replace("\n", "\n      ")
