"""The plan's instants, compiled: for each set of elements that are due together, one function
of straight-line Python that does what :meth:`Scheduler.tick <easpec.runtime.scheduler.Scheduler.tick>`
does for them, with what the plan fixes written out (which elements, which input buffers with
which age limits, which links) instead of worked out again at every instant.

At one instant (the paper's i -> i+1), in the plan's order (declaration order):

1. compute: every due element that may run (every run condition holds: a fault may hang an
   element) and is ready (its inputs that are not optional hold values), from the snapshot at i (a
   device takes its command and gives its reading), after the hooks before the compute (remote
   steps start there);
2. commit: their outputs and memory, read-only, for i+1 (a task's switch of behaviour with them);
3. transport: the links out of those that ran, to their consumers' input buffers;
4. the scheduler's after-transport hooks.

The clocks stay the scheduler's (a heap of next ticks, which may be moved by hand): which
elements are due is found there, and the function of that set is compiled the first time it
occurs (an agent has a handful: one per pattern of its clocks). Elements are referred to by
position, buffers by ``repr`` of their slots: no text of a spec becomes code. ``source`` keeps
the text, for a reader (:meth:`Scheduler.instant_source`) and for the tracebacks.

What the compiled instants do not cover, the scheduler's interpreted tick does (debug mode,
recorded named values); the equivalence of the two is tested (tests/test_instants.py) on every
behaviour of the shipped specs, the system of both agents, drawn clocks, hung elements and hooks.
"""
from __future__ import annotations

import linecache
import time
from dataclasses import dataclass
from heapq import heappush
from typing import Any, Callable, Mapping, NamedTuple

from numpy import ndarray

from .element_state import ElementState, StepRecord
from .primitives import freeze, non_finite
from .values import Record


class InstantParts(NamedTuple):
    """What the scheduler gives the compiled instants to run with (its own state, lent): the
    scheduler itself (its public ``on_commit``, ``step_seconds``; its hooks' argument), the
    element states and step contexts by slot, each element's required inputs, each producer's
    routes ((producer, output, consumer, input) states and slots), whose commits are recorded
    (None: all), the heap of next ticks and the declaration order, the hooks after the transport
    and before the compute, the run conditions, the elements' views, and the scheduler's own
    bookkeeping, shared with its interpreted tick."""

    scheduler: Any
    states: Mapping[str, ElementState]
    contexts: Mapping[str, Any]
    required: Mapping[str, tuple[str, ...]]
    routes: Mapping[str, tuple]
    recorded: frozenset[str] | None
    clock: list
    order: Mapping[str, int]
    after_transport: list
    before_compute: list
    run_conditions: list  # (scheduler, element view) -> whether it may run (a hung element may not)
    views: Mapping[str, Any]  # element slot -> its ElementView (what the hooks before the compute get)
    count_stale: Callable[[str, str], None]
    count_non_finite: Callable[[str, str], None]
    step_error: Callable
    transition: Callable
    switch: Callable
    compute_each: Callable


@dataclass(frozen=True)
class CompiledInstant:
    """The function running one set of due elements at an instant (``run(now_us)`` -> the slots
    of those that ran) and its source."""

    elements: tuple[str, ...]
    run: Callable[[int], list[str]]
    source: str


def compile_instant(parts: InstantParts, slots: tuple[str, ...]) -> CompiledInstant:
    """The function of the instants at which exactly ``slots`` (in declaration order) tick."""
    w = _Writer(parts, [parts.states[s] for s in slots])
    source = w.source()
    filename = f"<easpec instant of {', '.join(slots)}>"
    code = compile(source, filename, "exec")
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    namespace: dict[str, Any] = dict(w.bound)
    exec(code, namespace)  # the text is the writer's own: slots only as repr'd literals
    return CompiledInstant(slots, namespace["instant"], source)


class _Writer:
    """Writes one instant's function; ``bound`` are the objects its names stand for."""

    def __init__(self, parts: InstantParts, due: list[ElementState]) -> None:
        self.parts = parts
        self.due = due
        self.lines: list[str] = []
        self.bound: dict[str, Any] = {
            "sched": parts.scheduler, "Record": Record, "ndarray": ndarray, "freeze": freeze,
            "non_finite": non_finite, "StepRecord": StepRecord, "heappush": heappush,
            "perf_counter": time.perf_counter, "clock": parts.clock, "order": parts.order,
            "stale": parts.count_stale, "count_non_finite": parts.count_non_finite, "step_error": parts.step_error,
            "transition": parts.transition, "switch": parts.switch, "compute_each": parts.compute_each,
            "after_transport": parts.after_transport, "before_compute": parts.before_compute,
            "run_conditions": parts.run_conditions,
        }

    def say(self, depth: int, text: str) -> None:
        self.lines.append("    " * depth + text)

    def source(self) -> str:
        symbols = ", ".join(e.instance.symbol for e in self.due)
        self.say(0, "def instant(now):")
        self.say(1, f'"""{_safe(symbols)} at one instant."""')
        self.say(1, "timed = sched.step_seconds")
        self.say(1, "on_commit = sched.on_commit")
        self.say(1, "ran = []")
        for k, e in enumerate(self.due):
            self.bound[f"s{k}"] = e
            self.bound[f"ctx{k}"] = self.parts.contexts[e.instance.slot]
            self.bound[f"view{k}"] = self.parts.views[e.instance.slot]
        self.say(1, "# ---- which are ready (a device always; a virtual element once its inputs hold values) ----")
        for k, e in enumerate(self.due):
            self._ready(k, e)
        self.say(1, "if before_compute:  # (steps computed elsewhere start here, to overlap)")
        self.say(2, "views = [view for view, ready in (" + "".join(f"(view{k}, ready{k}), " for k in range(len(self.due)))
                 + ") if ready]")
        self.say(2, "if views:")
        self.say(3, "for hook in before_compute:")
        self.say(4, "hook(sched, views)")
        self.say(1, "# ---- compute, from the snapshot at i ----")
        for k, e in enumerate(self.due):
            self._compute(k, e)
        self.say(1, "# ---- commit, for i+1 ----")
        for k, e in enumerate(self.due):
            self._commit(k, e)
        self.say(1, "# ---- transport, between steps ----")
        for k, e in enumerate(self.due):
            self._transport(k, e)
        self.say(1, "for hook in after_transport:")
        self.say(2, "hook(sched)")
        self.say(1, "# ---- the next ticks ----")
        for k, e in enumerate(self.due):
            slot = repr(e.instance.slot)
            self.say(1, f"s{k}.next_tick_us += {int(e.instance.period_us)}")
            self.say(1, f"heappush(clock, (s{k}.next_tick_us, order[{slot}], {slot}))")
        self.say(1, "return ran")
        return "\n".join(self.lines) + "\n"

    # ---- compute ----
    def _ready(self, k: int, e: ElementState) -> None:
        """Every run condition, each evaluated (each may count what it held back), then the inputs
        that are not optional: as Scheduler._may_run."""
        required = () if e.device is not None else self.parts.required[e.instance.slot]
        checks = ["(not run_conditions or all([c(sched, view%d) for c in run_conditions]))" % k]
        checks += [f"s{k}.inputs[{s!r}] is not None" for s in required]
        self.say(1, f"ready{k} = " + " and ".join(checks) + f"  # {_safe(e.instance.symbol)}")

    def _compute(self, k: int, e: ElementState) -> None:
        inst = e.instance
        self.say(1, f"# {_safe(inst.symbol)} ({inst.definition.kind})")
        if e.device is not None:
            self._compute_device(k, e)
            return
        self.say(1, f"if ready{k}:")
        depth = 2
        d = inst.definition
        self.say(depth, f"x{k} = dict(s{k}.inputs)")
        for slot, limit in d.max_age_us.items():
            self.say(depth, f"if x{k}[{slot!r}] is not None and now - s{k}.input_times.get({slot!r}, now) > {int(limit)}:")
            self.say(depth + 1, f"x{k}[{slot!r}] = None")
            self.say(depth + 1, f"stale({inst.slot!r}, {slot!r})")
        self.say(depth, f"examined = s{k}.examined")
        for slot in d.inputs:
            self.say(depth, f"v = x{k}[{slot!r}]")
            self.say(depth, "if v is not None:")
            self.say(depth + 1, f"known = examined.get({slot!r})")
            self.say(depth + 1, "if known is None or known[0] is not v:")
            self.say(depth + 2, f"known = examined[{slot!r}] = (v, non_finite(v))")
            self.say(depth + 1, "if known[1]:")
            self.say(depth + 2, f"count_non_finite({inst.slot!r}, {slot!r})")
        self.say(depth, f"X{k} = Record.of(x{k})")
        self.say(depth, f"M{k} = s{k}.memory_snapshot")
        self.say(depth, f"if M{k} is None:")
        self.say(depth + 1, f"M{k} = s{k}.memory_record()")
        self.say(depth, f"ctx{k}.now_us = now")
        self.say(depth, "if timed is not None:")
        self.say(depth + 1, "t0 = perf_counter()")
        self.say(depth, f"functions = s{k}.functions")
        self.say(depth, "if len(functions) == 1:  # a fused step (or a single function)")
        self.say(depth + 1, "try:")
        self.say(depth + 2, f"y{k}, n{k} = functions[0][1](X{k}, M{k}, ctx{k})")
        self.say(depth + 1, "except Exception as exc:")
        self.say(depth + 2, f"raise step_error(s{k}, functions[0][0], exc) from exc")
        self.say(depth, "else:")
        self.say(depth + 1, f"y{k}, n{k} = compute_each(s{k}, X{k}, M{k}, ctx{k})")
        self.say(depth, "if timed is not None:")
        self.say(depth + 1, f"timed[{inst.slot!r}] += perf_counter() - t0")
        if e.task is not None:
            self.say(depth, f"s{k}.task.pending = transition(s{k}, X{k}, M{k}, ctx{k})")

    def _compute_device(self, k: int, e: ElementState) -> None:
        d = e.instance.definition
        self.bound[f"dev{k}"] = e.device
        self.say(1, f"if ready{k}:")
        for slot in d.inputs:
            self.say(2, f"v = s{k}.inputs[{slot!r}]")
            self.say(2, "if v is not None:")
            self.say(3, f"dev{k}.write(v)")
        if not d.outputs:
            self.say(2, f"y{k} = {{}}")
            return
        self.say(2, f"reading = dev{k}.read()")
        self.say(2, "if isinstance(reading, dict) and not isinstance(reading, Record):")
        self.say(3, "reading = Record(reading)")
        self.say(2, f"y{k} = {{" + ", ".join(f"{s!r}: reading" for s in d.outputs) + "}")

    # ---- commit ----
    def _commit(self, k: int, e: ElementState) -> None:
        inst = e.instance
        device = e.device is not None
        self.say(1, f"if ready{k}:  # {_safe(inst.symbol)}")
        if device:
            self.say(2, f"n{k} = {{}}")
        recorded = self.parts.recorded is None or inst.slot in self.parts.recorded
        if recorded:
            self.say(2, f"behaviour = s{k}.plan.behaviour  # (before a switch)")
        for values in (f"y{k}", f"n{k}") if not device else (f"y{k}",):
            self.say(2, f"for v in {values}.values():")
            self.say(3, "if type(v) is ndarray:")
            self.say(4, "v.setflags(write=False)")
            self.say(3, "else:")
            self.say(4, "freeze(v)")
        self.say(2, f"s{k}.outputs.update(y{k})")
        self._committed(k, e)
        if not device:
            self.say(2, f"if n{k}:")
            self.say(3, f"s{k}.memory.update(n{k})")
            self.say(3, f"s{k}.memory_snapshot = None")
        self.say(2, f"s{k}.step += 1")
        if e.task is not None:
            self.say(2, f"if s{k}.task.pending is not None:")
            self.say(3, f"switch(s{k}, now)")
        self.say(2, f"ran.append({inst.slot!r})")
        if recorded:
            self.say(2, "if on_commit is not None:")
            snapshot = "None, None" if device else f"X{k}, M{k}"
            self.say(3, f"on_commit(StepRecord({inst.slot!r}, now, s{k}.step, y{k}, n{k}, behaviour, {snapshot}))")

    def _committed(self, k: int, e: ElementState) -> None:
        """:meth:`ElementState.committed`, written out for an element whose step is fixed (a
        task's changes with its state: then the method itself)."""
        if e.task is not None:
            self.say(2, f"s{k}.committed(y{k}, now)")
            return
        self.say(2, f"times, origins = s{k}.output_times, s{k}.output_origins")
        self.say(2, f"for key in y{k}:")
        self.say(3, "times[key] = now")
        self.say(3, "origins[key] = now")
        if e.plan.origins:
            self.say(2, f"received = s{k}.input_origins")
        for out, reads in e.plan.origins:  # the oldest origin of the inputs behind it
            self.say(2, f"if {out!r} in y{k}:")
            self.say(3, "oldest = now")
            for r in reads:
                self.say(3, f"t = received.get({r!r}, -1)")
                self.say(3, "if 0 <= t < oldest:")
                self.say(4, "oldest = t")
            self.say(3, f"origins[{out!r}] = oldest")
        self.say(2, f"if s{k}.fresh:")
        self.say(3, f"s{k}.fresh.clear()")

    # ---- transport ----
    def _transport(self, k: int, e: ElementState) -> None:
        routes = self.parts.routes.get(e.instance.slot, ())
        if not routes:
            return
        self.say(1, f"if ready{k}:  # out of {_safe(e.instance.symbol)}")
        for _producer, out, consumer, into in routes:
            c = self._bind_state(consumer)
            if into in consumer.instance.definition.history_us:  # it keeps a history: the method
                self.say(2, f"{c}.receive({into!r}, s{k}.outputs[{out!r}], s{k}.output_times.get({out!r}, -1), "
                            f"s{k}.output_origins.get({out!r}, -1), now)")
                continue
            self.say(2, f"t = s{k}.output_times.get({out!r}, -1)  # {c}.receive({into!r}, ...), written out")
            self.say(2, f"{c}.inputs[{into!r}] = s{k}.outputs[{out!r}]")
            self.say(2, f"{c}.input_times[{into!r}] = t")
            self.say(2, f"{c}.input_origins[{into!r}] = s{k}.output_origins.get({out!r}, -1)")
            self.say(2, "if t >= 0:")
            self.say(3, f"{c}.fresh.add({into!r})")

    def _bind_state(self, state: ElementState) -> str:
        """The name of an element's state in the text: ``s<k>`` if due, else ``consumer<k>``."""
        for k, e in enumerate(self.due):
            if e is state:
                return f"s{k}"
        for name, bound in self.bound.items():
            if bound is state:
                return name
        name = f"consumer{sum(1 for n in self.bound if n.startswith('consumer'))}"
        self.bound[name] = state
        return name


def _safe(text: str) -> str:
    """A symbol in a comment or docstring of the compiled text: printable, without quotes or
    backslashes that could end it."""
    return "".join(ch if ch.isprintable() and ch not in "\"'\\" else "?" for ch in text)
