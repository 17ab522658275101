"""What the documents are made of: the agents of a checked spec, in the paper's terms.

docgen's own immutable values, built once by :mod:`easpec.docgen.reading` (the one module that
knows the compiler). The LaTeX writer and both diagram builders read only these, so a refactoring
of the compiler touches one adapter, not every writer.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Union


@dataclass(frozen=True)
class Sym:
    """An indexed symbol: ``^{ls}_{lb} main_{rb}^{rs}``; ``spec`` is its canonical spec text."""

    main: str
    ls: tuple[str, ...] = ()
    lb: tuple[str, ...] = ()
    rb: tuple[str, ...] = ()
    rs: tuple[str, ...] = ()
    spec: str = ""


# ---- expressions ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Ref:
    """A name. ``role``: input | memory | local | constant; ``instant`` as written (``i``)."""

    sym: Sym
    role: str
    instant: str | None = None


@dataclass(frozen=True)
class Field:
    """``obj.field``: a memory field when ``obj`` is the memory, else a record field."""

    obj: "Expr"
    field: Sym


@dataclass(frozen=True)
class Call:
    operation: str  # the operation's name as written, e.g. forward_kinematics
    args: tuple["Expr", ...]
    #: an operation written in the spec: its body's value with the arguments for its parameters,
    #: what the call reads and is drawn as (the call itself is written as it is in formulas)
    expanded: "Expr | None" = None


@dataclass(frozen=True)
class Named:
    """A value the body of an operation written in the spec names (in a call's expansion)."""

    sym: Sym
    value: "Expr"


@dataclass(frozen=True)
class Literal:
    """A position or free vector written in named frames: ``P[0 <- O](x, y, z)``, ``V[0](...)``."""

    type: str  # the type as text, e.g. V[0]
    args: tuple["Expr", ...]


@dataclass(frozen=True)
class Binary:
    op: str  # * / + - ??
    left: "Expr"
    right: "Expr"


@dataclass(frozen=True)
class Inverse:
    operand: "Expr"


@dataclass(frozen=True)
class Neg:
    operand: "Expr"


@dataclass(frozen=True)
class Number:
    text: str


@dataclass(frozen=True)
class String:
    value: str


@dataclass(frozen=True)
class ListOf:
    items: tuple["Expr", ...]


@dataclass(frozen=True)
class Keyword:
    """``none``, ``true``, ``false`` or ``period`` (the element's own period)."""

    name: str


@dataclass(frozen=True)
class Conditional:
    """``if condition then then else otherwise``."""

    condition: "Expr"
    then: "Expr"
    otherwise: "Expr"


Expr = Union[Ref, Field, Call, Literal, Binary, Inverse, Neg, Number, String, ListOf, Keyword, Conditional, Named]


# ---- declarations -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Statement:
    """``kind``: local | output | memory. ``target`` is the local, the output buffer or the memory;
    ``field`` the memory field written. ``type`` is the checked type, frames included."""

    kind: str
    target: Sym
    field: Sym | None
    value: Expr
    type: str
    line: int


@dataclass(frozen=True)
class Function:
    sym: Sym
    source_kind: str  # a of ^{a,b}f
    destination: str  # b of ^{a,b}f
    statements: tuple[Statement, ...]
    location: str  # file:line


@dataclass(frozen=True)
class Buffer:
    sym: Sym
    direction: str  # input | output
    peer: str  # left superscript: c, e, r, E, R, T
    type: str
    max_age_us: int | None
    history_us: int | None = None  # `history ...`: how far back at(x, t) reaches


@dataclass(frozen=True)
class MemoryField:
    name: Sym
    type: str
    initial: Expr


@dataclass(frozen=True)
class Like:
    """``r_{1,2} like r_{1,1} (R_{1,1} -> R_{1,2})``; ``functions`` are the re-indexed symbols."""

    base: Sym
    renamings: tuple[tuple[Sym, Sym], ...]
    functions: tuple[Sym, ...]


@dataclass(frozen=True)
class Behaviour:
    name: str
    functions: tuple[Sym, ...]
    conditions: tuple[tuple[str, Expr], ...] = ()  # (terminal | error | a name, the condition)


@dataclass(frozen=True)
class Invariant:
    """A property of one step of an element (of one behaviour's steps when ``behaviour``)."""

    name: str
    behaviour: str
    assume: Expr | None
    holds: Expr


@dataclass(frozen=True)
class Transition:
    source: str
    target: str
    on: str | None  # a condition of the source behaviour, or
    when: Expr | None  # a guard written on the transition


@dataclass(frozen=True)
class Task:
    """The behaviours of a control subsystem as a state machine."""

    name: str
    initial: str
    transitions: tuple[Transition, ...]
    finals: tuple[str, ...]


@dataclass(frozen=True)
class Element:
    sym: Sym
    kind: str  # real_effector | real_receptor | virtual_effector | virtual_receptor | control_subsystem
    period_us: int
    phase_us: int
    device: str | None
    inputs: tuple[Buffer, ...]
    outputs: tuple[Buffer, ...]
    memory: Sym | None
    fields: tuple[MemoryField, ...]
    functions: tuple[Function, ...]  # empty for an element declared `like` another
    behaviours: tuple[Behaviour, ...]
    like: Like | None
    tasks: tuple[Task, ...] = ()
    invariants: tuple[Invariant, ...] = ()  # its own, then its behaviours'; none for a `like` copy
    operations: tuple[Operation, ...] = ()  # those written in it (its own, or the ones it writes otherwise)

    @property
    def buffers(self) -> tuple[Buffer, ...]:
        return self.inputs + self.outputs


@dataclass(frozen=True)
class Link:
    """Data flows from ``producer``'s output buffer to ``consumer``'s input buffer."""

    producer: Sym
    output: Sym
    consumer: Sym
    input: Sym


@dataclass(frozen=True)
class Transmission:
    """A transmission buffer of ``element`` and its other end, as the notation names it: ``buffer``
    (``^T_x c_{1,2}``) is fed by (``direction`` input) or feeds ``peer_buffer`` (``^T_y c_{2,1}``) of
    ``peer_element`` in agent ``peer``. ``connected``: that agent and buffer are among the specs read
    (checked together, as ``spec-run`` composes them); otherwise the link leads outside them."""

    element: Sym
    buffer: Sym
    direction: str  # input | output
    peer: Sym
    peer_element: Sym
    peer_buffer: Sym
    connected: bool


@dataclass(frozen=True)
class Agent:
    sym: Sym
    elements: tuple[Element, ...]
    links: tuple[Link, ...]
    transmissions: tuple[Transmission, ...] = ()

    def element(self, spec: str) -> Element:
        return next(e for e in self.elements if e.sym.spec == spec)


@dataclass(frozen=True)
class Operation:
    name: str
    params: tuple[tuple[Sym, str], ...]
    result: str
    #: written in the spec: the values its body names, in order, and what it returns
    values: tuple[tuple[Sym, "Expr"], ...] = ()
    value: "Expr | None" = None


@dataclass(frozen=True)
class TypeDecl:
    name: Sym
    type: str


@dataclass(frozen=True)
class Constant:
    sym: Sym
    type: str
    value: Expr


@dataclass(frozen=True)
class Spec:
    file: str
    types: tuple[TypeDecl, ...]
    operations: tuple[Operation, ...]
    constants: tuple[Constant, ...]
    agents: tuple[Agent, ...]


def children(e: Expr) -> tuple[Expr, ...]:
    if isinstance(e, Field):
        return (e.obj,)
    if isinstance(e, Call) and e.expanded is not None:
        return (e.expanded,)
    if isinstance(e, Named):
        return (e.value,)
    if isinstance(e, (Call, Literal)):
        return e.args
    if isinstance(e, Binary):
        return (e.left, e.right)
    if isinstance(e, (Inverse, Neg)):
        return (e.operand,)
    if isinstance(e, ListOf):
        return e.items
    if isinstance(e, Conditional):
        return (e.condition, e.then, e.otherwise)
    return ()


def walk(e: Expr):
    """Every node of an expression, parents before children, in source order."""
    yield e
    for c in children(e):
        yield from walk(c)
