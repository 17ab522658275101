"""What a compiled agent is, as data: element definitions (the classes a generated module
defines), their instances in an agent, the links between their buffers, and the context one step
of a transition function runs in. Never imports the compiler."""
from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Callable, Mapping, NamedTuple, Protocol

from .kinds import ElementKind

if TYPE_CHECKING:
    from .plan import AgentPlan


@dataclass(frozen=True)
class FunctionInfo:
    """A transition function of an element definition, as the scheduler needs it: the spec symbol,
    the output buffers and memory fields it writes at i+1, the input buffers it reads at i, and,
    for each output, the inputs its value depends on (``origins``: what its origin is the oldest
    of; an output missing there depends on all of ``reads``), the inputs whose times it reads
    (``times``: ``new``, ``age``, ``origin``, ``at``), and where each output and memory field it
    writes is written (``output_lines``, ``memory_lines``)."""

    symbol: str
    outputs: tuple[str, ...] = ()
    memory: tuple[str, ...] = ()
    reads: tuple[str, ...] = ()
    values: tuple[str, ...] = ()  # the symbols of the values it names (\Theta_c, ^E_O P_c, ...)
    origins: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    times: tuple[str, ...] = ()
    #: output slot -> the spec line (file:line) of the statement writing it; memory slot -> likewise:
    #: what a counterexample names besides the invariant that failed
    output_lines: Mapping[str, str] = field(default_factory=dict)
    memory_lines: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class TransitionInfo:
    """``source -> target`` of a task: ``guard`` names the element definition's method that tests
    the condition on instant-i inputs and memory; ``condition`` is it as written, ``where`` its
    spec line, ``reads`` the input buffers it reads."""

    source: str
    target: str
    guard: str
    condition: str
    where: str
    reads: tuple[str, ...] = ()


@dataclass(frozen=True)
class TaskInfo:
    """A task of a control subsystem: its behaviours as a finite state machine. ``states`` are the
    behaviours reachable from ``initial`` (it first); ``transitions`` are in written order."""

    name: str
    initial: str
    states: tuple[str, ...]
    transitions: tuple[TransitionInfo, ...]
    final: tuple[str, ...] = ()

    def leaving(self, state: str) -> tuple[TransitionInfo, ...]:
        return tuple(t for t in self.transitions if t.source == state)


@dataclass(frozen=True)
class InvariantInfo:
    """An invariant of an element definition: ``holds`` names the method testing it on one step
    (inputs ``x`` and memory ``m`` at instant i, outputs ``y`` and memory ``n`` at i+1), ``assume``
    the one testing its assumption on ``x``, ``m`` (None: none). ``where`` is its spec line,
    ``text`` what holds as written, ``assumes`` the assumption; ``behaviour`` "" means every
    behaviour, ``reads`` its input buffers."""

    name: str
    where: str
    text: str
    holds: str
    assume: str | None = None
    assumes: str = ""
    behaviour: str = ""
    reads: tuple[str, ...] = ()

    def applies(self, behaviour: str | None) -> bool:
        """Whether it is required of a step computing ``behaviour`` (None, "": no behaviour)."""
        return not self.behaviour or self.behaviour == behaviour


@dataclass(frozen=True)
class CheckInfo:
    """The generated method ``method`` that checks, on one step, the invariants ``invariants`` (by
    name, in the order of its verdicts: the element's own, or one behaviour's): ``method(x, m, y,
    n, ctx, quiet)`` gives, for each, None (its assumption does not hold) or whether it holds;
    ``quiet`` is the context the assumptions count their fallbacks in (none are counted)."""

    method: str
    invariants: tuple[str, ...]


class FallbackCounter(dict):
    """How often each ``a ?? b`` of the spec fell back to ``b``, by its spec line: the faults the
    specification handled (no target, unreachable pose, stale data) made visible."""

    def count(self, site: str) -> None:
        self[site] = self.get(site, 0) + 1


class InputTimes(Protocol):
    """What the runtime knows of the values in an element's input buffers at instant i (the
    scheduler's element state provides it): for the spec's ``new``, ``age``, ``origin``, ``at``."""

    def is_new(self, slot: str) -> bool: ...
    def produced_us(self, slot: str) -> int | None: ...
    def origin_us(self, slot: str) -> int | None: ...
    def value_at(self, slot: str, origin_us: int) -> Any: ...


def value_at(history, origin_us: int) -> Any:
    """``at(x, t)`` over a history of (origin, value), oldest first: the value whose origin is the
    latest at or before ``origin_us`` (None: the history does not reach back to it)."""
    found, latest = None, -1
    for origin, value in history:
        if latest <= origin <= origin_us:
            found, latest = value, origin
    return found


class InputTime(NamedTuple):
    """What is known of the value in one input buffer at a step, for ``new``, ``age``, ``origin``
    and ``at``: when it was produced and the time of the oldest reading behind it (-1: none),
    whether it arrived since the element's previous step, and the values it held by origin,
    ((origin_us, value), ...) oldest first. A step computed in another process is told these
    (on the wire as a plain tuple, in this order)."""

    slot: str
    produced_us: int
    origin_us: int
    new: bool
    history: tuple


class GivenInputTimes:
    """:class:`InputTimes` from a record of them, for a step computed away from the scheduler's
    element state (in another process): ``entries`` are :class:`InputTime` records, or tuples of
    their fields in order (as the wire gives them)."""

    __slots__ = ("_entries",)

    def __init__(self, entries: tuple) -> None:
        self._entries = {e[0]: InputTime(*e) for e in entries}

    def is_new(self, slot: str) -> bool:
        e = self._entries.get(slot)
        return e is not None and e.new

    def produced_us(self, slot: str) -> int | None:
        e = self._entries.get(slot)
        return None if e is None or e.produced_us < 0 else e.produced_us

    def origin_us(self, slot: str) -> int | None:
        e = self._entries.get(slot)
        return None if e is None or e.origin_us < 0 else e.origin_us

    def value_at(self, slot: str, origin_us: int) -> Any:
        e = self._entries.get(slot)
        return None if e is None else value_at(e.history, origin_us)


@dataclass
class StepContext:
    """What a transition function reads besides its inputs and memory: the element's ``period``
    (seconds, the spec's ``period``), where it counts the fallbacks of ``??``, when a run records
    them, where it leaves the values it names (``named``: symbol -> value), and the time of the
    step (``now_us``) and of its inputs' values (``times``), for ``now``, ``new(x)``, ``age(x)``,
    ``origin(x)`` and ``at(x, t)``."""

    period: float
    fallbacks: FallbackCounter = field(default_factory=FallbackCounter)
    named: dict[str, Any] | None = None
    now_us: int = 0
    times: InputTimes | None = None

    def fell_back(self, site: str | tuple[str, ...], default: Any) -> Any:
        """``a ?? b`` with ``a`` none: count it at ``site`` (file:line) and give ``b``. Several
        sites: one value of a fused step standing for the ``??`` of the same operands on those
        lines (each of which would have fallen back), each counted."""
        if isinstance(site, tuple):
            for s in site:
                self.fallbacks.count(s)
        else:
            self.fallbacks.count(site)
        return default

    @property
    def now(self) -> float:
        """``now``: the time of instant i, seconds."""
        return self.now_us * 1e-6

    def new(self, slot: str) -> bool:
        """``new(x)``: x received a value since the element's previous step."""
        return self.times is not None and self.times.is_new(slot)

    def age(self, slot: str) -> float | None:
        """``age(x)``: seconds since x's value was produced (none: it never received one)."""
        produced = None if self.times is None else self.times.produced_us(slot)
        return None if produced is None else (self.now_us - produced) * 1e-6

    def origin(self, slot: str) -> float | None:
        """``origin(x)``: the time (s) of the oldest reading behind x's value."""
        origin = None if self.times is None else self.times.origin_us(slot)
        return None if origin is None else origin * 1e-6

    def at(self, slot: str, t: float) -> Any:
        """``at(x, t)``: the value x held whose origin is the latest at or before t (none: its
        history does not reach back to t)."""
        return None if self.times is None else self.times.value_at(slot, int(round(t * 1e6)))


class ElementDefinition:
    """Base of generated element classes: declared buffers (slot -> runtime type), data age limits
    of inputs, memory fields, transition functions (slot -> :class:`FunctionInfo`) and the step
    method computing each behaviour ("" for all functions of an element without behaviours)."""

    kind: str = ""
    inputs: Mapping = MappingProxyType({})
    max_age_us: Mapping = MappingProxyType({})  # input slot -> data age limit
    history_us: Mapping = MappingProxyType({})  # input slot -> how far back (by origin) it keeps values
    outputs: Mapping = MappingProxyType({})
    memory: Mapping = MappingProxyType({})
    functions: Mapping[str, FunctionInfo] = MappingProxyType({})
    fused_steps: Mapping[str, str] = MappingProxyType({})  # behaviour ("" for all) -> step method
    tasks: Mapping[str, TaskInfo] = MappingProxyType({})  # of a control subsystem, by name
    invariants: Mapping[str, InvariantInfo] = MappingProxyType({})  # by name
    #: behaviour ("" for all) -> the checks of the invariants a step of it requires, in order
    checks: Mapping[str, tuple[CheckInfo, ...]] = MappingProxyType({})


@dataclass(frozen=True)
class ElementInstance:
    slot: str
    symbol: str
    definition: type[ElementDefinition]
    period_us: int
    phase_us: int = 0
    device: str | None = None
    buffers: Mapping[str, str] = field(default_factory=dict)  # slot -> symbol as written in the spec
    behaviours: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    memory_symbols: Mapping[str, str] = field(default_factory=dict)  # memory slot -> symbol in the spec

    @property
    def is_device(self) -> bool:
        return ElementKind(self.definition.kind).is_device


@dataclass(frozen=True)
class Link:
    producer: str
    producer_buffer: str
    consumer: str
    consumer_buffer: str


@dataclass(frozen=True)
class Transmission:
    """One end of a link between agents, as the notation gives it: the transmission buffer
    ``buffer`` (slot) of ``element`` (the control subsystem c_j), ``direction`` "input"
    (${}^{T}_{x}c_{j,j'}$) or "output" (${}^{T}_{y}c_{j,j'}$), and the other end: the buffer
    ``peer_buffer`` of ``peer_element`` (c_{j'}) of agent ``peer`` (a_{j'}). ${}^{T}_{y}c_{2,1}$
    of a_2 feeds ${}^{T}_{x}c_{1,2}$ of a_1. Whoever connects agents (one process:
    :func:`easpec.runtime.system.compose`; several: a transport between schedulers) reads these."""

    element: str
    buffer: str
    direction: str  # input | output
    peer: str  # the peer agent's name, a_{j'}
    peer_element: str
    peer_buffer: str


@dataclass(frozen=True)
class AgentDefinition:
    """An agent (a generated module's AGENT), or a system of agents composed into one schedule
    (:func:`easpec.runtime.system.compose`: then ``members`` are its agents and ``links`` include
    those between them; ``transmissions`` are the ends that stay open). ``plan`` is its schedule
    as the compiler fixed it (:mod:`easpec.runtime.plan`; None for an agent built by hand, whose
    plan :func:`~easpec.runtime.plan.plan_of` builds)."""

    name: str
    source: str
    elements: tuple[ElementInstance, ...]
    links: tuple[Link, ...]
    initial_memory: Callable[[], dict[str, dict[str, Any]]]
    transmissions: tuple[Transmission, ...] = ()
    members: tuple["AgentDefinition", ...] = ()
    plan: "AgentPlan | None" = None

    def agent_of(self, element: str) -> "AgentDefinition":
        """The agent an element (slot or symbol) belongs to: a member of a system, else this one."""
        inst = self.element(element)
        for a in self.members:
            if any(e.slot == inst.slot for e in a.elements):
                return a
        return self

    def element(self, slot_or_symbol: str) -> ElementInstance:
        for e in self.elements:
            if slot_or_symbol in (e.slot, e.symbol):
                return e
        raise KeyError(slot_or_symbol)

    @property
    def behaviours(self) -> tuple[str, ...]:
        names: list[str] = []
        for e in self.elements:
            for b in e.behaviours:
                if b not in names:
                    names.append(b)
        return tuple(names)

    @property
    def tasks(self) -> tuple[str, ...]:
        """The tasks of its control subsystems; a task is run like a behaviour."""
        names: list[str] = []
        for e in self.elements:
            for t in e.definition.tasks:
                if t not in names:
                    names.append(t)
        return tuple(names)


def spec_location(exc: BaseException) -> str | None:
    """Where in the spec ``exc`` arose: the innermost line of its traceback that a generated
    module's line table (its global SPEC_LINES: generated line -> "file:line") knows."""
    found = None
    tb = exc.__traceback__
    while tb is not None:
        table = tb.tb_frame.f_globals.get("SPEC_LINES")
        if isinstance(table, Mapping):
            found = table.get(tb.tb_lineno, found)
        tb = tb.tb_next
    return found
