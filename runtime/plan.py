"""The plan of an agent: its schedule, fixed before the first step.

As the compilers of SCADE and Lustre fix the order of a node's computations at compile time, the
plan fixes what the paper's semantics leaves to be worked out for an agent: every element's clock,
what each element's step computes under each behaviour of its control subsystem (the transition
functions, the input buffers it reads at instant i and whose times it reads, what it writes for
i+1 and which inputs each output's origin is the oldest of), which elements run under each
behaviour or task (the others are idle: nothing that runs reads their outputs), and the links from producers to
consumers. The compiler builds it from the checked model (``compiler/plan.py``) and every
generated module carries it as data (``PLAN``); a system of agents composes its members' plans.
The scheduler runs it (:meth:`AgentPlan.run` gives the plan of one run), the process cluster asks
it which step of a producer a consumer's step reads, and ``spec-compile --timing`` bounds the
ages of data on its clocks. One algorithm builds it (:func:`build_plan`), whoever gives the facts.

Imports only the runtime's plain data modules: the compiler may use it, as it uses ``kinds``.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from types import MappingProxyType
from typing import Iterable, Mapping, Sequence

from .agent import FunctionInfo, Link
from .kinds import ElementKind


@dataclass(frozen=True)
class Clock:
    """An element's ticks: phase + k * period (k >= 0), integer microseconds."""

    period_us: int
    phase_us: int = 0

    def last_tick_before(self, t_us: int) -> int | None:
        """The element's latest tick strictly before ``t_us`` (None: it has not ticked yet)."""
        if t_us <= self.phase_us:
            return None
        return self.phase_us + (t_us - 1 - self.phase_us) // self.period_us * self.period_us

    def first_tick_after(self, t_us: int) -> int:
        if t_us < self.phase_us:
            return self.phase_us
        return self.phase_us + ((t_us - self.phase_us) // self.period_us + 1) * self.period_us

    def ticks_before(self, next_us: int, t_us: int) -> int:
        """How many ticks, counting from the one at ``next_us`` (a tick of this clock's period),
        come strictly before ``t_us``: the last of them, the ``n - 1``-th from ``next_us``, is
        the one whose value a consumer stepping at ``t_us`` reads (transport happens only
        between steps)."""
        return 0 if next_us >= t_us else (t_us - 1 - next_us) // self.period_us + 1


@dataclass(frozen=True)
class StepPlan:
    """What one step of an element computes under ``behaviour`` ("" : all its functions): the
    transition functions (``functions``, declaration order) and the generated method computing
    them at once (``fused``; None: each on its own), the input buffers they read at instant i
    (``reads``) and whose times they read (``times``), the outputs they write for i+1, and for
    each output the inputs whose oldest origin is its origin (``origins``). Buffers sorted."""

    behaviour: str
    functions: tuple[str, ...] = ()
    fused: str | None = None
    reads: tuple[str, ...] = ()
    times: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    origins: tuple[tuple[str, tuple[str, ...]], ...] = ()


@dataclass(frozen=True)
class TaskPlan:
    """A task of a control subsystem as the plan needs it: the behaviours it may run (its states)
    and the input buffers its guards read."""

    name: str
    states: tuple[str, ...]
    guard_reads: tuple[str, ...] = ()

    @classmethod
    def of(cls, task) -> "TaskPlan":
        """From a task as the model or a generated definition gives it: its name, its states and
        its transitions, each with the input buffers its guard reads (``reads``)."""
        return cls(task.name, tuple(task.states), tuple(sorted({r for t in task.transitions for r in t.reads})))


@dataclass(frozen=True)
class ElementPlan:
    """An element in the plan: its clock, the inputs that are not optional (its instant 0 is its
    first tick at which each holds a value), its step under each behaviour (an element without
    behaviours: one step, ""), and the tasks of a control subsystem."""

    slot: str
    kind: str
    clock: Clock
    required: tuple[str, ...] = ()
    steps: tuple[StepPlan, ...] = ()
    tasks: tuple[TaskPlan, ...] = ()

    @cached_property
    def _steps(self) -> Mapping[str, StepPlan]:
        return {s.behaviour: s for s in self.steps}

    def step(self, behaviour: str = "") -> StepPlan:
        """Its step under ``behaviour`` ("": an element without behaviours)."""
        try:
            return self._steps[behaviour]
        except KeyError:
            raise KeyError(f"{self.slot} has no step for behaviour {behaviour!r} (it has: "
                           f"{', '.join(repr(s.behaviour) for s in self.steps) or 'none'})") from None

    @property
    def is_device(self) -> bool:
        return ElementKind(self.kind).is_device

    @property
    def behaviours(self) -> tuple[str, ...]:
        """The behaviours it can run (none for an element without behaviours)."""
        return tuple(s.behaviour for s in self.steps if s.behaviour)

    def task(self, name: str) -> TaskPlan | None:
        return next((t for t in self.tasks if t.name == name), None)

    def reads_under(self, name: str) -> frozenset[str]:
        """The inputs it reads when it runs behaviour or task ``name`` ("": all its functions):
        under a task, what any of its behaviours or guards reads."""
        task = self.task(name)
        if task is None:
            return frozenset(self.step(name).reads)
        return frozenset(r for b in task.states for r in self.step(b).reads) | frozenset(task.guard_reads)


@dataclass(frozen=True)
class ModePlan:
    """The elements that run while the control subsystem ``control`` runs behaviour or task
    ``name`` (``control`` None, ``name`` "": an agent without behaviours): the real effectors,
    the control subsystems, and every element whose outputs one of them reads, transitively.
    The others are idle: they contribute nothing."""

    control: str | None
    name: str
    runs: tuple[str, ...] = ()


@dataclass(frozen=True)
class AgentPlan:
    """The plan of an agent, or of a system of agents (:func:`compose_plans`): its elements in
    declaration order, the links between their buffers, and what runs in each mode."""

    name: str
    elements: tuple[ElementPlan, ...]
    links: tuple[Link, ...] = ()
    modes: tuple[ModePlan, ...] = ()

    @cached_property
    def _elements(self) -> Mapping[str, ElementPlan]:
        return {e.slot: e for e in self.elements}

    def element(self, slot: str) -> ElementPlan:
        return self._elements[slot]

    def with_clocks(self, clocks: Mapping[str, Clock]) -> "AgentPlan":
        """The same plan with some elements' clocks replaced (element slot -> clock)."""
        if not clocks:
            return self
        unknown = sorted(set(clocks) - set(self._elements))
        if unknown:
            raise KeyError(f"{self.name} has no element {', '.join(unknown)}")
        return replace(self, elements=tuple(replace(e, clock=clocks[e.slot]) if e.slot in clocks else e
                                            for e in self.elements))

    def run(self, choices: Mapping[str, str]) -> "RunPlan":
        """The plan of a run in which each control subsystem (slot) runs the behaviour or task
        ``choices`` gives it; an agent without behaviours runs its one mode."""
        runs: set[str] = set()
        controls = {m.control for m in self.modes}
        for control in controls:
            name = "" if control is None else choices.get(control)
            mode = next((m for m in self.modes if m.control == control and m.name == name), None)
            if mode is None:
                known = ", ".join(m.name for m in self.modes if m.control == control)
                raise ValueError(f"{control or self.name} has no behaviour or task {name!r} in the plan "
                                 f"(it has: {known or 'none'})")
            runs.update(mode.runs)
        unknown = sorted(set(choices) - {c for c in controls if c is not None})
        if unknown:
            raise ValueError(f"{self.name} has no control subsystem with behaviours {', '.join(unknown)}")
        return RunPlan(self, MappingProxyType(dict(choices)), frozenset(e.slot for e in self.elements) - runs)


@dataclass(frozen=True)
class RunPlan:
    """The plan of one run: the agent's plan under one behaviour or task per control subsystem.
    The scheduler runs it; the process cluster and the tests ask it what a step reads and from
    which step of its producer."""

    plan: AgentPlan
    choices: Mapping[str, str]
    idle: frozenset[str]

    @cached_property
    def running(self) -> tuple[ElementPlan, ...]:
        """The elements that run, in declaration order (the order of the steps of one instant)."""
        return tuple(e for e in self.plan.elements if e.slot not in self.idle)

    def behaviour_of(self, slot: str) -> str:
        """The behaviour or task the element runs ("" : all its functions)."""
        return self.choices.get(slot, "")

    def step(self, slot: str, state: str | None = None) -> StepPlan:
        """The element's step: under its behaviour, or, for a control subsystem running a task,
        under the task's state ``state`` (its initial one when None)."""
        e = self.plan.element(slot)
        name = self.behaviour_of(slot)
        task = e.task(name)
        if task is not None:
            return e.step(task.states[0] if state is None else state)
        return e.step(name)

    @cached_property
    def links_from(self) -> Mapping[str, tuple[Link, ...]]:
        """Each producer's links, in declaration order: where its outputs go between steps."""
        out: dict[str, list[Link]] = {}
        for ln in self.plan.links:
            out.setdefault(ln.producer, []).append(ln)
        return {p: tuple(lns) for p, lns in out.items()}

    @cached_property
    def links_into(self) -> Mapping[tuple[str, str], tuple[Link, ...]]:
        """(consumer, input buffer) -> the links that feed it."""
        out: dict[tuple[str, str], list[Link]] = {}
        for ln in self.plan.links:
            out.setdefault((ln.consumer, ln.consumer_buffer), []).append(ln)
        return {k: tuple(lns) for k, lns in out.items()}

    def producer_tick(self, link: Link, producer_next_us: int, at_us: int) -> "ProducerTick | None":
        """The producer's tick whose commit the consumer's step at ``at_us`` reads over ``link``,
        counted from the producer's next tick at ``producer_next_us`` (None: none of them comes
        before then, or the producer is idle: what the consumer reads is there already)."""
        if link.producer in self.idle:
            return None
        clock = self.plan.element(link.producer).clock
        n = clock.ticks_before(producer_next_us, at_us)
        return None if n == 0 else ProducerTick(n - 1, producer_next_us + (n - 1) * clock.period_us)


@dataclass(frozen=True)
class ProducerTick:
    """A tick of a producer ahead of now: ``ahead`` ticks after its next one (0: the next one),
    at ``time_us``."""

    ahead: int
    time_us: int


# ---- building: one algorithm, whoever gives the facts -------------------------------------------
@dataclass(frozen=True)
class ElementFacts:
    """What the plan is built from, for one element: the compiler gives it from the checked model,
    the runtime from an element definition (an agent built by hand)."""

    slot: str
    kind: str
    clock: Clock
    required: tuple[str, ...]
    functions: Mapping[str, FunctionInfo]  # slot -> info, declaration order
    behaviours: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # name -> function slots
    fused: Mapping[str, str] = field(default_factory=dict)  # behaviour ("" : all) -> step method
    tasks: tuple[TaskPlan, ...] = ()


def step_plan(behaviour: str, functions: Sequence[tuple[str, FunctionInfo]], fused: str | None) -> StepPlan:
    """One step computing ``functions`` ((slot, info), declaration order)."""
    origins = tuple((k, deps) for _, f in functions for k in f.outputs
                    for deps in (tuple(f.origins.get(k, f.reads)),) if deps)
    return StepPlan(behaviour, tuple(s for s, _ in functions), fused,
                    tuple(sorted({r for _, f in functions for r in f.reads})),
                    tuple(sorted({r for _, f in functions for r in f.times})),
                    tuple(sorted({k for _, f in functions for k in f.outputs})), origins)


def _element_plan(facts: ElementFacts) -> ElementPlan:
    names = tuple(facts.behaviours) if facts.behaviours else ("",)
    steps = []
    for name in names:
        slots = facts.behaviours[name] if name else tuple(facts.functions)
        steps.append(step_plan(name, [(s, facts.functions[s]) for s in slots], facts.fused.get(name)))
    return ElementPlan(facts.slot, facts.kind, facts.clock, facts.required, tuple(steps), facts.tasks)


def running_elements(elements: Sequence[ElementPlan], links: Iterable[Link], roots: Iterable[str],
                     running: Mapping[str, str]) -> tuple[str, ...]:
    """``roots`` and, transitively, every producer whose outputs an element already found reads
    (a device takes what reaches it as a command), in declaration order. The search goes on from a
    control subsystem only if it is a root: each control subsystem is a root of its own mode, and
    what it reads depends on the behaviour ``running`` gives it (missing: "")."""
    by_slot = {e.slot: e for e in elements}
    into: dict[str, list[Link]] = {}
    for ln in links:
        into.setdefault(ln.consumer, []).append(ln)
    roots = set(roots)
    found = set(roots)
    frontier = sorted(roots)
    while frontier:
        consumer = by_slot[frontier.pop()]
        if consumer.kind == "control_subsystem" and consumer.slot not in roots:
            continue
        reads = consumer.reads_under(running.get(consumer.slot, ""))
        for ln in into.get(consumer.slot, ()):
            if ln.producer not in found and (consumer.is_device or ln.consumer_buffer in reads):
                found.add(ln.producer)
                frontier.append(ln.producer)
    return tuple(e.slot for e in elements if e.slot in found)


def build_plan(name: str, facts: Sequence[ElementFacts], links: Sequence[Link]) -> AgentPlan:
    """The plan of an agent: its elements' steps, and what runs under each behaviour and task of
    each control subsystem that has them (an agent has one; without: one mode). Real effectors act
    on the world and control subsystems decide: they always run, with what they read."""
    elements = tuple(_element_plan(f) for f in facts)
    choosing = [e for e in elements if e.kind == "control_subsystem" and e.behaviours]
    base = running_elements(elements, links, [e.slot for e in elements if e.kind == "real_effector" or
                                              (e.kind == "control_subsystem" and not e.behaviours)], {})
    if not choosing:
        return AgentPlan(name, elements, tuple(links), (ModePlan(None, "", base),))
    modes = []
    for c in choosing:
        for n in c.behaviours + tuple(t.name for t in c.tasks):
            runs = set(base) | set(running_elements(elements, links, [c.slot], {c.slot: n}))
            modes.append(ModePlan(c.slot, n, tuple(e.slot for e in elements if e.slot in runs)))
    return AgentPlan(name, elements, tuple(links), tuple(modes))


def compose_plans(name: str, plans: Sequence[AgentPlan], links: Sequence[Link],
                  phase_shifts_us: Mapping[str, int] | None = None) -> AgentPlan:
    """The plan of a system of agents: its members' elements (an agent's clocks shifted by
    ``phase_shifts_us``, agent name -> us) and modes, their links and ``links`` between them.
    What runs in one agent does not depend on another: agents are linked only through their
    control subsystems' transmission buffers, and control subsystems always run."""
    by_slot = {e.slot: e for p in plans for e in p.elements}
    for ln in links:
        for end in (ln.producer, ln.consumer):
            if by_slot[end].kind != "control_subsystem":
                raise ValueError(f"a link between agents ends at {end}, which is not a control subsystem")
    shifts = phase_shifts_us or {}
    elements = tuple(replace(e, clock=Clock(e.clock.period_us, e.clock.phase_us + shifts[p.name]))
                     if shifts.get(p.name) else e for p in plans for e in p.elements)
    return AgentPlan(name, elements, tuple(ln for p in plans for ln in p.links) + tuple(links),
                     tuple(m for p in plans for m in p.modes))


def plan_of(agent) -> AgentPlan:
    """The plan of an :class:`~easpec.runtime.agent.AgentDefinition`: the one its generated module
    carries, else (an agent built by hand) built from its element definitions."""
    if agent.plan is not None:
        return agent.plan
    from .value_types import OptionalType  # (the value types import NumPy: only for agents built by hand)

    facts = []
    for inst in agent.elements:
        d = inst.definition
        facts.append(ElementFacts(
            inst.slot, d.kind, Clock(inst.period_us, inst.phase_us),
            tuple(k for k, t in d.inputs.items() if not isinstance(t, OptionalType)),
            dict(d.functions), dict(inst.behaviours), dict(d.fused_steps),
            tuple(TaskPlan.of(t) for t in d.tasks.values())))
    return build_plan(agent.name, facts, agent.links)
