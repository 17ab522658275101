"""Monitors of a run: the invariants the spec states of its elements' steps, checked at every step
of the closed loop, through the scheduler's extension points (a step wrapper keeps the snapshot a
step computes from; the commit record gives what it wrote). Knows no particular spec."""
from __future__ import annotations

from typing import Any, Callable

from easpec.runtime import invariants as inv
from easpec.runtime.element_state import ElementView, StepRecord
from easpec.runtime.scheduler import Scheduler
from easpec.runtime.values import Record

__all__ = ["InvariantMonitor", "InvariantViolation"]


class InvariantViolation(RuntimeError):
    """A step broke an invariant (``spec-run --strict`` stops there); ``report`` says which, where
    and on which snapshot."""

    def __init__(self, report: str) -> None:
        self.report = report
        super().__init__(report)


class InvariantMonitor:
    """Checks every applicable invariant of every element at every step it commits: ``summary()``
    gives, per ``element.invariant``, its spec line, the steps of which it was required (its
    assumption held), the violations and the simulated time of the first. ``strict``: the first
    violation raises :class:`InvariantViolation` (out of the scheduler's tick)."""

    def __init__(self, scheduler: Scheduler, strict: bool = False) -> None:
        self.scheduler = scheduler
        self.strict = strict
        self.entries: dict[str, dict[str, Any]] = {}
        self._snapshots: dict[str, tuple[Any, Any, str]] = {}  # element slot -> x, m, behaviour of its step
        #: (element slot, behaviour) -> its invariants, and their entries by name
        self._applicable: dict[tuple[str, str], tuple[tuple, dict[str, dict[str, Any]]]] = {}
        for view in scheduler.elements.values():
            if view.idle:
                continue
            runs = _behaviours(scheduler, view)
            for info in view.instance.definition.invariants.values():
                if not any(info.applies(b) for b in runs):
                    continue
                self.entries[self._key(view, info.name)] = {"where": info.where, "behaviour": info.behaviour,
                                                            "checked": 0, "violations": 0, "first_time_s": None}

    @staticmethod
    def _key(view: ElementView, name: str) -> str:
        return f"{view.symbol}.{name}"

    def attach(self) -> None:
        """Wrap the scheduler's steps (call once, before running)."""
        self.scheduler.wrap_steps(self.wrap)

    def wrap(self, element: ElementView, slot: str, fn: Callable) -> Callable:
        """``fn``, keeping the snapshot of its step for the commit (the same ``x``, ``m`` for every
        function of one step in debug mode, where each runs on its own)."""
        if not element.instance.definition.invariants:
            return fn
        snapshots, scheduler = self._snapshots, self.scheduler
        has_behaviours = bool(element.instance.behaviours)

        def monitored(x, m, ctx):
            behaviour = element.behaviour
            if behaviour is None:
                behaviour = (scheduler.behaviour or "") if has_behaviours else ""
            snapshots[element.slot] = (x, m, behaviour)
            return fn(x, m, ctx)
        return monitored

    def committed(self, rec: StepRecord) -> None:
        """Check the invariants of the step ``rec`` committed (for the scheduler's ``on_commit``)."""
        taken = self._snapshots.pop(rec.element, None)
        if taken is None:
            return
        x, m, behaviour = taken
        view = self.scheduler.elements[rec.element]
        definition = view.instance.definition
        applicable = self._applicable.get((rec.element, behaviour))
        if applicable is None:
            infos = inv.applicable(definition, behaviour)
            applicable = self._applicable[(rec.element, behaviour)] = \
                (infos, {info.name: self.entries[self._key(view, info.name)] for info in infos})
        infos, entries = applicable
        if rec.memory:  # the whole memory at i+1 (a dict of the record's items: no lookups per field)
            after = dict(m.items())
            after.update(rec.memory)
            memory_after = Record.of(after)
        else:
            memory_after = m
        results = inv.check_step(definition, behaviour, infos, x, m, rec.outputs, memory_after,
                                 view.instance.period_us * 1e-6)
        for info, holds, failure in results:
            if holds is None:
                continue
            problem = "does not hold" if failure is None else \
                f"raised {type(failure.error).__name__}: {failure.error}"
            entry = entries[info.name]
            entry["checked"] += 1
            if holds:
                continue
            entry["violations"] += 1
            if entry["first_time_s"] is None:
                entry["first_time_s"] = round(rec.time_us * 1e-6, 6)
            if self.strict:
                assuming = f"\n  assuming {info.assumes}, which holds" if info.assumes else ""
                raise InvariantViolation(
                    f"{info.where}: {view.symbol}: invariant {info.name} {problem} at t = {rec.time_us * 1e-6:.6f} s "
                    f"(step {rec.step - 1} -> {rec.step}{', behaviour ' + behaviour if behaviour else ''}):\n"
                    f"  {info.text}{assuming}\n"
                    + inv.describe_step(view.instance, dict(x), dict(m), None, rec.outputs, rec.memory))

    def summary(self) -> dict[str, dict[str, Any]]:
        return {k: dict(v) for k, v in self.entries.items()}


def _behaviours(scheduler: Scheduler, view: ElementView) -> tuple[str, ...]:
    """The behaviours an element may compute in this run: a task's states, the behaviour run, or
    none ("") for an element without behaviours."""
    if not view.instance.behaviours:
        return ("",)
    task = view.instance.definition.tasks.get(scheduler.behaviour or "")
    return task.states if task is not None else (scheduler.behaviour or "",)
