"""The state the scheduler keeps for each element (buffers, memory, clocks, the task it runs), the
read-only view of it that everything outside the scheduler gets, and the records of what happened
(commits, switches of behaviour). Only :mod:`.scheduler` mutates an :class:`ElementState`."""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Callable, Mapping, Protocol

from .agent import ElementInstance, InputTime, TaskInfo, TransitionInfo, value_at
from .plan import StepPlan
from .values import Record

if TYPE_CHECKING:
    from .scheduler import Scheduler


class Device(Protocol):
    def read(self) -> Any: ...
    def write(self, value: Any) -> None: ...


@dataclass
class TaskState:
    """A control subsystem running a task: its current behaviour, what computes each of the
    task's behaviours and the plan's step for it, and the transition taken at the step being
    computed (applied at commit)."""

    info: TaskInfo
    current: str
    steps: dict[str, tuple[tuple[str, Callable], ...]]
    plans: dict[str, StepPlan]
    pending: TransitionInfo | None = None


@dataclass(frozen=True)
class TransitionRecord:
    """A switch of behaviour: at the step at ``time_us`` the guard of ``source -> target`` held,
    so the steps from the next one run ``target``."""

    element: str
    time_us: int
    step: int
    source: str
    target: str
    condition: str
    where: str


@dataclass
class ElementState:
    instance: ElementInstance
    functions: tuple[tuple[str, Callable], ...]
    inputs: dict[str, Any]
    outputs: dict[str, Any]
    memory: dict[str, Any]
    next_tick_us: int
    step: int = 0
    device: Device | None = None
    output_times: dict[str, int] = field(default_factory=dict)  # when each output was committed
    input_times: dict[str, int] = field(default_factory=dict)  # when each input's value was produced
    named: dict[str, Any] | None = None  # the values its last step named, when observed
    task: TaskState | None = None
    #: the time of the oldest reading behind each value (a real element's tick; see :meth:`committed`)
    output_origins: dict[str, int] = field(default_factory=dict)
    input_origins: dict[str, int] = field(default_factory=dict)
    fresh: set[str] = field(default_factory=set)  # inputs that received a value since its last step
    histories: dict[str, deque] = field(default_factory=dict)  # input slot -> (origin, value), oldest first
    plan: StepPlan = StepPlan("")  # the plan's step it computes now (what it reads and writes)
    #: its memory as a record, for the snapshot of its next step and whoever checks the last one
    #: (None: not built since the memory last changed; see :meth:`memory_record`)
    memory_snapshot: Record | None = None
    #: input slot -> (the value last examined for NaN/Inf, whether it holds one): buffer values are
    #: immutable, so a value is examined once, at the first step that is given it
    examined: dict[str, tuple[Any, bool]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._history_limits = dict(self.instance.definition.history_us)

    def memory_record(self) -> Record:
        """Its memory now as an immutable record: built once after each change, shared by the
        next step's snapshot at i and a check of the last step (its memory at i+1)."""
        m = self.memory_snapshot
        if m is None:
            m = self.memory_snapshot = Record.of(self.memory.copy())
        return m

    def committed(self, outputs: Mapping[str, Any], now_us: int) -> None:
        """The end of a step at ``now_us``: its outputs' times, and their origins: the oldest origin
        of the inputs each one's value depends on (a device's reading, or a value that depends on
        no input: the step itself). The inputs seen by this step are no longer new."""
        times, origins = self.output_times, self.output_origins
        for k in outputs:
            times[k] = now_us
            origins[k] = now_us
        plan = self.plan.origins if outputs else ()
        if plan:
            received = self.input_origins
            for k, reads in plan:
                if k in outputs:
                    oldest = now_us
                    for r in reads:
                        t = received.get(r, -1)
                        if 0 <= t < oldest:
                            oldest = t
                    origins[k] = oldest
        if self.fresh:
            self.fresh.clear()

    def receive(self, slot: str, value: Any, produced_us: int, origin_us: int, now_us: int) -> None:
        """Transport (between steps): a producer's value reaches input ``slot``."""
        self.inputs[slot] = value
        self.input_times[slot] = produced_us
        self.input_origins[slot] = origin_us
        if produced_us < 0:  # the producer has produced nothing yet
            return
        self.fresh.add(slot)
        limit = self._history_limits.get(slot) if self._history_limits else None
        if limit is not None:
            history = self.histories.setdefault(slot, deque())
            history.append((origin_us, value))
            while len(history) > 1 and history[0][0] < now_us - limit:
                history.popleft()

    # ---- InputTimes (runtime/agent.py), for the step's context ----
    def is_new(self, slot: str) -> bool:
        return slot in self.fresh

    def produced_us(self, slot: str) -> int | None:
        t = self.input_times.get(slot)
        return None if t is None or t < 0 else t

    def origin_us(self, slot: str) -> int | None:
        t = self.input_origins.get(slot)
        return None if t is None or t < 0 else t

    def value_at(self, slot: str, origin_us: int) -> Any:
        return value_at(self.histories.get(slot, ()), origin_us)

    def times_of(self, slots: tuple[str, ...]) -> tuple[InputTime, ...]:
        """What is known of the values in inputs ``slots`` now, as :class:`~.agent.GivenInputTimes` takes it."""
        times, origins, fresh, histories = self.input_times, self.input_origins, self.fresh, self.histories
        return tuple(InputTime(k, times.get(k, -1), origins.get(k, -1), k in fresh, tuple(histories.get(k, ())))
                     for k in slots)


class ElementView:
    """Read-only access to one element's state for the harness, faults, recording and tests:
    its buffers, memory and the ages of its inputs. Nothing outside the scheduler mutates them."""

    __slots__ = ("_state", "_idle")

    def __init__(self, state: ElementState, idle: bool) -> None:
        self._state = state
        self._idle = idle

    @property
    def instance(self) -> ElementInstance:
        return self._state.instance

    @property
    def slot(self) -> str:
        return self._state.instance.slot

    @property
    def symbol(self) -> str:
        return self._state.instance.symbol

    @property
    def kind(self) -> str:
        return self._state.instance.definition.kind

    @property
    def step(self) -> int:
        return self._state.step

    @property
    def idle(self) -> bool:
        """Whether the element never runs under this behaviour (nobody reads its outputs)."""
        return self._idle

    @property
    def next_tick_us(self) -> int:
        return self._state.next_tick_us

    @property
    def inputs(self) -> Mapping[str, Any]:
        return MappingProxyType(self._state.inputs)

    @property
    def outputs(self) -> Mapping[str, Any]:
        return MappingProxyType(self._state.outputs)

    @property
    def memory(self) -> Mapping[str, Any]:
        return MappingProxyType(self._state.memory)

    def input_time_us(self, buffer: str) -> int | None:
        """When the value in input ``buffer`` was produced (None: never received one)."""
        return self._state.input_times.get(buffer)

    def input_origin_us(self, buffer: str) -> int | None:
        """The time of the oldest reading behind the value in input ``buffer`` (None: no value)."""
        return self._state.origin_us(buffer)

    def output_time_us(self, buffer: str) -> int | None:
        """When output ``buffer`` was last committed (None: never)."""
        return self._state.output_times.get(buffer)

    @property
    def named_values(self) -> Mapping[str, Any]:
        """The values the element's last step named (spec symbol -> value), once
        :meth:`Scheduler.observe_named_values` asked for them; empty otherwise."""
        return MappingProxyType(self._state.named or {})

    @property
    def observes_named_values(self) -> bool:
        """Whether its steps keep the values they name (see :meth:`Scheduler.observe_named_values`)."""
        return self._state.named is not None

    @property
    def step_functions(self) -> tuple[str, ...]:
        """The slots of what one step computes now: the fused step, or each function (debug)."""
        return tuple(f for f, _ in self._state.functions)

    @property
    def running_functions(self) -> tuple[str, ...]:
        """The slots of the transition functions this element runs now (its behaviour's, or all)."""
        return self._state.plan.functions

    @property
    def step_plan(self) -> StepPlan:
        """The plan's step it computes now: the inputs it reads (``reads``) and whose times it reads
        (``times``), the outputs it writes (``outputs``), its functions."""
        return self._state.plan

    @property
    def behaviour(self) -> str | None:
        """The behaviour of a control subsystem running a task now (None: not running a task)."""
        return self._state.task.current if self._state.task is not None else None


#: ``wrapper(element, function_slot, fn) -> fn``: wraps what an element computes in one step
StepWrapper = Callable[[ElementView, str, Callable], Callable]
#: ``hook(scheduler)``: runs after every transport, between steps
TransportHook = Callable[["Scheduler"], None]
#: ``condition(scheduler, element) -> bool``: the element may run at this tick
RunCondition = Callable[["Scheduler", ElementView], bool]


@dataclass
class StepRecord:
    """What one element committed at one tick (for traces, monitors and tests): its outputs and
    the memory fields it wrote for i+1, and what it computed them from: the behaviour of the step
    ("": an element without behaviours, or a device) and the snapshot at i (the inputs ``x`` and
    memory ``m`` its functions were given; None for a device)."""

    element: str
    time_us: int
    step: int
    outputs: dict[str, Any]
    memory: dict[str, Any]
    behaviour: str = ""
    inputs: Record | None = None
    memory_before: Record | None = None
