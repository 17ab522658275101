"""The abstract syntax tree: read-only nodes that carry their source span.

Spans do not take part in equality, so two trees parsed from differently laid-out texts of the
same specification compare equal (the printer round-trip property relies on this).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Union

from .source import NO_SPAN, Span
from .symbols import Symbol


def _span() -> Span:
    return field(default=NO_SPAN, compare=False, repr=False)


@dataclass(frozen=True, eq=False)
class Sym:
    """A symbol as written. ``symbol`` is None when the token's indices are malformed.
    Two symbols are equal when their canonical forms are (``\\Theta`` = ``Θ``, ``^0`` = ``^{0}``)."""

    text: str
    symbol: Symbol | None
    span: Span = _span()

    def key(self) -> str:
        return self.symbol.text() if self.symbol is not None else self.text

    @property
    def checked(self) -> Symbol:
        """The symbol of a name the checker has validated: a malformed one is reported and
        skipped where it is declared or used, so it never reaches the code that reads this."""
        if self.symbol is None:
            raise AssertionError(f"malformed symbol {self.text!r} past its check")
        return self.symbol

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sym) and self.key() == other.key()

    def __hash__(self) -> int:
        return hash(self.key())


# ---- types -------------------------------------------------------------------------------
@dataclass(frozen=True)
class FrameRef:
    text: str
    span: Span = _span()


@dataclass(frozen=True)
class NamedType:
    name: Sym
    span: Span = _span()


@dataclass(frozen=True)
class SizedType:
    """``vector[3]``, ``matrix[?, 4]``; a dimension written as a name (not a number or ``?``) is
    kept as its text, for the checker to refuse."""

    name: Sym
    dims: tuple[int | str | None, ...]
    span: Span = _span()


@dataclass(frozen=True)
class CoordinateType:
    """``real[C]``: a real that is a coordinate of a value expressed in frame C (``p.x`` of a
    ``P[C <- O]``), so that it cannot scale or build a value of another frame."""

    frame: FrameRef
    span: Span = _span()


@dataclass(frozen=True)
class TransformType:
    reference: FrameRef
    frame: FrameRef
    span: Span = _span()


@dataclass(frozen=True)
class PositionType:
    reference: FrameRef
    frame: FrameRef
    span: Span = _span()


@dataclass(frozen=True)
class FreeVectorType:
    """``V[A]``: a displacement or velocity expressed in frame A (no point of application)."""

    frame: FrameRef
    span: Span = _span()


@dataclass(frozen=True)
class OptionalType:
    inner: "TypeExpr"
    span: Span = _span()


@dataclass(frozen=True)
class TrajectoryType:
    inner: "TypeExpr"
    span: Span = _span()


@dataclass(frozen=True)
class FieldType:
    name: Sym
    type: "TypeExpr"
    span: Span = _span()


@dataclass(frozen=True)
class RecordType:
    fields: tuple[FieldType, ...]
    span: Span = _span()


@dataclass(frozen=True)
class OpaqueType:
    path: str
    span: Span = _span()


TypeExpr = Union[NamedType, SizedType, CoordinateType, TransformType, PositionType, FreeVectorType, OptionalType,
                 TrajectoryType, RecordType, OpaqueType]


# ---- expressions --------------------------------------------------------------------------
@dataclass(frozen=True)
class Name:
    """A reference to a value; ``instant`` is the right superscript of a buffer or memory (``i``, ``i+1``)."""

    sym: Sym
    instant: str | None = None
    span: Span = _span()


@dataclass(frozen=True)
class Call:
    function: Sym
    args: tuple["Expr", ...]
    span: Span = _span()


@dataclass(frozen=True)
class FrameLiteral:
    """``P[A <- B](x, y, z)`` or ``V[A](x, y, z)``: coordinates written in the spec, in named frames
    (``kind`` is the symbol before the bracket; ``frame`` is None for ``V``)."""

    kind: Sym
    reference: FrameRef
    frame: FrameRef | None
    args: tuple["Expr", ...]
    span: Span = _span()


@dataclass(frozen=True)
class Number:
    text: str
    span: Span = _span()

    @property
    def is_integer(self) -> bool:
        return all(c.isdigit() for c in self.text)


@dataclass(frozen=True)
class String:
    value: str
    span: Span = _span()


@dataclass(frozen=True)
class ListExpr:
    items: tuple["Expr", ...]
    span: Span = _span()


@dataclass(frozen=True)
class Constant:
    """``none``, ``true``, ``false``, ``period`` (the element's own period in seconds) or ``now``
    (the time of instant i, in seconds)."""

    name: str
    span: Span = _span()


@dataclass(frozen=True)
class Binary:
    op: str  # one of * / + - ?? and or < <= > >= == !=
    left: "Expr"
    right: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class Neg:
    operand: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class Inverse:
    operand: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class Member:
    obj: "Expr"
    field: Sym
    span: Span = _span()


@dataclass(frozen=True)
class Not:
    operand: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class IsNone:
    """``x is none`` (``negated``: ``x is not none``)."""

    operand: "Expr"
    negated: bool = False
    span: Span = _span()


@dataclass(frozen=True)
class Conditional:
    """``if condition then then else otherwise``."""

    condition: "Expr"
    then: "Expr"
    otherwise: "Expr"
    span: Span = _span()


Expr = Union[Name, Call, FrameLiteral, Number, String, ListExpr, Constant, Binary, Neg, Inverse, Member, Not,
             IsNone, Conditional]


# ---- statements and declarations ------------------------------------------------------------
@dataclass(frozen=True)
class Target:
    """Left-hand side: a value name, a buffer at ``i+1``, or ``memory^{i+1}.field``."""

    sym: Sym
    instant: str | None
    field: Sym | None = None
    span: Span = _span()


@dataclass(frozen=True)
class Statement:
    target: Target
    annotation: TypeExpr | None
    value: Expr
    span: Span = _span()


@dataclass(frozen=True)
class LibraryDecl:
    name: Sym
    module: tuple[Sym, ...]
    span: Span = _span()

    @property
    def module_path(self) -> str:
        return ".".join(s.text for s in self.module)


@dataclass(frozen=True)
class TypeDecl:
    name: Sym
    type: TypeExpr
    span: Span = _span()


@dataclass(frozen=True)
class ConstantDecl:
    name: Sym
    type: TypeExpr
    value: Expr
    span: Span = _span()


@dataclass(frozen=True)
class Param:
    name: Sym
    type: TypeExpr
    span: Span = _span()


@dataclass(frozen=True)
class OperationDecl:
    """``operation f(x: T) -> R = library.function``, bound to a Python callable; or written in
    the spec, ``operation f(x: T) -> R { named values  return expr }`` (``library`` and
    ``function`` None), checked once and expanded where it is called."""

    name: Sym
    params: tuple[Param, ...]
    result: TypeExpr
    library: Sym | None
    function: Sym | None
    span: Span = _span()
    unchecked: str | None = None  # the reason the frame checker is told not to vouch for it
    body: tuple[Statement, ...] = ()  # written in the spec: its named values
    value: Expr | None = None  # written in the spec: what it returns

    @property
    def defined(self) -> bool:
        """Whether it is written in the spec (not bound to a library)."""
        return self.value is not None


@dataclass(frozen=True)
class PeriodDecl:
    value: str
    unit: str
    phase_value: str | None = None
    phase_unit: str | None = None
    span: Span = _span()


@dataclass(frozen=True)
class DeviceDecl:
    name: str
    span: Span = _span()


@dataclass(frozen=True)
class BufferDecl:
    direction: str  # "input" | "output"
    name: Sym
    type: TypeExpr
    max_age: tuple[str, str] | None = None  # `within 100 ms`: older data counts as missing
    span: Span = _span()
    history: tuple[str, str] | None = None  # `history 100 ms`: the values kept for at(x, t)


@dataclass(frozen=True)
class MemoryField:
    name: Sym
    type: TypeExpr
    value: Expr
    span: Span = _span()


@dataclass(frozen=True)
class MemoryDecl:
    name: Sym
    fields: tuple[MemoryField, ...]
    span: Span = _span()


@dataclass(frozen=True)
class InitDecl:
    field: Sym
    value: Expr
    span: Span = _span()


@dataclass(frozen=True)
class BehaviourCondition:
    """``terminal: expr``, ``error: expr`` or a named condition ``name: expr`` of a behaviour."""

    name: Sym
    value: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class InvariantClause:
    """``assume: expr`` or ``holds: expr`` of an invariant block; ``label`` None: the one-line
    form ``invariant name: expr``, whose expression is what holds."""

    label: Sym | None
    value: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class InvariantDecl:
    """``invariant name { assume: expr  holds: expr }``: a property of one step of the element."""

    name: Sym
    clauses: tuple[InvariantClause, ...]
    span: Span = _span()


@dataclass(frozen=True)
class BehaviourDecl:
    name: Sym
    functions: tuple[Sym, ...]
    conditions: tuple[BehaviourCondition, ...] = ()
    span: Span = _span()
    invariants: tuple[InvariantDecl, ...] = ()


@dataclass(frozen=True)
class Transition:
    """``source -> target on condition`` (a condition of the source behaviour: terminal, error or
    a named one) or ``source -> target when expr``."""

    source: Sym
    target: Sym
    on: Sym | None
    when: "Expr | None"
    span: Span = _span()


@dataclass(frozen=True)
class TaskDecl:
    name: Sym
    initial: Sym
    transitions: tuple[Transition, ...]
    finals: tuple[Sym, ...]
    span: Span = _span()


@dataclass(frozen=True)
class FunctionDecl:
    name: Sym
    body: tuple[Statement, ...]
    span: Span = _span()


Member_ = Union[PeriodDecl, DeviceDecl, BufferDecl, MemoryDecl, InitDecl, BehaviourDecl, FunctionDecl,
                TaskDecl, InvariantDecl, OperationDecl]


@dataclass(frozen=True)
class Renaming:
    old: Sym
    new: Sym
    span: Span = _span()


@dataclass(frozen=True)
class LikeClause:
    base: Sym
    renamings: tuple[Renaming, ...]
    span: Span = _span()
    #: ``like paper.c_1``: the name of a used file, then (if it has several agents) the agent
    qualifier: tuple[Sym, ...] = ()


@dataclass(frozen=True)
class ElementDecl:
    kind: str  # the value of an easpec.runtime.kinds.ElementKind
    name: Sym
    like: LikeClause | None
    members: tuple[Member_, ...]
    span: Span = _span()


@dataclass(frozen=True)
class AgentDecl:
    name: Sym
    elements: tuple[ElementDecl, ...]
    span: Span = _span()


@dataclass(frozen=True)
class UseDecl:
    """``use "../spec/a1.spec" as paper { ... }``: another spec file's declarations in scope, its
    elements bases of ``like paper.c_1``; ``overrides`` replace its declarations of those names."""

    path: str
    name: Sym
    overrides: tuple[Union[LibraryDecl, TypeDecl, ConstantDecl, OperationDecl], ...] = ()
    span: Span = _span()


Item = Union[LibraryDecl, TypeDecl, ConstantDecl, OperationDecl, AgentDecl, UseDecl]


@dataclass(frozen=True)
class Spec:
    file: str
    items: tuple[Item, ...]
    span: Span = _span()


def dump(node, indent: int = 0) -> str:
    """A readable, span-free dump of a tree, for golden tests of the parse -> AST stage."""
    pad = "  " * indent
    if isinstance(node, Sym):
        return f"{pad}Sym {node.key()!r}"
    if isinstance(node, tuple):
        if not node:
            return f"{pad}()"
        return "\n".join(dump(x, indent) for x in node)
    if hasattr(node, "__dataclass_fields__"):
        lines = [f"{pad}{type(node).__name__}"]
        for name in node.__dataclass_fields__:
            if name == "span":
                continue
            value = getattr(node, name)
            if isinstance(value, (str, int, float, bool)) or value is None:
                lines.append(f"{pad}  {name}: {value!r}")
            else:
                lines.append(f"{pad}  {name}:")
                lines.append(dump(value, indent + 2))
        return "\n".join(lines)
    return f"{pad}{node!r}"
