"""The one module of docgen that knows the compiler: checked spec + AST -> :mod:`document` values.

Entry points used: ``driver.compile_paths`` (read, parse, check; diagnostics), ``parser.parse_source``
(the AST of a file that checked, for the expressions as written), the AST node classes, the checked
model's agents (kinds, periods, resolved types with frames, links, `like` expansion) and
``printer.print_type``. Nothing here reads generated code.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from easpec.compiler import syntax
from easpec.compiler.diagnostics import DiagnosticSink, render_text, summary_line
from easpec.compiler.driver import compile_paths
from easpec.compiler.parser import parse_source
from easpec.compiler.printer import print_type
from easpec.compiler.source import printable  # noqa: F401 (the comments of the documents: latex.py)

from . import document as doc


@dataclass(frozen=True)
class Reading:
    specs: tuple[doc.Spec, ...]
    ok: bool
    diagnostics: str  # file:line:col, source line, marker and hint, as spec-compile prints them
    summary: str


def read(paths: list[Path]) -> Reading:
    result = compile_paths(paths, generate=False)
    text = render_text(result.diagnostics, result.sources)
    summary = summary_line(result.diagnostics, len(paths))
    if not result.ok:
        return Reading((), False, text, summary)
    specs = []
    unit = tuple(a for checked in result.checked for a in checked.agents)  # checked together: one system
    for checked in result.checked:
        tree = parse_source(result.sources[checked.source], DiagnosticSink())
        if tree is not None:  # it parsed once already, so it does again
            specs.append(_spec(checked, tree, unit))
    return Reading(tuple(specs), True, text, summary)


def sym(s) -> doc.Sym:
    """From a syntax.Sym (or a checked model's Symbol)."""
    symbol = getattr(s, "symbol", s)
    return doc.Sym(symbol.main, tuple(symbol.left_sup), tuple(symbol.left_sub), tuple(symbol.right_sub),
                   tuple(symbol.right_sup), symbol.text())


def _spec(checked, tree: syntax.Spec, unit: tuple = ()) -> doc.Spec:
    types = tuple(doc.TypeDecl(sym(i.name), print_type(i.type)) for i in tree.items
                  if isinstance(i, syntax.TypeDecl))
    constants_ast = {i.name.key(): i for i in tree.items if isinstance(i, syntax.ConstantDecl)}
    constant_keys = set(constants_ast)
    defined = {i.name.key(): i for i in tree.items if isinstance(i, syntax.OperationDecl) and i.defined}
    constants = tuple(doc.Constant(sym(c.symbol), str(c.type),
                                   _expr(constants_ast[c.symbol.text()].value, _Names(constants=constant_keys)))
                      for c in checked.constants if c.symbol.text() in constants_ast)
    operations = tuple(doc.Operation(o.name, tuple((doc.Sym(p, spec=p), str(t)) for p, t in o.params),
                                     str(o.result)) for o in checked.operations)
    operations += tuple(_written(op, _Names(constants=constant_keys)) for op in defined.values())
    agents_ast = {i.name.key(): i for i in tree.items if isinstance(i, syntax.AgentDecl)}
    agents = tuple(_agent(a, agents_ast[a.symbol.text()], constant_keys, unit, defined) for a in checked.agents)
    return doc.Spec(checked.source, types, operations, constants, agents)


def _agent(agent, decl: syntax.AgentDecl, constants: set[str], unit: tuple = (),
           defined: dict[str, syntax.OperationDecl] | None = None) -> doc.Agent:
    decls = {e.name.key(): e for e in decl.elements}
    by_slot = {e.slot: e for e in agent.elements}
    elements = tuple(_element(e, decls, constants, defined or {}) for e in agent.elements)

    def buffer_sym(element, slot: str):
        return next(sym(b.symbol) for b in element.inputs + element.outputs if b.slot == slot)

    links = tuple(doc.Link(sym(by_slot[ln.producer].symbol), buffer_sym(by_slot[ln.producer], ln.producer_buffer),
                           sym(by_slot[ln.consumer].symbol), buffer_sym(by_slot[ln.consumer], ln.consumer_buffer))
                  for ln in agent.links)
    return doc.Agent(sym(agent.symbol), elements, links, _transmissions(agent, unit))


def _transmissions(agent, unit: tuple) -> tuple[doc.Transmission, ...]:
    """Each transmission buffer of ``agent`` with its other end, found as the checker's pass over the
    unit finds it (compiler/check_agents.py) and as ``spec-run`` composes the agents: the peer agent by
    its number, its element and buffer by the symbols the notation gives them (``^T_x c_{1,2}`` of
    a_1 is fed by ``^T_y c_{2,1}`` of c_2 in a_2), the directions opposite."""
    by_number: dict[str, Any] = {}
    for a in unit:
        by_number.setdefault(a.symbol.right_sub[0], a)
    by_slot = {e.slot: e for e in agent.elements}
    out = []
    for t in agent.transmissions:
        peer = by_number.get(t.peer.right_sub[0]) if t.peer.right_sub else None
        other = _peer_buffer(peer, t) if peer is not None and peer is not agent else None
        if peer is not None and other is not None and other.direction != t.buffer.direction:
            ends = (sym(peer.symbol), sym(t.peer_element), sym(other.symbol), True)
        else:
            ends = (sym(t.peer), sym(t.peer_element), sym(t.peer_buffer), False)
        out.append(doc.Transmission(sym(by_slot[t.element].symbol), sym(t.buffer.symbol), t.buffer.direction, *ends))
    return tuple(out)


def _peer_buffer(peer, t):
    """The buffer at the other end of a transmission, in the peer agent (compiler/check_agents.py)."""
    for el in peer.elements:
        if el.slot == t.peer_element_slot:
            return next((b for b in el.inputs + el.outputs if b.symbol == t.peer_buffer), None)
    return None


@dataclass
class _Names:
    """How a name in an expression is resolved: the element's inputs and memory, locals, constants."""

    inputs: frozenset[str] = frozenset()
    memory: str | None = None
    constants: set[str] | frozenset[str] = frozenset()
    locals: set[str] | None = None
    outputs: frozenset[str] = frozenset()  # read at i+1: by invariants, by a function from its writer
    #: the operations written in the spec (the file's and the element's): drawn expanded, as the
    #: generated code computes them, so that a function's figure shows all it reads (the paper's)
    operations: dict[str, syntax.OperationDecl] = field(default_factory=dict)
    bound: dict[str, doc.Expr] = field(default_factory=dict)  # in an expanded body: its names' values

    def within(self, **changes) -> "_Names":
        return replace(self, **changes)


def _element(el, decls: dict[str, syntax.ElementDecl], constants: set[str],
             defined: dict[str, syntax.OperationDecl]) -> doc.Element:
    decl = decls[el.symbol.text()]
    base = decls.get(decl.like.base.key()) if decl.like is not None else decl
    members = base.members if base is not None else ()
    memory_decl = next((m for m in members if isinstance(m, syntax.MemoryDecl)), None)
    inputs = tuple(_buffer(b) for b in el.inputs)
    own = {m.name.key(): m for m in members if isinstance(m, syntax.OperationDecl) and m.defined}
    names = _Names(frozenset(b.sym.spec for b in inputs),
                   memory_decl.name.key() if memory_decl is not None else None, constants,
                   outputs=frozenset(sym(b.symbol).spec for b in el.outputs),  # read at i+1 (written values)
                   operations={**defined, **own})
    functions: tuple[doc.Function, ...] = ()
    like = None
    if decl.like is None:
        asts = {m.name.key(): m for m in decl.members if isinstance(m, syntax.FunctionDecl)}
        functions = tuple(_function(f, asts[f.symbol.text()], names) for f in el.functions)
    else:
        like = doc.Like(sym(decl.like.base), tuple((sym(r.old), sym(r.new)) for r in decl.like.renamings),
                        tuple(sym(f.symbol) for f in el.functions))
    written = {m.name.key(): m for m in decl.members if isinstance(m, syntax.BehaviourDecl)}
    kind = str(getattr(el.kind, "value", el.kind))  # the kind's name, also where it is an enum
    mine = own if decl.like is None else {m.name.key(): m for m in decl.members if isinstance(m, syntax.OperationDecl)}
    return doc.Element(sym(el.symbol), kind, el.period_us, el.phase_us, el.device, inputs,
                       tuple(_buffer(b) for b in el.outputs), _memory(el, memory_decl, base is decl),
                       _fields(el, decl, memory_decl, names), functions, _behaviours(el, written, names), like,
                       _tasks(decl, names), _invariants(el, decl, written, names),
                       tuple(_written(op, names) for op in mine.values()))


def _memory(el, memory_decl: syntax.MemoryDecl | None, own: bool) -> doc.Sym | None:
    """The element's memory; one declared `like` another has its own: ^r r_{1,2}."""
    if not el.memory:
        return None
    if memory_decl is not None and own:
        return sym(memory_decl.name)
    return doc.Sym(el.symbol.main, (el.symbol.main,), (), tuple(el.symbol.right_sub),
                   spec=f"^{el.symbol.main} {el.symbol.text()}")


def _fields(el, decl: syntax.ElementDecl, memory_decl: syntax.MemoryDecl | None,
            names: _Names) -> tuple[doc.MemoryField, ...]:
    """Memory fields with their initial values (an `init` of the element over the declaration's)."""
    initial = {f.name.key(): f.value for f in (memory_decl.fields if memory_decl is not None else ())}
    initial.update({m.field.key(): m.value for m in decl.members if isinstance(m, syntax.InitDecl)})
    return tuple(doc.MemoryField(_field_sym(memory_decl, f.name), str(f.type), _expr(initial[f.name], names))
                 for f in el.memory if f.name in initial)


def _behaviours(el, written: dict, names: _Names) -> tuple[doc.Behaviour, ...]:
    fn_syms = {f.slot: sym(f.symbol) for f in el.functions}
    return tuple(doc.Behaviour(b.name, tuple(fn_syms[s] for s in b.functions), tuple(
        (c.name.key(), _expr(c.value, names)) for c in (written[b.name].conditions if b.name in written else ())))
        for b in el.behaviours)


def _tasks(decl: syntax.ElementDecl, names: _Names) -> tuple[doc.Task, ...]:
    return tuple(doc.Task(t.name.key(), t.initial.key(), tuple(
        doc.Transition(tr.source.key(), tr.target.key(), tr.on.key() if tr.on is not None else None,
                       _expr(tr.when, names) if tr.when is not None else None) for tr in t.transitions),
        tuple(f.key() for f in t.finals)) for t in decl.members if isinstance(t, syntax.TaskDecl))


def _invariants(el, decl: syntax.ElementDecl, written: dict, names: _Names) -> tuple[doc.Invariant, ...]:
    """The element's own, then its behaviours'; none for a `like` copy."""
    if decl.like is not None:
        return ()
    with_outputs = names.within(outputs=frozenset(sym(b.symbol).spec for b in el.outputs))
    declared = [("", m) for m in decl.members if isinstance(m, syntax.InvariantDecl)]
    declared += [(b.name.key(), i) for b in written.values() for i in b.invariants]
    return tuple(_invariant(behaviour, i, with_outputs) for behaviour, i in declared)


def _invariant(behaviour: str, decl: syntax.InvariantDecl, names: _Names) -> doc.Invariant:
    clauses = {("holds" if c.label is None else c.label.key()): c.value for c in decl.clauses}
    assume = clauses.get("assume")
    return doc.Invariant(decl.name.key(), behaviour, _expr(assume, names) if assume is not None else None,
                         _expr(clauses["holds"], names))


def _field_sym(memory_decl: syntax.MemoryDecl | None, name: str) -> doc.Sym:
    for f in memory_decl.fields if memory_decl is not None else ():
        if f.name.key() == name:
            return sym(f.name)
    return doc.Sym(name, spec=name)


def _buffer(b) -> doc.Buffer:
    return doc.Buffer(sym(b.symbol), b.direction, b.peer, str(b.type), b.max_age_us, b.history_us)


def _function(f, decl: syntax.FunctionDecl, names: _Names) -> doc.Function:
    local_names: set[str] = set()
    scope = names.within(locals=local_names)
    statements = []
    for checked, s in zip([st for st in f.statements if not st.implied], decl.body):  # (as written)
        value = _expr(s.value, scope)
        t = s.target
        if checked.kind == "local":
            local_names.add(t.sym.key())
        statements.append(doc.Statement(checked.kind, sym(t.sym), sym(t.field) if t.field is not None else None,
                                        value, str(checked.type), s.span.line))
    return doc.Function(sym(f.symbol), f.source_kind, f.destination, tuple(statements), str(f.span))


def _written(op: syntax.OperationDecl, names: _Names) -> doc.Operation:
    """An operation written in the spec, as it is written: its parameters and named values are
    names of its own (locals), the rest what its element or the file gives."""
    local = {p.name.key() for p in op.params}
    scope = names.within(locals=local)
    values = []
    for st in op.body:
        values.append((sym(st.target.sym), _expr(st.value, scope)))
        local.add(st.target.sym.key())
    assert op.value is not None
    return doc.Operation(op.name.text, tuple((sym(p.name), print_type(p.type)) for p in op.params),
                         print_type(op.result), tuple(values), _expr(op.value, scope))


def _expanded(op: syntax.OperationDecl, args: tuple[doc.Expr, ...], names: _Names) -> doc.Expr:
    """A call of an operation written in the spec: its body's value, with the call's arguments for
    its parameters (the checker has checked both)."""
    bound = {p.name.key(): a for p, a in zip(op.params, args)}
    body = names.within(bound=bound, locals=None)
    for st in op.body:
        bound[st.target.sym.key()] = doc.Named(sym(st.target.sym), _expr(st.value, body))
    assert op.value is not None
    return doc.Call(op.name.text, args, _expr(op.value, body))


def _expr(e: syntax.Expr, names: _Names) -> doc.Expr:
    if isinstance(e, syntax.Name):
        key = e.sym.key()
        if key in names.bound:
            return names.bound[key]
        if names.locals is not None and key in names.locals:
            role = "local"
        elif key in names.inputs:
            role = "input"
        elif key in names.outputs:
            role = "output"
        elif key == names.memory:
            role = "memory"
        elif key in names.constants:
            role = "constant"
        else:  # a checked spec has no others; kept visible rather than dropped
            role = "unknown"
        return doc.Ref(sym(e.sym), role, e.instant)
    if isinstance(e, syntax.Member):
        return doc.Field(_expr(e.obj, names), sym(e.field))
    if isinstance(e, syntax.Call):
        args = tuple(_expr(a, names) for a in e.args)
        op = names.operations.get(e.function.key())
        return doc.Call(e.function.text, args) if op is None else _expanded(op, args, names)
    if isinstance(e, syntax.FrameLiteral):
        frames = e.reference.text + (f" <- {e.frame.text}" if e.frame is not None else "")
        return doc.Literal(f"{e.kind.text}[{frames}]", tuple(_expr(a, names) for a in e.args))
    if isinstance(e, syntax.Binary):
        return doc.Binary(e.op, _expr(e.left, names), _expr(e.right, names))
    if isinstance(e, syntax.Inverse):
        return doc.Inverse(_expr(e.operand, names))
    if isinstance(e, syntax.Neg):
        return doc.Neg(_expr(e.operand, names))
    if isinstance(e, syntax.Number):
        return doc.Number(e.text)
    if isinstance(e, syntax.String):
        return doc.String(e.value)
    if isinstance(e, syntax.ListExpr):
        return doc.ListOf(tuple(_expr(i, names) for i in e.items))
    if isinstance(e, syntax.Constant):
        return doc.Keyword(e.name)
    if isinstance(e, syntax.IsNone):  # x is none: x = \varnothing; x is not none: not (x = \varnothing)
        test = doc.Binary("==", _expr(e.operand, names), doc.Keyword("none"))
        return doc.Call("not", (test,)) if e.negated else test
    if isinstance(e, syntax.Not):
        return doc.Call("not", (_expr(e.operand, names),))
    if isinstance(e, syntax.Conditional):
        return doc.Conditional(_expr(e.condition, names), _expr(e.then, names), _expr(e.otherwise, names))
    if isinstance(e, syntax.FrameLiteral):  # V[0](0, 0, 0): its coordinates (the field's type names the frame)
        return doc.ListOf(tuple(_expr(a, names) for a in e.args))
    raise TypeError(f"unknown expression {type(e).__name__}")
