"""Pass 2, behaviours that switch: the conditions of behaviours and the tasks of a control subsystem.

A condition (``terminal: ...``, ``error: ...`` or a named one) is a bool over the instant-i values
the behaviour's functions may read: the subsystem's input buffers, its memory and ``period``, by the
rules of function bodies (check_expressions.py). A task is a finite state machine over the
behaviours; its guards are conditions too. What can be proved about the guards (exclusive, never
true, always true) is proved with an SMT solver (prove.py); what cannot be proved is a warning,
never a claim.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from . import model, syntax
from . import spec_types as ty
from .check_declarations import Element, plain_name
from .check_expressions import Scope
from .printer import print_expr
from .prove import GuardProver
from .source import Span

if TYPE_CHECKING:
    from .check_functions import FunctionChecker


class TaskChecker:
    """Checks the conditions and tasks of one control subsystem ``el`` for ``chk``; the memory
    fields the conditions read are collected in ``memory_reads``."""

    def __init__(self, chk: FunctionChecker, el: Element) -> None:
        self.chk = chk
        self.sink = chk.sink
        self.el = el
        self.memory_reads: set[str] = set()

    def condition(self, expr: syntax.Expr, what: str) -> tuple[model.IR, tuple[str, ...]] | None:
        """A condition's IR and the input buffers it reads; None when it is in error (reported)."""
        scope = Scope(self.el, ty.Unifier(), in_function=True)
        ir = self.chk.exprs.boolean(expr, scope, "condition", what,
                                    "test it with `is none` / `is not none`, or give a default with ??")
        self.memory_reads |= scope.memory_reads
        return None if ir is None else (ir, tuple(sorted(model.input_reads(ir))))

    def behaviours(self, behaviours: tuple[model.BehaviourDef, ...]) -> tuple[model.BehaviourDef, ...]:
        """The behaviours with their conditions checked and attached."""
        decls = {b.name.key(): b for b in self.el.behaviours}
        out = []
        for b in behaviours:
            conditions: list[model.ConditionDef] = []
            seen: dict[str, Span] = {}
            for c in decls[b.name].conditions:
                name = plain_name(self.sink, c.name, seen, "condition",
                                  "terminal: ..., error: ..., or a name of your own: seen: ...",
                                  f"behaviour {b.name} declares condition {c.name.key()} twice")
                if name is None:
                    continue
                checked = self.condition(c.value, f"condition {name} of behaviour {b.name}")
                if checked is not None:
                    conditions.append(model.ConditionDef(name, checked[0], checked[1], c.span))
            out.append(model.BehaviourDef(b.name, b.functions, b.span, tuple(conditions)))
        return tuple(out)

    def tasks(self, behaviours: tuple[model.BehaviourDef, ...],
              element: model.ElementDef) -> tuple[model.TaskDef, ...]:
        by_name = {b.name: b for b in behaviours}
        names: dict[str, Span] = {b.name.key(): b.name.span for b in self.el.behaviours}
        prover = GuardProver(element, self.chk.operation_results())
        out = []
        for task in self.el.tasks:
            if plain_name(self.sink, task.name, names, "task", "e.g. task track_ball { ... }",
                          f"{task.name.key()} is already declared in {self.el.symbol} (tasks and behaviours "
                          "share one name space)") is None:
                continue
            checked = self._task(task, by_name, prover)
            if checked is not None:
                out.append(checked)
        return tuple(out)

    def _behaviour(self, sym: syntax.Sym, by_name: dict[str, model.BehaviourDef], role: str) -> str | None:
        name = sym.key()
        if name in by_name:
            return name
        self.sink.report("task", sym.span, f"the {role} {name} is not a behaviour of {self.el.symbol}",
                         f"behaviours: {', '.join(by_name) or 'none'}")
        return None

    def _task(self, task: syntax.TaskDecl, by_name: dict[str, model.BehaviourDef],
              prover: GuardProver) -> model.TaskDef | None:
        ok = True
        initial = self._behaviour(task.initial, by_name, "initial state")
        finals: dict[str, Span] = {}
        for f in task.finals:
            if self._behaviour(f, by_name, "final state") is not None:
                finals.setdefault(f.key(), f.span)
        transitions: list[model.TransitionDef] = []
        for t in task.transitions:
            source = self._behaviour(t.source, by_name, "source")
            target = self._behaviour(t.target, by_name, "target")
            if source is None or target is None:
                ok = False
                continue
            if source in finals:
                self.sink.report("task", t.source.span, f"{source} is a final state of task {task.name.key()}: "
                                 "no transition leaves it", f"declared final at {finals[source]}")
                ok = False
                continue
            guard = self._guard(t, by_name[source])
            if guard is None:
                ok = False
                continue
            ir, reads, text = guard
            transitions.append(model.TransitionDef(source, target, ir, text, reads, t.span))
        if initial is None or not ok:
            return None
        states = _reachable(initial, transitions)
        self._warn_shape(task, initial, states, transitions, finals)
        prover.check(transitions, self.sink)
        return model.TaskDef(task.name.key(), initial, tuple(states), tuple(transitions),
                             tuple(f for f in finals if f in states), task.span)

    def _guard(self, t: syntax.Transition, source: model.BehaviourDef
               ) -> tuple[model.IR, tuple[str, ...], str] | None:
        if t.when is not None:
            checked = self.condition(t.when, f"the condition of {t.source.key()} -> {t.target.key()}")
            return None if checked is None else (checked[0], checked[1], f"when {print_expr(t.when)}")
        assert t.on is not None
        name = t.on.key()
        cond = next((c for c in source.conditions if c.name == name), None)
        if cond is None:
            declared = next((b for b in self.el.behaviours if b.name.key() == source.name), None)
            if declared is not None and any(c.name.key() == name for c in declared.conditions):
                return None  # declared but in error: reported there
            known = ", ".join(c.name for c in source.conditions) or "none"
            self.sink.report("task", t.on.span, f"behaviour {source.name} has no condition {name}",
                             f"its conditions: {known}; declare it in the behaviour: {name}: <bool expression>")
            return None
        text = next(f"on {name}: {print_expr(c.value)}" for b in self.el.behaviours if b.name.key() == source.name
                    for c in b.conditions if c.name.key() == name)
        return cond.value, cond.reads, text

    def _warn_shape(self, task: syntax.TaskDecl, initial: str, states: list[str],
                    transitions: list[model.TransitionDef], finals: dict[str, Span]) -> None:
        mentioned: dict[str, Span] = {}
        for t in task.transitions:
            mentioned.setdefault(t.source.key(), t.source.span)
            mentioned.setdefault(t.target.key(), t.target.span)
        for f in task.finals:
            mentioned.setdefault(f.key(), f.span)
        for name, span in mentioned.items():
            if name not in states:
                self.sink.report("unreachable", span, f"{name} cannot be reached from the initial state {initial} "
                                 f"of task {task.name.key()}", "add a transition to it, or remove it from the task")
        leaving = {t.source for t in transitions}
        for name in states:
            if name not in leaving and name not in finals:
                span = mentioned.get(name, task.initial.span) if name != initial else task.initial.span
                self.sink.report("no-exit", span, f"no transition leaves {name}, which is not a final state of "
                                 f"task {task.name.key()}", f"add a transition out of it, or declare it: final {name}")


def _reachable(initial: str, transitions: list[model.TransitionDef]) -> list[str]:
    """The states reachable from ``initial``, in breadth-first order of the written transitions."""
    states, frontier = [initial], [initial]
    while frontier:
        nxt = []
        for s in frontier:
            for t in transitions:
                if t.source == s and t.target not in states:
                    states.append(t.target)
                    nxt.append(t.target)
        frontier = nxt
    return states
