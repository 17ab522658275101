"""Monitors of a run: the invariants the spec states of its elements' steps, checked at every step
of the closed loop from the scheduler's commit records (what a step wrote, and the snapshot it
computed it from). Knows no particular spec."""
from __future__ import annotations

from array import array
from dataclasses import dataclass, replace
from typing import Any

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
    """Checks every applicable invariant of every element at every step it commits (give
    :meth:`committed` as the scheduler's ``on_commit``, or call it from there): ``summary()``
    gives, per ``element.invariant``, its spec line, the steps of which it was required (its
    assumption held), the violations and the simulated time of the first. ``strict``: the first
    violation raises :class:`InvariantViolation` (out of the scheduler's tick). What a step was
    computed from (its snapshot at i) comes with its commit record: nothing wraps the steps."""

    def __init__(self, scheduler: Scheduler, strict: bool = False) -> None:
        self.scheduler = scheduler
        self.strict = strict
        self.entries: dict[str, dict[str, Any]] = {}
        #: element slot -> behaviour -> the invariants its steps require (none: not there)
        self._by_element: dict[str, dict[str, _Required]] = {}
        for view in scheduler.elements.values():
            if view.idle:
                continue
            definition, runs = view.instance.definition, _behaviours(scheduler, view)
            for info in definition.invariants.values():
                if any(info.applies(b) for b in runs):
                    self.entries[self._key(view, info.name)] = {"where": info.where, "behaviour": info.behaviour,
                                                                "checked": 0, "violations": 0, "first_time_s": None}
            for b in runs:
                infos = inv.applicable(definition, b)
                if infos:
                    period = view.instance.period_us * 1e-6
                    self._by_element.setdefault(view.slot, {})[b] = _Required(
                        view, infos, tuple(self.entries[self._key(view, i.name)] for i in infos), period,
                        inv.compiled_checks(definition, b, infos, period))

    @property
    def elements(self) -> frozenset[str]:
        """The elements (slots) of which some step requires an invariant checked here (from its
        commit record): not those whose C++ steps count their invariants themselves."""
        return frozenset(slot for slot, by_behaviour in self._by_element.items()
                         if any(r.tally is None for r in by_behaviour.values()))

    @staticmethod
    def _key(view: ElementView, name: str) -> str:
        return f"{view.symbol}.{name}"

    def required_invariants(self, element: str, behaviour: str) -> tuple | None:
        """The invariants (InvariantInfo, in the order checked) a step of ``element`` under
        ``behaviour`` requires; None: none."""
        required = self._by_element.get(element, {}).get(behaviour)
        return None if required is None else required.infos

    def use_native_checks(self, element: str, behaviour: str, checks: list, count_there: bool = False) -> bool:
        """Take the verdicts a C++ step leaves in ``checks`` (``[mask, outputs, verdicts, tally]``:
        harness/native.py) for the invariants its steps under ``behaviour`` require, in their
        order. ``count_there`` (not with ``strict``, which reports a violation from its record):
        the step counts them itself in its tally (three int64 per invariant: checks, violations,
        the time of the first, in us), which :meth:`summary` adds, and the element's records are
        not needed for them (:attr:`elements`) -- for a step that computes each step of the
        element under ``behaviour``. Otherwise the monitor counts its verdicts when the commit
        record is that step's (its outputs are the dict it handed back); a step whose invariants
        the C++ step did not evaluate (one raised there, or another computed the step) is checked
        in Python as before. False: nothing required there."""
        by_behaviour = self._by_element.get(element)
        if by_behaviour is None or behaviour not in by_behaviour:
            return False
        required = by_behaviour[behaviour]
        tally = array("q", [0, 0, -1] * len(required.infos)) if count_there and not self.strict else None
        checks[3] = tally
        by_behaviour[behaviour] = replace(required, native=checks, tally=tally)
        return True

    def committed(self, rec: StepRecord) -> None:
        """Check the invariants of the step ``rec`` committed."""
        by_behaviour = self._by_element.get(rec.element)
        required = None if by_behaviour is None else by_behaviour.get(rec.behaviour)
        if required is None:  # no invariant of the step (or a device's reading: nothing computed)
            return
        native = required.native
        verdicts = None
        if native is not None and native[1] is rec.outputs:  # the C++ step's
            if required.tally is not None:  # (counted there)
                return
            verdicts = native[2]
        if verdicts is None:  # evaluated here
            self._check(required, rec)
        elif False not in verdicts:  # by the C++ step, on this step
            for holds, entry in zip(verdicts, required.entries):
                if holds is not None:
                    entry["checked"] += 1
        else:
            self._count(required, rec, [(info, holds, None) for info, holds in zip(required.infos, verdicts)])

    def _check(self, required: "_Required", rec: StepRecord) -> None:
        x, m = rec.inputs, rec.memory_before
        assert x is not None and m is not None
        if not rec.memory:  # the whole memory at i+1
            memory_after = m
        elif required.view.step == rec.step:  # the element's memory now: the scheduler's record of it
            memory_after = self.scheduler.memory_record(rec.element)
        else:  # (a record looked at after the element stepped again)
            after = dict(m._fields)
            after.update(rec.memory)
            memory_after = Record.of(after)
        outputs = Record.of(rec.outputs)  # (the record's own dict: nothing writes it after the commit)
        verdicts = None
        if required.checks is not None:  # the generated checks, in one call
            try:
                verdicts = required.checks(x, m, outputs, memory_after)
            except Exception:  # each on its own, to say which raised
                verdicts = None
        if verdicts is not None and False not in verdicts:
            for holds, entry in zip(verdicts, required.entries):
                if holds is not None:
                    entry["checked"] += 1
            return
        results = inv.evaluate_all(required.view.instance.definition, required.infos, x, m, outputs, memory_after,
                                   required.period) if verdicts is None else \
            [(info, holds, None) for info, holds in zip(required.infos, verdicts)]
        self._count(required, rec, results)

    def _count(self, required: "_Required", rec: StepRecord, results) -> None:
        """The verdicts of a step some invariant of which does not hold (or raised): counted, the
        first time kept; ``strict``: the first violation raises."""
        for (info, holds, failure), entry in zip(results, required.entries):
            if holds is None:
                continue
            entry["checked"] += 1
            if holds:
                continue
            entry["violations"] += 1
            if entry["first_time_s"] is None:
                entry["first_time_s"] = round(rec.time_us * 1e-6, 6)
            if self.strict:
                x, m = rec.inputs, rec.memory_before
                assert x is not None and m is not None
                raise InvariantViolation(self._report(required.view, info, failure, rec, x, m))

    @staticmethod
    def _report(view: ElementView, info, failure, rec: StepRecord, x: Record, m: Record) -> str:
        problem = "does not hold" if failure is None else f"raised {type(failure.error).__name__}: {failure.error}"
        assuming = f"\n  assuming {info.assumes}, which holds" if info.assumes else ""
        return (f"{info.where}: {view.symbol}: invariant {info.name} {problem} at t = {rec.time_us * 1e-6:.6f} s "
                f"(step {rec.step - 1} -> {rec.step}{', behaviour ' + rec.behaviour if rec.behaviour else ''}):\n"
                f"  {info.text}{assuming}\n"
                + inv.describe_step(view.instance, dict(x), dict(m), None, rec.outputs, rec.memory,
                                    rec.behaviour or None))

    def summary(self) -> dict[str, dict[str, Any]]:
        out = {k: dict(v) for k, v in self.entries.items()}
        for by_behaviour in self._by_element.values():
            for required in by_behaviour.values():
                if required.tally is not None:  # what the C++ step counted
                    self._add_tally(out, required)
        return out

    def _add_tally(self, out: dict[str, dict[str, Any]], required: "_Required") -> None:
        tally = required.tally
        assert tally is not None
        for k, info in enumerate(required.infos):
            entry = out[self._key(required.view, info.name)]
            checks, violations, first_us = tally[3 * k:3 * k + 3]
            entry["checked"] += checks
            entry["violations"] += violations
            if first_us >= 0:
                first = round(first_us * 1e-6, 6)
                entry["first_time_s"] = first if entry["first_time_s"] is None else min(entry["first_time_s"], first)


@dataclass(frozen=True)
class _Required:
    """The invariants a step of one element under one behaviour requires, and their entries."""

    view: ElementView
    infos: tuple
    entries: tuple[dict[str, Any], ...]
    period: float
    checks: inv.CompiledChecks | None  # None: evaluated one by one
    native: list | None = None  # [mask, outputs, verdicts, tally] a C++ step leaves (use_native_checks)
    tally: Any = None  # its counts, when the C++ step counts (array of int64: checks, violations, first us)


def _behaviours(scheduler: Scheduler, view: ElementView) -> tuple[str, ...]:
    """The behaviours an element may compute in this run, as its plan gives them: a task's
    states, the behaviour it runs, or none ("") for an element without behaviours."""
    name = scheduler.plan.behaviour_of(view.slot)
    task = view.instance.definition.tasks.get(name) if name else None
    return task.states if task is not None else (name,)
