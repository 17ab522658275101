"""The checked model: what the code generator consumes. Plain immutable values, each with a span.

Expressions are lowered to a small typed IR in which every name is resolved to a slot (input
buffer, memory field, local value, constant) and every call to a bound operation.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Union

from easpec.runtime.kinds import ElementKind

from .source import Span
from .spec_types import Ty
from .symbols import Symbol


def _hash_once(cls):
    """Keep the dataclass hash of an IR node once computed: the fusion pass keys dicts by whole
    expressions, and the generated hash walks the subtree at every lookup (quadratic in depth).
    The cached value is not pickled (string hashes differ between processes)."""
    field_hash = cls.__hash__

    def __hash__(self) -> int:
        try:
            return self.__dict__["_hash"]
        except KeyError:
            h = field_hash(self)
            object.__setattr__(self, "_hash", h)
            return h

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_hash"}

    cls.__hash__ = __hash__
    cls.__getstate__ = __getstate__
    return cls


def _at() -> Any:
    """The source location of an IR node: required, keyword-only, and not part of the node's
    identity, so that the same computation written in two functions is one value for the fusion
    pass (which keeps the location of the occurrence it evaluates)."""
    return field(compare=False, kw_only=True)


@_hash_once
@dataclass(frozen=True)
class Ref:
    """``space``: input | memory | local | constant, and in an invariant output | next_memory (the
    output buffers and memory at instant i+1)."""

    space: str
    slot: str
    span: Span = _at()


@_hash_once
@dataclass(frozen=True)
class Lit:
    python: str  # a Python literal, e.g. "0.25", "'irp6'", "None"
    span: Span = _at()


@_hash_once
@dataclass(frozen=True)
class ListLit:
    items: tuple["IR", ...]
    kind: str  # vector | trajectory
    span: Span = _at()


@_hash_once
@dataclass(frozen=True)
class Op:
    """A runtime primitive (compose, inverse, add, ...) or a bound operation, possibly lifted over
    optional arguments: ``lifted`` holds the indices of arguments whose None makes the result None."""

    function: str  # e.g. "op_forward_kinematics" or "rt.compose"
    args: tuple["IR", ...]
    lifted: tuple[int, ...] = ()
    span: Span = _at()


@_hash_once
@dataclass(frozen=True)
class Field:
    obj: "IR"
    name: str
    lifted: bool = False
    span: Span = _at()


@_hash_once
@dataclass(frozen=True)
class Coalesce:
    """``value ?? default``; the runtime counts, by the span's line, how often it fell back. Its
    location is part of its identity: each ``??`` of the spec counts its own fallbacks. ``also``:
    the other ``??`` of the same operands this one stands for in a fused step (fuse.py), each of
    which it counts too."""

    value: "IR"
    default: "IR"
    span: Span = field(kw_only=True)
    also: tuple[Span, ...] = field(default=(), kw_only=True)
    #: False in a value a function reads from the function that writes it, computed by the reader's
    #: own step (fuse.py): the writer counts its fallbacks
    counted: bool = field(default=True, kw_only=True)


@_hash_once
@dataclass(frozen=True)
class PeriodSeconds:
    span: Span = _at()


@_hash_once
@dataclass(frozen=True)
class Conditional:
    """``if condition then then else otherwise``: only the branch the condition selects is
    evaluated (fuse.py keeps each branch's values inside it)."""

    condition: "IR"
    then: "IR"
    otherwise: "IR"
    span: Span = _at()


@_hash_once
@dataclass(frozen=True)
class Bind:
    """Inside a branch of a conditional: ``value``, named ``slot`` where it is evaluated (the None
    test of a ``??`` or of a lifted call), so the test and the use read one evaluation (fuse.py
    makes it; the Python target writes ``(slot := value)``)."""

    slot: str
    value: "IR"
    span: Span = _at()


@_hash_once
@dataclass(frozen=True)
class Written:
    """``^e_y c_{1,1}^{i+1}`` read in a function: ``value``, what ``function`` (a slot of the same
    element) writes there, as an expression of instant i. fuse.py resolves it: in a step that
    computes the writer it is the writer's value (computed once); in the reader's own step it is
    computed there, its ``??`` not counted (the writer counts them)."""

    value: "IR"
    function: str
    span: Span = _at()


IR = Union[Ref, Lit, ListLit, Op, Field, Coalesce, PeriodSeconds, Conditional, Bind, Written]


@dataclass(frozen=True)
class Operation:
    name: str
    slot: str
    module: str
    function: str
    params: tuple[tuple[str, Ty], ...]
    result: Ty
    span: Span


@dataclass(frozen=True)
class ConstantDef:
    symbol: Symbol
    slot: str
    type: Ty
    value: IR
    span: Span


@dataclass(frozen=True)
class BufferDef:
    symbol: Symbol
    slot: str
    direction: str
    peer: str  # peer letter: c, e, r, E, R
    type: Ty
    max_age_us: int | None
    span: Span
    history_us: int | None = None  # `history ...`: how long (by origin) the input keeps its values


@dataclass(frozen=True)
class MemoryFieldDef:
    name: str
    slot: str
    type: Ty
    initial: IR
    span: Span


@dataclass(frozen=True)
class StatementDef:
    kind: str  # local | output | memory
    slot: str
    value: IR
    type: Ty
    symbol: str  # the target as written: \Theta_c, ^c_y e_{1,1}, ^e e_{1,1}.\Theta_p
    span: Span
    #: a value the body of an operation the function calls names (``^E_O P_c`` of seen_in_hand):
    #: a named value of the function too, so it can be recorded, at the body's line
    implied: bool = False


@dataclass(frozen=True)
class FunctionDef:
    symbol: Symbol
    slot: str
    source_kind: str
    destination: str
    statements: tuple[StatementDef, ...]
    writes: tuple[tuple[str, str], ...]  # (output|memory, slot)
    reads: tuple[str, ...]  # input buffer slots
    span: Span


def children(ir: IR) -> tuple[IR, ...]:
    """The operands of an IR node, in evaluation order."""
    if isinstance(ir, Op):
        return ir.args
    if isinstance(ir, ListLit):
        return ir.items
    if isinstance(ir, Field):
        return (ir.obj,)
    if isinstance(ir, Coalesce):
        return (ir.value, ir.default)
    if isinstance(ir, Conditional):
        return (ir.condition, ir.then, ir.otherwise)
    if isinstance(ir, (Bind, Written)):
        return (ir.value,)
    return ()


def with_children(ir: IR, children: list[IR]) -> IR:
    """``ir`` with new children (same location)."""
    if isinstance(ir, Op):
        return Op(ir.function, tuple(children), ir.lifted, span=ir.span)
    if isinstance(ir, ListLit):
        return ListLit(tuple(children), ir.kind, span=ir.span)
    if isinstance(ir, Field):
        return Field(children[0], ir.name, ir.lifted, span=ir.span)
    if isinstance(ir, Coalesce):
        return Coalesce(children[0], children[1], span=ir.span, also=ir.also, counted=ir.counted)
    if isinstance(ir, Conditional):
        return Conditional(children[0], children[1], children[2], span=ir.span)
    if isinstance(ir, Bind):
        return Bind(ir.slot, children[0], span=ir.span)
    if isinstance(ir, Written):
        return Written(children[0], ir.function, span=ir.span)
    return ir


def substitute_locals(ir: IR, env: dict[str, IR]) -> IR:
    """``ir`` with each value a function names (``Ref("local", slot)``) replaced by ``env[slot]``."""
    if isinstance(ir, Ref):
        return env.get(ir.slot, ir) if ir.space == "local" else ir
    return with_children(ir, [substitute_locals(c, env) for c in children(ir)])


def named_values(statements: tuple["StatementDef", ...] | list["StatementDef"]) -> dict[str, IR]:
    """The values a function names, each as its expression of the snapshot at instant i alone (the
    values it reads replaced by theirs): with :func:`substitute_locals`, what a write is a function of."""
    env: dict[str, IR] = {}
    for st in statements:
        if st.kind == "local":
            env[st.slot] = substitute_locals(st.value, env)
    return env


def input_reads(ir: IR) -> set[str]:
    """The input buffer slots an expression reads."""
    if isinstance(ir, Ref):
        return {ir.slot} if ir.space == "input" else set()
    return set().union(*(input_reads(c) for c in children(ir)))


#: the step-context operations that read an input buffer's times (``new``, ``age``, ``origin``, ``at``)
TIME_OPERATIONS = frozenset({"ctx.new", "ctx.age", "ctx.origin", "ctx.at"})


def time_reads(statements: tuple[StatementDef, ...]) -> tuple[str, ...]:
    """The input buffer slots whose times (not only values) a function reads: what a step
    computed in another process must be told besides the values (docs/processes.md)."""
    found: set[str] = set()

    def walk(ir: IR) -> None:
        if isinstance(ir, Op) and ir.function in TIME_OPERATIONS and ir.args and isinstance(ir.args[0], Ref):
            found.add(ir.args[0].slot)
        for c in children(ir):
            walk(c)

    for st in statements:
        walk(st.value)
    return tuple(sorted(found))


def output_dependencies(statements: tuple[StatementDef, ...]) -> dict[str, tuple[str, ...]]:
    """For each output a function writes, the input buffer slots its value depends on, through the
    values it names: what the value's origin is the oldest of."""
    local: dict[str, set[str]] = {}
    outputs: dict[str, tuple[str, ...]] = {}

    def deps(ir: IR) -> set[str]:
        if isinstance(ir, Ref):
            return {ir.slot} if ir.space == "input" else set(local.get(ir.slot, ())) if ir.space == "local" else set()
        return set().union(*(deps(c) for c in children(ir)))

    for st in statements:
        found = deps(st.value)
        if st.kind == "local":
            local[st.slot] = found
        elif st.kind == "output":
            outputs[st.slot] = tuple(sorted(found))
    return outputs


@dataclass(frozen=True)
class ConditionDef:
    """A condition of a behaviour (``terminal``, ``error`` or a named one): a bool over the
    instant-i values its functions read."""

    name: str
    value: IR
    reads: tuple[str, ...]  # input buffer slots
    span: Span


@dataclass(frozen=True)
class InvariantDef:
    """A property of one step: ``holds`` is a bool over the instant-i inputs and memory and the
    instant-(i+1) outputs and memory, required whenever ``assume`` (instant i only; None: always)
    holds. ``behaviour`` "": under every behaviour; ``text`` and ``assumes`` are ``holds`` and
    ``assume`` as written (printed), ``reads`` the input slots."""

    name: str
    behaviour: str
    assume: IR | None
    holds: IR
    text: str
    assumes: str
    reads: tuple[str, ...]
    span: Span


@dataclass(frozen=True)
class BehaviourDef:
    name: str
    functions: tuple[str, ...]  # function slots of the control subsystem
    span: Span
    conditions: tuple[ConditionDef, ...] = ()


@dataclass(frozen=True)
class TransitionDef:
    """``source -> target`` when ``guard`` holds at instant i: the step at i+1 runs ``target``.
    ``condition`` is the guard as written (``on error: ...``, ``when ...``)."""

    source: str
    target: str
    guard: IR
    condition: str
    reads: tuple[str, ...]
    span: Span


@dataclass(frozen=True)
class TaskDef:
    """The behaviours of a control subsystem as a finite state machine: ``states`` are the
    behaviours it may run (the initial one first), ``transitions`` in written order."""

    name: str
    initial: str
    states: tuple[str, ...]
    transitions: tuple[TransitionDef, ...]
    finals: tuple[str, ...]
    span: Span


@dataclass(frozen=True)
class ElementDef:
    symbol: Symbol
    slot: str
    kind: ElementKind
    definition: str  # class slot of the element definition (shared by elements declared `like` another)
    period_us: int
    phase_us: int
    device: str | None
    inputs: tuple[BufferDef, ...]
    outputs: tuple[BufferDef, ...]
    memory: tuple[MemoryFieldDef, ...]
    functions: tuple[FunctionDef, ...]
    behaviours: tuple[BehaviourDef, ...]
    span: Span
    tasks: tuple[TaskDef, ...] = ()
    invariants: tuple[InvariantDef, ...] = ()  # the element's, then each behaviour's


@dataclass(frozen=True)
class LinkDef:
    producer: str  # element slot
    producer_buffer: str
    consumer: str
    consumer_buffer: str
    span: Span


@dataclass(frozen=True)
class TransmissionDef:
    """A transmission buffer of c_j (``buffer``) and, by the notation, its other end: the buffer
    ``peer_buffer`` (symbol and slot) of ``peer_element`` in agent ``peer`` (``^T_x c_{1,2}`` <-
    ``^T_y c_{2,1}`` of c_2 in a_2). Whether that end exists is checked over the whole unit."""

    element: str  # slot
    buffer: BufferDef
    peer: Symbol  # a_{j'}
    peer_element: Symbol  # c_{j'}
    peer_buffer: Symbol
    peer_buffer_slot: str

    @property
    def peer_element_slot(self) -> str:
        return self.peer_element.python_name()


@dataclass(frozen=True)
class AgentDef:
    symbol: Symbol
    slot: str
    elements: tuple[ElementDef, ...]
    links: tuple[LinkDef, ...]
    span: Span
    transmissions: tuple[TransmissionDef, ...] = ()


@dataclass(frozen=True)
class CheckedSpec:
    source: str
    modules: tuple[tuple[str, str], ...]  # (library name, module path)
    operations: tuple[Operation, ...]
    constants: tuple[ConstantDef, ...]
    agents: tuple[AgentDef, ...]
