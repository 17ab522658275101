"""The symbol index of one spec: every declaration with its span, and every use of a name tied
to the declaration it refers to.

Built from the AST (which has every name with its span) in two passes, declare then resolve,
because a task names behaviours and a behaviour names functions declared anywhere in the
element. Names are looked up as the checker scopes them: a function's values, then its element's
buffers and memory (and, for an element declared ``like`` another, the base's), then the
spec's constants; operations and types are global. Positions are the compiler's (1-based, in
characters); lsp/convert.py turns them into the editor's.
"""
from __future__ import annotations

from bisect import bisect_right
from collections.abc import Iterator
from dataclasses import dataclass, field

from easpec.compiler import model, syntax
from easpec.compiler.source import SourceFile, Span
from easpec.runtime.kinds import ElementKind

from .facts import Facts, declared_text, facts_of, function_note


@dataclass(eq=False)
class Definition:
    """A declared name. ``kind`` is the category (element, buffer, memory, field, function,
    behaviour, condition, task, invariant, operation, constant, type, library, agent, value);
    ``label`` says what it is in the paper's words (``virtual effector``, ``input buffer``)."""

    kind: str
    label: str
    name: str  # as written at the declaration
    span: Span  # of the name
    decl: Span  # of the whole declaration
    owner: str = ""  # the element (memory, function) it belongs to, as written
    declared: str = ""  # the declaration as written, on one line
    type: str = ""  # the checked type, when the checker got that far
    note: str = ""  # one more line: where an input comes from, what a function computes
    children: list[Definition] = field(default_factory=list)


@dataclass(frozen=True)
class Occurrence:
    span: Span
    target: Definition
    declaration: bool = False


@dataclass
class Index:
    roots: list[Definition]
    occurrences: list[Occurrence]
    _by_line: dict[int, list[Occurrence]] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        for occ in self.occurrences:
            self._by_line.setdefault(occ.span.line, []).append(occ)
        for row in self._by_line.values():
            row.sort(key=lambda o: o.span.column)

    def walk(self) -> Iterator[Definition]:
        stack = list(reversed(self.roots))
        while stack:
            d = stack.pop()
            yield d
            stack.extend(reversed(d.children))

    def at(self, line: int, column: int) -> Occurrence | None:
        """The name under the cursor: the token that contains ``column``, else the one that ends
        just before it (the cursor right after a name, as after typing it)."""
        row = self._by_line.get(line, [])
        starts = [o.span.column for o in row]
        i = bisect_right(starts, column) - 1
        if i < 0:
            return None
        hit = row[i]
        if column < hit.span.end_column or (column == hit.span.end_column and hit.span.end_line == line):
            return hit
        return None

    def references(self, target: Definition, include_declaration: bool = True) -> list[Occurrence]:
        return [o for o in self.occurrences if o.target is target and (include_declaration or not o.declaration)]


class _ElementScope:
    """The names of one element, by role; ``base`` is the element it is declared ``like``."""

    def __init__(self, definition: Definition, decl: syntax.ElementDecl) -> None:
        self.definition = definition
        self.decl = decl
        self.base: _ElementScope | None = None
        self.tables: dict[str, dict[str, Definition]] = {
            role: {} for role in ("buffer", "memory", "field", "function", "behaviour", "task", "operation")}
        self.conditions: dict[str, dict[str, Definition]] = {}  # behaviour -> its conditions

    def find(self, role: str, key: str) -> Definition | None:
        scope: _ElementScope | None = self
        for _ in range(64):  # a cycle of `like` is the checker's error, not a hang here
            if scope is None:
                return None
            hit = scope.tables[role].get(key)
            if hit is not None:
                return hit
            scope = scope.base
        return None


def _element_in(spec: syntax.Spec | None, like: syntax.LikeClause) -> syntax.ElementDecl | None:
    """The element ``like NAME.x`` (``NAME.a_j.x``) names in the used file ``spec``."""
    if spec is None:
        return None
    agents = [a for a in spec.items if isinstance(a, syntax.AgentDecl)]
    if len(like.qualifier) > 1:
        agents = [a for a in agents if a.name.key() == like.qualifier[1].key()]
    return next((el for a in agents for el in a.elements if el.name.key() == like.base.key()), None)


@dataclass
class _Context:
    element: _ElementScope | None = None
    values: dict[str, Definition] | None = None  # the named values of the function being read
    function: str = ""


def build_index(spec: syntax.Spec, source: SourceFile, checked: model.CheckedSpec | None = None,
                used: dict[str, syntax.Spec] | None = None) -> Index:
    """``used``: the files the document uses, parsed, by their ``use`` names: ``like paper.c_1``
    leads to the element of that file."""
    return _Builder(spec, source, facts_of(checked), used or {}).build()


class _Builder:
    def __init__(self, spec: syntax.Spec, source: SourceFile, facts: Facts,
                 used: dict[str, syntax.Spec] | None = None) -> None:
        self.spec = spec
        self.used = used or {}
        self.source = source
        self.facts = facts
        self.roots: list[Definition] = []
        self.occurrences: list[Occurrence] = []
        self.globals: dict[str, dict[str, Definition]] = {
            role: {} for role in ("operation", "constant", "type", "library")}
        self.elements: list[_ElementScope] = []
        self.fields_of: dict[Definition, dict[str, Definition]] = {}  # memory -> its fields

    def build(self) -> Index:
        for item in self.spec.items:
            self._declare_item(item)
        for scope in self.elements:
            self._link_base(scope)
        for item in self.spec.items:
            self._resolve_item(item)
        return Index(self.roots, self.occurrences)

    # ---- declarations ----------------------------------------------------------------------
    def _define(self, kind: str, label: str, sym: syntax.Sym, decl: Span, owner: str = "", declared: str = "",
                type: str = "", note: str = "") -> Definition:
        d = Definition(kind, label, sym.text, sym.span, decl, owner, declared, type, note)
        self.occurrences.append(Occurrence(sym.span, d, declaration=True))
        return d

    def _text(self, span: Span) -> str:
        return declared_text(self.source, span)

    def _declare_item(self, item: syntax.Item) -> None:
        if isinstance(item, syntax.AgentDecl):
            self.roots.append(self._declare_agent(item))
            return
        if isinstance(item, syntax.UseDecl):  # the used file is indexed when opened; its replacements here
            for declaration in item.overrides:
                self._declare_item(declaration)
            return
        kind, label = {
            syntax.LibraryDecl: ("library", "library"), syntax.TypeDecl: ("type", "type"),
            syntax.ConstantDecl: ("constant", "constant"), syntax.OperationDecl: ("operation", "operation"),
        }[type(item)]
        d = self._define(kind, label, item.name, item.span, declared=self._text(item.span))
        if isinstance(item, syntax.ConstantDecl):
            d.type = self.facts.constants.get(item.name.key(), "")
        if isinstance(item, syntax.OperationDecl):
            d.note = _operation_note(item)
        self.globals[kind].setdefault(item.name.key(), d)
        self.roots.append(d)

    def _declare_agent(self, agent: syntax.AgentDecl) -> Definition:
        d = self._define("agent", "agent", agent.name, agent.span, declared=f"agent {agent.name.text}")
        for element in agent.elements:
            d.children.append(self._declare_element(element, agent))
        return d

    def _declare_element(self, element: syntax.ElementDecl, agent: syntax.AgentDecl) -> Definition:
        label = ElementKind(element.kind).text
        header = f"{label} {element.name.text}"
        if element.like is not None:
            header += " " + self._text(element.like.span)
        d = self._define("element", label, element.name, element.span, owner=agent.name.text, declared=header)
        d.note = self._element_note(element)
        scope = _ElementScope(d, element)
        self.elements.append(scope)
        for member in element.members:
            child = self._declare_member(member, scope)
            if child is not None:
                d.children.append(child)
        return d

    @staticmethod
    def _element_note(element: syntax.ElementDecl) -> str:
        period = next((m for m in element.members if isinstance(m, syntax.PeriodDecl)), None)
        if period is None:
            return ""
        text = f"period {period.value} {period.unit}"
        if period.phase_value is not None:
            text += f" phase {period.phase_value} {period.phase_unit}"
        return text

    def _declare_member(self, member: syntax.Member_, scope: _ElementScope) -> Definition | None:
        owner = scope.definition.name
        facts = self.facts.element(scope.decl.name.key())
        if isinstance(member, syntax.BufferDecl):
            d = self._define("buffer", f"{member.direction} buffer", member.name, member.span, owner=owner,
                             declared=self._text(member.span), type=facts.buffers.get(member.name.key(), ""),
                             note=facts.links.get(member.name.key(), ""))
            scope.tables["buffer"].setdefault(member.name.key(), d)
            return d
        if isinstance(member, syntax.MemoryDecl):
            return self._declare_memory(member, scope)
        if isinstance(member, syntax.FunctionDecl):
            symbol = member.name.symbol
            d = self._define("function", "transition function", member.name, member.span, owner=owner,
                             declared=f"function {member.name.text}",
                             note=function_note(member.name.text, symbol.left_sup if symbol else ()))
            scope.tables["function"].setdefault(member.name.key(), d)
            return d
        if isinstance(member, syntax.BehaviourDecl):
            return self._declare_behaviour(member, scope)
        if isinstance(member, syntax.TaskDecl):
            d = self._define("task", "task", member.name, member.span, owner=owner,
                             declared=f"task {member.name.text}", note=self._task_note(member))
            scope.tables["task"].setdefault(member.name.key(), d)
            return d
        if isinstance(member, syntax.InvariantDecl):
            return self._declare_invariant(member, owner)
        if isinstance(member, syntax.OperationDecl):
            d = self._define("operation", "operation", member.name, member.span, owner=owner,
                             declared=self._text(member.span).split("{")[0].strip(), note=_operation_note(member))
            scope.tables["operation"].setdefault(member.name.key(), d)
            return d
        return None

    def _declare_memory(self, memory: syntax.MemoryDecl, scope: _ElementScope) -> Definition:
        owner = scope.definition.name
        facts = self.facts.element(scope.decl.name.key())
        d = self._define("memory", "memory", memory.name, memory.span, owner=owner,
                         declared=f"memory {memory.name.text}", note=f"{len(memory.fields)} fields")
        scope.tables["memory"].setdefault(memory.name.key(), d)
        fields = self.fields_of.setdefault(d, {})
        for f in memory.fields:
            child = self._define("field", "memory field", f.name, f.span, owner=memory.name.text,
                                 declared=self._text(f.span), type=facts.fields.get(f.name.key(), ""))
            fields.setdefault(f.name.key(), child)
            scope.tables["field"].setdefault(f.name.key(), child)
            d.children.append(child)
        return d

    def _declare_behaviour(self, behaviour: syntax.BehaviourDecl, scope: _ElementScope) -> Definition:
        owner = scope.definition.name
        functions = " ".join(f.text for f in behaviour.functions)
        d = self._define("behaviour", "behaviour", behaviour.name, behaviour.span, owner=owner,
                         declared=f"behaviour {behaviour.name.text} {{ {functions} }}")
        conditions = scope.conditions.setdefault(behaviour.name.key(), {})
        for c in behaviour.conditions:
            child = self._define("condition", "condition", c.name, c.span, owner=behaviour.name.text,
                                 declared=self._text(c.span))
            conditions.setdefault(c.name.key(), child)
            d.children.append(child)
        if behaviour.conditions:
            d.note = "conditions: " + ", ".join(c.name.text for c in behaviour.conditions)
        for inv in behaviour.invariants:
            d.children.append(self._declare_invariant(inv, behaviour.name.text))
        scope.tables["behaviour"].setdefault(behaviour.name.key(), d)
        return d

    def _declare_invariant(self, invariant: syntax.InvariantDecl, owner: str) -> Definition:
        return self._define("invariant", "invariant", invariant.name, invariant.span, owner=owner,
                            declared=f"invariant {invariant.name.text}")

    @staticmethod
    def _task_note(task: syntax.TaskDecl) -> str:
        finals = f"; final {' '.join(s.text for s in task.finals)}" if task.finals else ""
        return f"initial `{task.initial.text}`, {len(task.transitions)} transitions{finals}"

    def _link_base(self, scope: _ElementScope) -> None:
        like = scope.decl.like
        if like is None:
            return
        if like.qualifier:  # a base in a used file: its element there, as the definition
            base = _element_in(self.used.get(like.qualifier[0].key()), like)
            if base is not None:
                target = Definition("element", ElementKind(base.kind).text, base.name.text, base.name.span, base.span,
                                    declared=f"{ElementKind(base.kind).text} {base.name.text}",
                                    note=f"in {base.span.file}")
                self.occurrences.append(Occurrence(like.base.span, target))
            return
        scope.base = next((s for s in self.elements if s.decl.name == like.base and s is not scope), None)

    # ---- uses ------------------------------------------------------------------------------
    def _use(self, sym: syntax.Sym, target: Definition | None) -> Definition | None:
        if target is not None:
            self.occurrences.append(Occurrence(sym.span, target))
        return target

    def _resolve_item(self, item: syntax.Item) -> None:
        top = _Context()
        if isinstance(item, syntax.UseDecl):
            for declaration in item.overrides:
                self._resolve_item(declaration)
        elif isinstance(item, syntax.TypeDecl):
            self._type(item.type)
        elif isinstance(item, syntax.ConstantDecl):
            self._type(item.type)
            self._expr(item.value, top)
        elif isinstance(item, syntax.OperationDecl):
            self._resolve_operation(item, top)
        elif isinstance(item, syntax.AgentDecl):
            for element in item.elements:
                self._resolve_element(next(s for s in self.elements if s.decl is element))

    def _element_named(self, sym: syntax.Sym) -> Definition | None:
        return next((s.definition for s in self.elements if s.decl.name == sym), None)

    def _resolve_element(self, scope: _ElementScope) -> None:
        like = scope.decl.like
        if like is not None:
            if not like.qualifier:  # (a base in a used file is that file's: _link_base)
                self._use(like.base, self._element_named(like.base))
            for r in like.renamings:
                self._use(r.old, self._element_named(r.old))
                self._use(r.new, self._element_named(r.new))
        ctx = _Context(scope)
        for member in scope.decl.members:
            self._resolve_member(member, ctx)

    def _resolve_member(self, member: syntax.Member_, ctx: _Context) -> None:
        assert ctx.element is not None
        if isinstance(member, syntax.BufferDecl):
            self._type(member.type)
        elif isinstance(member, syntax.MemoryDecl):
            for f in member.fields:
                self._type(f.type)
                self._expr(f.value, ctx)
        elif isinstance(member, syntax.InitDecl):
            self._use(member.field, ctx.element.find("field", member.field.key()))
            self._expr(member.value, ctx)
        elif isinstance(member, syntax.FunctionDecl):
            self._resolve_function(member, ctx.element)
        elif isinstance(member, syntax.BehaviourDecl):
            self._resolve_behaviour(member, ctx)
        elif isinstance(member, syntax.TaskDecl):
            self._resolve_task(member, ctx)
        elif isinstance(member, syntax.InvariantDecl):
            self._resolve_invariant(member, ctx)
        elif isinstance(member, syntax.OperationDecl):
            self._resolve_operation(member, ctx)

    def _resolve_operation(self, op: syntax.OperationDecl, ctx: _Context) -> None:
        """Its signature's types; bound: its library; written in the spec: its parameters and named
        values (values of the operation), what its body reads."""
        for p in op.params:
            self._type(p.type)
        self._type(op.result)
        if op.library is not None:
            self._use(op.library, self.globals["library"].get(op.library.key()))
        if op.value is None:
            return
        values: dict[str, Definition] = {}
        for p in op.params:
            values[p.name.key()] = self._define("value", "parameter", p.name, p.span, owner=op.name.text,
                                                declared=self._text(p.span))
        body = _Context(ctx.element, values, op.name.text)
        types = self.facts.element(ctx.element.decl.name.key()).values if ctx.element is not None else {}
        for st in op.body:
            if st.annotation is not None:
                self._type(st.annotation)
            self._expr(st.value, body)
            if st.target.field is None and st.target.instant is None and st.target.sym.key() not in values:
                values[st.target.sym.key()] = self._define("value", "value", st.target.sym, st.span,
                                                           owner=op.name.text, declared=self._text(st.span),
                                                           type=types.get((st.span.line, st.span.column), ""))
            else:
                self._target(st, body, "")
        self._expr(op.value, body)

    def _resolve_function(self, function: syntax.FunctionDecl, scope: _ElementScope) -> None:
        ctx = _Context(scope, {}, function.name.text)
        values = self.facts.element(scope.decl.name.key()).values
        for st in function.body:
            if st.annotation is not None:
                self._type(st.annotation)
            self._expr(st.value, ctx)
            self._target(st, ctx, values.get((st.span.line, st.span.column), ""))

    def _target(self, st: syntax.Statement, ctx: _Context, checked_type: str) -> None:
        t, scope, values = st.target, ctx.element, ctx.values
        assert scope is not None and values is not None
        if t.field is not None:  # memory^{i+1}.field
            memory = self._use(t.sym, scope.find("memory", t.sym.key()))
            self._use(t.field, self._field(memory, t.field, scope))
        elif t.instant is not None:  # an output buffer at i+1
            self._use(t.sym, scope.find("buffer", t.sym.key()))
        elif t.sym.key() in values:
            self._use(t.sym, values[t.sym.key()])
        else:  # the first assignment of a named value declares it
            values[t.sym.key()] = self._define("value", "value", t.sym, st.span, owner=ctx.function,
                                               declared=self._text(st.span), type=checked_type)

    def _field(self, memory: Definition | None, name: syntax.Sym, scope: _ElementScope) -> Definition | None:
        if memory is not None and memory in self.fields_of:
            return self.fields_of[memory].get(name.key())
        return scope.find("field", name.key())  # an element like another: the base's memory

    def _resolve_behaviour(self, behaviour: syntax.BehaviourDecl, ctx: _Context) -> None:
        assert ctx.element is not None
        for f in behaviour.functions:
            self._use(f, ctx.element.find("function", f.key()))
        for c in behaviour.conditions:
            self._expr(c.value, ctx)
        for inv in behaviour.invariants:
            self._resolve_invariant(inv, ctx)

    def _resolve_task(self, task: syntax.TaskDecl, ctx: _Context) -> None:
        scope = ctx.element
        assert scope is not None
        for state in (task.initial, *task.finals):
            self._use(state, scope.find("behaviour", state.key()))
        for t in task.transitions:
            self._use(t.source, scope.find("behaviour", t.source.key()))
            self._use(t.target, scope.find("behaviour", t.target.key()))
            if t.on is not None:
                self._use(t.on, scope.conditions.get(t.source.key(), {}).get(t.on.key()))
            if t.when is not None:
                self._expr(t.when, ctx)

    def _resolve_invariant(self, invariant: syntax.InvariantDecl, ctx: _Context) -> None:
        for clause in invariant.clauses:
            self._expr(clause.value, ctx)

    def _type(self, t: syntax.TypeExpr) -> None:
        if isinstance(t, syntax.NamedType):
            self._use(t.name, self.globals["type"].get(t.name.key()))
        elif isinstance(t, (syntax.OptionalType, syntax.TrajectoryType)):
            self._type(t.inner)
        elif isinstance(t, syntax.RecordType):
            for f in t.fields:
                self._type(f.type)

    def _name(self, sym: syntax.Sym, ctx: _Context) -> Definition | None:
        key = sym.key()
        found = ctx.values.get(key) if ctx.values is not None else None
        if found is None and ctx.element is not None:
            found = ctx.element.find("buffer", key) or ctx.element.find("memory", key)
        return self._use(sym, found or self.globals["constant"].get(key))

    def _expr(self, e: syntax.Expr, ctx: _Context) -> Definition | None:
        """Record the names in ``e``; what ``e`` names when it is a name (a memory, for ``.field``)."""
        if isinstance(e, syntax.Name):
            return self._name(e.sym, ctx)
        if isinstance(e, syntax.Member):
            memory = self._expr(e.obj, ctx)
            if memory is not None and memory.kind == "memory":
                self._use(e.field, self.fields_of.get(memory, {}).get(e.field.key()))
            return None
        if isinstance(e, syntax.Call):
            own = ctx.element.find("operation", e.function.key()) if ctx.element is not None else None
            self._use(e.function, own or self.globals["operation"].get(e.function.key()))
        for child in _operands(e):
            self._expr(child, ctx)
        return None


def _operation_note(op: syntax.OperationDecl) -> str:
    if op.library is None or op.function is None:
        return "written in the spec: expanded where it is called"
    return f"bound to `{op.library.text}.{op.function.text}`" + (
        f"; unchecked: {op.unchecked}" if op.unchecked is not None else "")


def _operands(e: syntax.Expr) -> tuple[syntax.Expr, ...]:
    if isinstance(e, (syntax.Call, syntax.FrameLiteral)):
        return e.args
    if isinstance(e, syntax.ListExpr):
        return e.items
    if isinstance(e, syntax.Binary):
        return (e.left, e.right)
    if isinstance(e, (syntax.Neg, syntax.Inverse, syntax.Not, syntax.IsNone)):
        return (e.operand,)
    if isinstance(e, syntax.Conditional):
        return (e.condition, e.then, e.otherwise)
    return ()
