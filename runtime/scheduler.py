"""The paper's semantics, executed.

* All functions of an element compute from the snapshot at instant i (its input buffers and memory);
  their outputs and memory updates are committed together at the end of the step (instant i+1).
* A producer's output buffer reaches its consumers' input buffers only between steps.
* Every element has its own period (and phase); the clocks need not be synchronised.
* Real effectors and receptors are devices: at their tick a real effector takes its input buffer
  as a command and reports its reading; a real receptor reports a reading.
* A task switches a control subsystem's behaviour. Each step belongs to one behaviour, the task's
  current state: the step at instant i runs that behaviour's functions on the snapshot at i, and
  the guards of the transitions out of it are evaluated on the same snapshot, in written order. If
  one holds, the step at i+1 (and those after it) runs its target. Memory persists across switches.
Time is simulated, in integer microseconds.
"""
from __future__ import annotations

import heapq
import time
from dataclasses import replace
from heapq import heappop, heappush
from types import MappingProxyType
from typing import Any, Callable, Mapping, NamedTuple

from numpy import ndarray

from .agent import (
    AgentDefinition,
    ElementInstance,
    FallbackCounter,
    InputTime,
    StepContext,
    TaskInfo,
    TransitionInfo,
    spec_location,
)
from .element_state import (
    Device,
    ElementState,
    ElementView,
    RunCondition,
    StepRecord,
    StepWrapper,
    TaskState,
    TransitionRecord,
    TransportHook,
)
from .instants import CompiledInstant, InstantParts, compile_instant
from .plan import Clock, RunPlan, StepPlan, plan_of
from .primitives import freeze, non_finite
from .value_types import BufferTypeError
from .values import Record

_NEVER = 2**62


class _Computed(NamedTuple):
    """One element's step, computed and not yet committed: its outputs and memory for i+1, and
    the snapshot at i they were computed from (None for a device)."""

    element: ElementState
    outputs: dict
    memory: dict
    inputs: Record | None
    memory_before: Record | None


class SpecRuntimeError(RuntimeError):
    """An error raised while running a transition function, pointed at the spec line that caused it."""


class Scheduler:
    """Runs one agent. Extension points instead of patches: :meth:`wrap_steps`,
    :meth:`add_after_transport`, :meth:`add_run_condition`, :meth:`replace_input`,
    :meth:`load_snapshot`; ``memory`` overrides initial memory fields, ``phases_us`` and
    ``periods_us`` the clocks (element slot or symbol -> microseconds). ``behaviour`` names a
    behaviour or a task of the control subsystem; the switches of a task are in :attr:`transitions`.
    A system of agents (:func:`easpec.runtime.system.compose`) is run the same way: ``behaviour``
    is run by the control subsystems that have it, the others run their first behaviour unless
    ``behaviours`` (control subsystem slot or symbol, or agent name -> behaviour) chooses."""

    def __init__(self, agent: AgentDefinition, behaviour: str | None = None,
                 devices: Mapping[str, Device] | None = None, debug: bool = False,
                 phases_us: Mapping[str, int] | None = None,
                 on_commit: Callable[[StepRecord], None] | None = None,
                 memory: Mapping[str, Mapping[str, Any]] | None = None,
                 periods_us: Mapping[str, int] | None = None,
                 behaviours: Mapping[str, str] | None = None) -> None:
        self.agent = agent
        self._after_transport: list[TransportHook] = []
        self._run_conditions: list[RunCondition] = []
        self._before_compute: list[Callable[["Scheduler", list[ElementView]], None]] = []
        self.debug = debug
        self.time_us = 0
        self.on_commit = on_commit
        names = agent.behaviours + agent.tasks
        if behaviour is None and names:
            behaviour = names[0]
        if names and behaviour not in names:
            raise ValueError(f"agent {agent.name} has no behaviour or task {behaviour!r}; "
                             f"choose one of: {', '.join(names)}")
        self.behaviour = behaviour
        #: the behaviour or task each control subsystem runs, by slot
        self.behaviours: Mapping[str, str] = MappingProxyType(self.choose_behaviours(agent, behaviour, behaviours or {}))
        #: the switches of behaviour of the task being run, in order
        self.transitions: list[TransitionRecord] = []
        #: the switch into a final state of a task: the instant it was committed at was the run's
        #: last (:meth:`run_until` steps no further); None while no task has ended
        self.ended: TransitionRecord | None = None
        initial = agent.initial_memory()
        for element, fields in (memory or {}).items():
            inst = self._instance(element)
            for name, value in fields.items():
                initial.setdefault(inst.slot, {})[self._memory_slot(inst, name)] = value
        devices = dict(devices or {})
        self._elements: dict[str, ElementState] = {}
        self.functions_of: dict[str, tuple] = {}  # the transition functions each element may run
        self.fallbacks = FallbackCounter()
        self.stale_reads = 0  # input values hidden because older than their age limit
        self.stale_by_input: dict[tuple[str, str], int] = {}  # (element slot, input slot) -> stale reads
        #: (element slot, input slot) -> steps given a value holding a NaN or an infinity there
        self.non_finite_by_input: dict[tuple[str, str], int] = {}
        #: element slot -> seconds its transition functions took (None: not timed, see :meth:`time_steps`)
        self.step_seconds: dict[str, float] | None = None
        self._devices_move_world = False  # see advance_world_at_devices_only
        self._moves_world: dict[tuple[str, ...], bool] = {}  # a set of due elements -> whether a device is among them
        self._instants: dict[tuple[str, ...], CompiledInstant] = {}  # due elements -> their instant
        self._interpret_why: str | None = None
        self._recorded: frozenset[str] | None = None  # see record_commits_of (None: all)
        self._compiled = not debug  # see interpreted
        self._world_us = 0  # the last time run_until moved the world to (it starts at 0)
        phases = dict(phases_us or {})
        periods = dict(periods_us or {})
        instances = []
        clocks: dict[str, Clock] = {}
        for inst in agent.elements:
            if inst.slot in periods or inst.symbol in periods:
                inst = replace(inst, period_us=int(periods[inst.slot] if inst.slot in periods else periods[inst.symbol]))
            phase = phases.get(inst.slot, phases.get(inst.symbol, inst.phase_us))
            clocks[inst.slot] = Clock(inst.period_us, phase)
            instances.append(inst)
        base = plan_of(agent)
        #: the plan this run runs: the compiler's, under the behaviours chosen, on these clocks
        self.plan: RunPlan = base.with_clocks(
            {slot: c for slot, c in clocks.items() if c != base.element(slot).clock}).run(self.behaviours)
        for inst in instances:
            self._elements[inst.slot] = self._element_state(inst, devices, initial.get(inst.slot, {}))
        self.idle = self.plan.idle
        for slot in self.idle:
            self._elements[slot].next_tick_us = _NEVER
        #: read-only views of the elements, by slot
        self.elements: Mapping[str, ElementView] = MappingProxyType(
            {slot: ElementView(e, slot in self.idle) for slot, e in self._elements.items()})
        # the clocks: a heap of (next tick, declaration order, element), idle elements left out
        self._order = {slot: i for i, slot in enumerate(self._elements)}
        self._clock = [(e.next_tick_us, self._order[slot], slot) for slot, e in self._elements.items()
                       if slot not in self.idle]
        heapq.heapify(self._clock)
        # for the hot loop: each producer's links as (producer, buffer, consumer, buffer) states,
        # each element's inputs that are not optional, and a step context to reuse (its time moved
        # to each step) while no run records the values its steps name
        self._routes: dict[str, tuple] = {
            p: tuple((self._elements[ln.producer], ln.producer_buffer, self._elements[ln.consumer], ln.consumer_buffer)
                     for ln in lns) for p, lns in self.plan.links_from.items()}
        self._required: dict[str, tuple[str, ...]] = {e.slot: e.required for e in self.plan.plan.elements}
        self._contexts: dict[str, StepContext] = {
            slot: StepContext(e.instance.period_us * 1e-6, self.fallbacks, None, 0, e) for slot, e in self._elements.items()}
        self._prime_devices()

    @staticmethod
    def choose_behaviours(agent: AgentDefinition, behaviour: str | None,
                          chosen: Mapping[str, str]) -> dict[str, str]:
        """What each control subsystem (by slot) runs: ``chosen`` names it by the subsystem (slot
        or symbol) or by its agent; else ``behaviour`` where the subsystem has it; else (another
        agent's subsystem in a system) its first behaviour. ValueError for a choice that is none."""
        controls = [e for e in agent.elements if e.definition.kind == "control_subsystem" and e.behaviours]
        keys = {k for e in controls for k in (e.slot, e.symbol, agent.agent_of(e.slot).name)}
        unknown = sorted(set(chosen) - keys)
        if unknown:
            raise ValueError(f"{agent.name} has no control subsystem or agent {', '.join(map(repr, unknown))} "
                             f"to choose a behaviour for (it has: {', '.join(sorted(keys)) or 'none'})")
        out: dict[str, str] = {}
        for e in controls:
            own = tuple(e.behaviours) + tuple(e.definition.tasks)
            name = next((chosen[k] for k in (e.slot, e.symbol, agent.agent_of(e.slot).name) if k in chosen), None)
            if name is not None and name not in own:
                raise ValueError(f"{e.symbol} has no behaviour or task {name!r}; choose one of: {', '.join(own)}")
            if name is None:
                if behaviour is None:
                    continue
                if behaviour in own:
                    name = behaviour
                elif any(behaviour in tuple(o.behaviours) + tuple(o.definition.tasks) for o in controls):
                    name = own[0]  # the run's behaviour is another subsystem's
                else:
                    raise ValueError(f"{e.symbol} has no behaviour or task {behaviour!r}")
            out[e.slot] = name
        return out

    def _element_state(self, inst: ElementInstance, devices: Mapping[str, Device],
                       memory: Mapping[str, Any]) -> ElementState:
        """An element's state at instant 0: its plan's steps bound to its definition's methods,
        its memory, its clock."""
        d = inst.definition
        task = None
        if inst.is_device:
            if inst.device not in devices:
                raise KeyError(f"{inst.symbol} is bound to device {inst.device!r}, which the world "
                               f"does not provide (it has: {', '.join(sorted(devices)) or 'none'})")
            fns: tuple = ()
            steps: tuple = ()
            plan = self.plan.step(inst.slot)
        else:
            chosen = self.plan.behaviour_of(inst.slot)
            if chosen in d.tasks:
                task = self._task_state(inst, d.tasks[chosen])
                fns = tuple(dict.fromkeys((s, getattr(d, s)) for b in task.info.states
                                          for s in inst.behaviours[b]))
                steps = task.steps[task.current]
                plan = task.plans[task.current]
            else:
                plan = self.plan.step(inst.slot)
                fns, steps = self._behaviour_steps(inst, plan)
        self.functions_of[inst.slot] = fns
        for k, v in memory.items():
            if self.debug:
                d.memory[k].check(v, f"{inst.symbol} memory {k}")
            freeze(v)
        return ElementState(
            inst, steps, {k: None for k in d.inputs}, {k: None for k in d.outputs}, dict(memory),
            self.plan.plan.element(inst.slot).clock.phase_us, device=devices.get(inst.device or ""),
            task=task, plan=plan)

    def _behaviour_steps(self, inst: ElementInstance, plan: StepPlan) -> tuple[tuple, tuple]:
        """The functions of a step of the plan, and what computes them: the fused step (not in
        debug mode, where each runs on its own)."""
        d = inst.definition
        fns = tuple((s, getattr(d, s)) for s in plan.functions)
        fused = None if self.debug else plan.fused
        return fns, (((fused, getattr(d, fused)),) if fused else fns)

    def _task_state(self, inst: ElementInstance, info: TaskInfo) -> TaskState:
        steps, plans = {}, {}
        for b in info.states:
            plans[b] = self.plan.step(inst.slot, b)
            _, steps[b] = self._behaviour_steps(inst, plans[b])
        return TaskState(info, info.initial, steps, plans)

    def _prime_devices(self) -> None:
        """Instant 0: the real receptors' and effectors' first readings are in their output buffers
        and have reached their consumers before any function runs."""
        for slot, e in self._elements.items():
            if e.device is not None and e.instance.definition.outputs and slot not in self.idle:
                outputs = self._compute(e, write=False).outputs
                for v in outputs.values():
                    freeze(v)
                e.outputs.update(outputs)
                e.committed(outputs, 0)
        self._transport()

    def _transport(self, producers: list[str] | None = None) -> None:
        """Producers' output buffers reach their consumers' input buffers (between steps); only the
        links out of ``producers`` (those that just committed) when given, all links otherwise."""
        now = self.time_us
        if producers is None:
            for ln in self.agent.links:
                producer, consumer = self._elements[ln.producer], self._elements[ln.consumer]
                consumer.receive(ln.consumer_buffer, producer.outputs[ln.producer_buffer],
                                 producer.output_times.get(ln.producer_buffer, -1),
                                 producer.output_origins.get(ln.producer_buffer, -1), now)
        else:
            routes = self._routes
            for p in producers:
                for producer, out, consumer, into in routes.get(p, ()):
                    consumer.receive(into, producer.outputs[out], producer.output_times.get(out, -1),
                                     producer.output_origins.get(out, -1), now)
        for hook in self._after_transport:
            hook(self)

    # ---- extension points ----
    def _instance(self, element: str) -> ElementInstance:
        try:
            return self.agent.element(element)
        except KeyError:
            raise KeyError(f"agent {self.agent.name} has no element {element!r} (it has: "
                           f"{', '.join(e.symbol for e in self.agent.elements)})") from None

    @staticmethod
    def _memory_slot(inst: ElementInstance, name: str) -> str:
        """A memory field's slot from its slot or its spec symbol."""
        if name in inst.definition.memory:
            return name
        for slot, symbol in inst.memory_symbols.items():
            if symbol == name:
                return slot
        known = ", ".join(inst.memory_symbols.get(k, k) for k in inst.definition.memory) or "none"
        raise KeyError(f"{inst.symbol} has no memory field {name!r} (it has: {known})")

    def element(self, slot_or_symbol: str) -> ElementView:
        return self.elements[self._instance(slot_or_symbol).slot]

    def wrap_steps(self, wrapper: StepWrapper) -> None:
        """Wrap what every running element computes per step (timing, watching inputs):
        ``wrapper(element, function_slot, fn)`` returns the callable used from now on."""
        for slot, e in self._elements.items():
            view = self.elements[slot]
            if e.task is not None:
                task = e.task
                task.steps = {b: tuple((f, wrapper(view, f, fn)) for f, fn in step) for b, step in task.steps.items()}
                e.functions = task.steps[task.current]
            else:
                e.functions = tuple((f, wrapper(view, f, fn)) for f, fn in e.functions)

    def delegate_steps(self, element: str, make_step: Callable[[ElementView, str], Callable]) -> None:
        """Compute ``element``'s steps elsewhere (another process): ``make_step(element, slot)``
        returns the callable used in place of the function or fused step ``slot``, with its
        signature ``(x, m, ctx) -> (outputs, memory)``. The scheduler still owns the clocks, the
        age limits, the commit and transport, and evaluates a task's guards on its copy of the
        memory, which the delegate's memory updates keep equal. Call it before :meth:`wrap_steps`
        so that the wrappers wrap the delegate."""
        view = self.element(element)
        self.wrap_steps(lambda v, slot, fn: make_step(v, slot) if v.slot == view.slot else fn)

    def observe_named_values(self, element: str) -> None:
        """Keep the values each step of ``element`` names (its functions' locals, by symbol) for
        :attr:`ElementView.named_values` (recording; costs a dict per step of that element)."""
        e = self._elements[element]
        if e.named is None:
            e.named = {}
        self._decide()

    def add_after_transport(self, hook: TransportHook) -> None:
        """``hook(scheduler)`` runs after every transport of buffers, between steps: the place
        where what an input receives may be altered (faults), see :meth:`replace_input`."""
        self._after_transport.append(hook)

    def add_before_compute(self, hook: Callable[["Scheduler", list[ElementView]], None]) -> None:
        """``hook(scheduler, elements)`` runs at every tick once it is known which elements
        compute at this instant, before any of them does (their steps are independent: each reads
        the snapshot at i): the place to start steps computed elsewhere, so that they overlap."""
        self._before_compute.append(hook)
        self._decide()

    def memory_record(self, element: str) -> Record:
        """The element's memory now as an immutable record (after a step's commit: its memory at
        i+1, which its next step reads as its memory at i; the same record, built once)."""
        return self._elements[element].memory_record()

    def step_inputs(self, element: str, at_us: int | None = None) -> Record:
        """The input record ``x`` the element's step at this instant (or at time ``at_us``, were
        nothing delivered before then) reads: its input buffers, those older than their age limit
        as none (counting nothing; the step counts them)."""
        e = self._elements[element]
        ages = e.instance.definition.max_age_us
        if not ages:
            return Record(e.inputs)
        now = self.time_us if at_us is None else at_us
        return Record({slot: None if slot in ages and v is not None and now - e.input_times.get(slot, now) > ages[slot]
                       else v for slot, v in e.inputs.items()})

    def step_times(self, element: str) -> tuple[InputTime, ...]:
        """What is known of the inputs whose times (``new``, ``age``, ``origin``, ``at``) the
        element's step reads (:class:`~easpec.runtime.agent.InputTime` each): what a step computed
        elsewhere is told besides its inputs (() when it reads none)."""
        e = self._elements[element]
        slots = e.plan.times
        return e.times_of(slots) if slots else ()

    def record_commits_of(self, elements) -> None:
        """Give ``on_commit`` the records of these elements' steps only (slots): a record is
        built for each step, so a caller that looks at some elements spares the others'."""
        self._recorded = frozenset(elements)
        self._instants.clear()

    def time_steps(self) -> None:
        """Time what every element's steps compute (its functions, or whatever computes them in
        their place), by slot, into :attr:`step_seconds`: two clock reads per step."""
        if self.step_seconds is None:
            self.step_seconds = {slot: 0.0 for slot in self._elements}

    def advance_world_at_devices_only(self) -> None:
        """From now on :meth:`run_until` moves the world only to the instants at which a real
        effector or receptor acts (and to the last instant it runs), not to those at which only
        virtual elements and control subsystems step: what they compute depends on their buffers
        alone. For a world whose motion between two instants does not depend on being stopped
        at the instants between (a fixed-step simulation) and a caller that needs the world at
        no other instant (no pacing to the wall clock, nothing moved by hand)."""
        self._devices_move_world = True

    def add_run_condition(self, condition: RunCondition) -> None:
        """``condition(scheduler, element)`` must hold for an element to run at a tick (a hung
        element is one whose condition fails)."""
        self._run_conditions.append(condition)
        self._decide()

    def replace_input(self, element: str, buffer: str, value: Any, produced_us: int | None = None) -> None:
        """Put ``value`` into an input buffer in place of what was delivered (keeping its
        production time unless ``produced_us`` is given, then taken as its origin too); meant for
        after-transport hooks."""
        e = self._elements[element]
        if buffer not in e.inputs:
            raise KeyError(f"{e.instance.symbol} has no input buffer {buffer!r}")
        e.inputs[buffer] = freeze(value)
        if produced_us is not None:
            e.input_times[buffer] = produced_us
            e.input_origins[buffer] = produced_us

    def input_age_us(self, element: str, buffer: str) -> int | None:
        """Age of the value in an input buffer now (None: it never received one)."""
        produced = self._elements[element].input_times.get(buffer)
        return None if produced is None or produced < 0 else self.time_us - produced

    def load_snapshot(self, element: str, inputs: Mapping[str, Any] | None = None,
                      memory: Mapping[str, Any] | None = None,
                      input_times: Mapping[str, int] | None = None) -> None:
        """Set an element's inputs, memory and input ages to a recorded instant (replays,
        benchmarks, tests of single steps)."""
        e = self._elements[element]
        for k, v in (inputs or {}).items():
            if k not in e.inputs:
                raise KeyError(f"{e.instance.symbol} has no input buffer {k!r}")
            e.inputs[k] = freeze(v)
        for k, v in (memory or {}).items():
            e.memory[self._memory_slot(e.instance, k)] = freeze(v)
            e.memory_snapshot = None
        e.input_times.update(input_times or {})
        e.input_origins.update(input_times or {})  # a recorded instant's origins are not kept: its times

    # ---- stepping ----
    def set_next_ticks(self, ticks: Mapping[str, int]) -> None:
        """Move elements' clocks (slot -> time of their next tick, in us); for tests and benchmarks."""
        for slot, t in ticks.items():
            self._elements[slot].next_tick_us = t
        self._clock[:] = [(e.next_tick_us, self._order[slot], slot) for slot, e in self._elements.items()
                          if slot not in self.idle and e.next_tick_us < _NEVER]  # (the same list: lent out)
        heapq.heapify(self._clock)

    def next_event_us(self) -> int:
        return self._clock[0][0] if self._clock else _NEVER

    def tick(self, advance_world: Callable[[int], None] | None = None) -> list[str]:
        """Run every element due at the next event time; returns the slots of those that ran.
        ``advance_world(t)`` moves the world to that time first (see :meth:`run_until`)."""
        clock = self._clock
        now = clock[0][0]
        self.time_us = now
        slots = []  # popped in (time, declaration order): already in declaration order
        while clock and clock[0][0] == now:
            slots.append(heappop(clock)[2])
        key = tuple(slots)
        if advance_world is not None:
            moves = self._moves_world.get(key)
            if moves is None:
                moves = self._moves_world[key] = any(self._elements[s].device is not None for s in key)
            if moves or not self._devices_move_world:
                advance_world(now)
                self._world_us = now
        if self._compiled:
            instant = self._instants.get(key)
            if instant is None:
                instant = self._instants[key] = compile_instant(self._instant_parts(), key)
            return instant.run(now)
        elements = self._elements
        due = [elements[s] for s in slots]
        if self._run_conditions:
            runnable = [e for e in due if self._may_run(e)]
        else:  # (_may_run without conditions; an element without required inputs is always ready)
            required = self._required
            runnable = [e for e in due if e.device is not None or not required[e.instance.slot] or self._ready(e)]
        if self._before_compute and runnable:
            views = [self.elements[e.instance.slot] for e in runnable]
            for hook in self._before_compute:
                hook(self, views)
        results = [self._compute(e) for e in runnable]
        for step in results:  # commit together: instant i+1
            self._commit(step, now)
        ran = [step.element.instance.slot for step in results]
        self._transport(ran)
        order = self._order
        for e in due:
            e.next_tick_us += e.instance.period_us
            heappush(clock, (e.next_tick_us, order[e.instance.slot], e.instance.slot))
        return ran

    @property
    def interpreted(self) -> str | None:
        """Why the ticks are interpreted, element by element, rather than run by the compiled
        instants of :mod:`easpec.runtime.instants` (None: they are compiled): debug mode or
        recorded named values, which they do not cover."""
        if self.debug:
            return "debug mode checks every value"
        if any(e.named is not None for e in self._elements.values()):
            return "named values are recorded"
        return self._interpret_why

    def interpret(self, why: str) -> None:
        """Tick element by element from now on (tests comparing the two ways; ``why`` is said
        by :attr:`interpreted`)."""
        self._interpret_why = why
        self._decide()

    def _decide(self) -> None:
        """Whether the next ticks run compiled: after anything that changes :attr:`interpreted`."""
        self._compiled = self.interpreted is None

    def instant_source(self, elements: tuple[str, ...]) -> str:
        """The compiled text of the instants at which exactly ``elements`` (slots, declaration
        order) tick: what the scheduler runs then."""
        key = tuple(elements)
        if key not in self._instants:
            self._instants[key] = compile_instant(self._instant_parts(), key)
        return self._instants[key].source

    def _instant_parts(self) -> InstantParts:
        return InstantParts(self, self._elements, self._contexts, self._required, self._routes, self._recorded,
                            self._clock, self._order, self._after_transport, self._before_compute,
                            self._run_conditions, self.elements, self._count_stale,
                            self._count_non_finite, self._step_error, self._transition, self._switch_behaviour,
                            self._compute_each)

    def _may_run(self, e: ElementState) -> bool:
        """Devices always run; a virtual element once it is ready. Every run condition is
        evaluated (each may count what it held back), and all must agree."""
        if self._run_conditions:
            view = self.elements[e.instance.slot]
            verdicts = [c(self, view) for c in self._run_conditions]
            if not all(verdicts):
                return False
        return e.device is not None or self._ready(e)

    def _ready(self, e: ElementState) -> bool:
        """An element's instant 0 is its first tick at which every input buffer that is not
        optional holds a value: before that it has nothing to compute from."""
        inputs = e.inputs
        for slot in self._required[e.instance.slot]:
            if inputs[slot] is None:
                return False
        return True

    def run_until(self, t_us: int, advance_world: Callable[[int], None] | None = None) -> None:
        """Tick until simulated time t_us, or until a task has entered a final state (:attr:`ended`);
        ``advance_world(t)`` moves the world to time t first."""
        while self._clock and self._clock[0][0] <= t_us and self.ended is None:  # (set_next_ticks may replace the clock)
            self.tick(advance_world)
        if advance_world is not None and self._world_us < self.time_us:  # the world at the last instant run
            advance_world(self.time_us)
            self._world_us = self.time_us

    def _compute(self, e: ElementState, write: bool = True) -> "_Computed":
        inst = e.instance
        if e.device is not None:
            for value in e.inputs.values():
                if value is not None and write:
                    e.device.write(value)
            outputs: dict = {}
            if inst.definition.outputs:
                reading = e.device.read()
                if isinstance(reading, dict) and not isinstance(reading, Record):
                    reading = Record(reading)
                for slot in inst.definition.outputs:
                    outputs[slot] = reading
            return _Computed(e, outputs, {}, None, None)
        inputs = dict(e.inputs)  # the snapshot at instant i
        ages = inst.definition.max_age_us
        if ages:
            now = self.time_us
            times = e.input_times
            for slot, limit in ages.items():
                if inputs[slot] is not None and now - times.get(slot, now) > limit:
                    inputs[slot] = None  # older than its limit: treated as missing
                    self._count_stale(inst.slot, slot)
        examined = e.examined
        for slot, v in inputs.items():
            if v is not None:
                known = examined.get(slot)
                if known is None or known[0] is not v:
                    known = examined[slot] = (v, non_finite(v))
                if known[1]:
                    self._count_non_finite(inst.slot, slot)
        x = Record.of(inputs)
        m = e.memory_snapshot
        if m is None:
            m = e.memory_record()
        if e.named is None:  # the element's context, its time moved to this step
            ctx = self._contexts[inst.slot]
            ctx.now_us = self.time_us
        else:
            ctx = StepContext(inst.period_us * 1e-6, self.fallbacks, {}, self.time_us, e)
        timed = self.step_seconds
        if timed is not None:
            t0 = time.perf_counter()
        functions = e.functions
        if len(functions) == 1:  # a fused step (or a single function): its dicts are the step's
            try:
                outputs, memory = functions[0][1](x, m, ctx)
            except Exception as exc:
                raise self._step_error(e, functions[0][0], exc) from exc
        else:
            outputs, memory = self._compute_each(e, x, m, ctx)
        if timed is not None:
            timed[inst.slot] += time.perf_counter() - t0
        if ctx.named is not None:
            e.named = ctx.named
        if e.task is not None:
            e.task.pending = self._transition(e, x, m, ctx)
        return _Computed(e, outputs, memory, x, m)

    def _compute_each(self, e: ElementState, x: Record, m: Record, ctx: StepContext) -> tuple[dict, dict]:
        """A step computed function by function (debug mode, or no fused step): their outputs
        and memory updates together."""
        outputs: dict = {}
        memory: dict = {}
        for slot, fn in e.functions:
            try:
                out, mem = fn(x, m, ctx)
            except Exception as exc:
                raise self._step_error(e, slot, exc) from exc
            outputs.update(out)
            memory.update(mem)
        return outputs, memory

    def _count_stale(self, element: str, slot: str) -> None:
        """A value older than its age limit, hidden from a step (given as none)."""
        self.stale_reads += 1
        key = (element, slot)
        self.stale_by_input[key] = self.stale_by_input.get(key, 0) + 1

    def _count_non_finite(self, element: str, slot: str) -> None:
        key = (element, slot)
        self.non_finite_by_input[key] = self.non_finite_by_input.get(key, 0) + 1

    def _step_error(self, e: ElementState, slot: str, exc: Exception) -> SpecRuntimeError:
        inst = e.instance
        where = spec_location(exc) or self.agent.source
        symbol = inst.definition.functions[slot].symbol if slot in inst.definition.functions else \
            "the step of " + ", ".join(inst.definition.functions[f].symbol for f, _ in self.functions_of[inst.slot])
        return SpecRuntimeError(f"{where}: in {symbol} of {inst.symbol} at step {e.step}: {type(exc).__name__}: {exc}")

    def _transition(self, e: ElementState, x: Record, m: Record, ctx: StepContext) -> TransitionInfo | None:
        """The first transition out of the current behaviour whose guard holds on the snapshot."""
        assert e.task is not None
        d = e.instance.definition
        for t in e.task.info.leaving(e.task.current):
            try:
                holds = getattr(d, t.guard)(x, m, ctx)
            except Exception as exc:
                raise SpecRuntimeError(f"{t.where}: in the condition of {t.source} -> {t.target} of "
                                       f"{e.instance.symbol} at step {e.step}: {type(exc).__name__}: {exc}") from exc
            if holds:
                return t
        return None

    def _commit(self, step: "_Computed", now: int) -> None:
        e, outputs, memory = step.element, step.outputs, step.memory
        behaviour = e.plan.behaviour  # (before a task switches it)
        if self.debug:
            d = e.instance.definition
            for k, v in outputs.items():
                try:
                    d.outputs[k].check(v, f"{e.instance.symbol} output {e.instance.buffers.get(k, k)}")
                except BufferTypeError as exc:
                    raise SpecRuntimeError(f"{self.agent.source}: step {e.step}: {exc}") from exc
            for k, v in memory.items():
                try:
                    d.memory[k].check(v, f"{e.instance.symbol} memory {k}")
                except BufferTypeError as exc:
                    raise SpecRuntimeError(f"{self.agent.source}: step {e.step}: {exc}") from exc
        for v in outputs.values():
            if type(v) is ndarray:  # freeze(v), inlined for the common case (read-only stays read-only)
                v.setflags(write=False)
            else:
                freeze(v)
        for v in memory.values():
            if type(v) is ndarray:
                v.setflags(write=False)
            else:
                freeze(v)
        e.outputs.update(outputs)
        e.committed(outputs, now)
        if memory:
            e.memory.update(memory)
            e.memory_snapshot = None
        e.step += 1
        if e.task is not None and e.task.pending is not None:
            self._switch_behaviour(e, now)
        if self.on_commit is not None and (self._recorded is None or e.instance.slot in self._recorded):
            self.on_commit(StepRecord(e.instance.slot, now, e.step, outputs, memory, behaviour, step.inputs,
                                      step.memory_before))

    def _switch_behaviour(self, e: ElementState, now: int) -> None:
        """A task's transition taken at the step just committed: the next step runs its target."""
        assert e.task is not None and e.task.pending is not None
        t, task = e.task.pending, e.task
        task.pending = None
        task.current = t.target
        e.functions = task.steps[t.target]
        e.plan = task.plans[t.target]
        self.transitions.append(TransitionRecord(e.instance.slot, now, e.step, t.source, t.target,
                                                 t.condition, t.where))
        if t.target in task.info.final and self.ended is None:
            self.ended = self.transitions[-1]
