"""Pass 2: transition functions, constants and memory initial values.

With check_expressions.py (which types every expression, frames of transformations included),
enforces the paper's rules — a function reads only its own element's input buffers and memory at
instant i, writes only its output buffers and memory at i+1, within what its kind ``^{a,b}f``
allows, one writer per output in each behaviour — and lowers the bodies to the model's IR.
"""
from __future__ import annotations

import dataclasses

from easpec.runtime.kinds import TRANSMISSION, ElementKind

from . import model, syntax
from . import spec_types as ty
from .check_declarations import (
    Declarations,
    Element,
    duration_us,
    first_declaration,
    plain_name,
)
from .check_expressions import ExpressionChecker, Local, Scope, as_real
from .check_invariants import InvariantChecker
from .check_operations import Named, OperationChecker
from .check_tasks import TaskChecker
from .diagnostics import DiagnosticSink
from .resolve_types import MAX_DEPENDENCY_CHAIN, TypeResolver
from .source import Span
from .symbols import Symbol, malformed_reason, python_part


def buffer_slot(b: syntax.BufferDecl, element: Element) -> str:
    s = b.name.checked
    extra = s.right_sub[len(element.indices):]
    return "_".join([s.left_sup[0], s.left_sub[0]] + [python_part(x) for x in extra])


def function_slot(f: syntax.FunctionDecl, element: Element) -> str:
    """Also called on not yet validated function symbols (those of a `like` base)."""
    s = f.name.checked
    extra = s.right_sub[len(element.indices):] if element.letter != "c" else s.right_sub[1:]
    return "_".join(["f"] + [python_part(x) for x in s.left_sup + extra])


class FunctionChecker:
    def __init__(self, decls: Declarations, sink: DiagnosticSink, source: str, types: TypeResolver) -> None:
        self.decls = decls
        self.sink = sink
        self.source = source
        self._types = types  # pass 1's, which resolved the named types
        self._write_spans: dict[tuple[str, str], dict] = {}  # (element, function) -> where it writes
        self._constant_ir: dict[str, model.ConstantDef] = {}
        self._constant_state: dict[str, str] = {}
        self._constant_stack: list[str] = []  # constants being checked, outermost first
        self._owners: dict[int, dict[str, list[Element]]] = {}
        # the element being checked: its buffers' slots and its memory fields (type, slot, span)
        self.buffer_slots: dict[str, str] = {}
        self.memory_fields: dict[str, tuple[ty.Ty, str, Span]] = {}
        # the values of instant i+1 the functions of the element checked so far write, and which of
        # them each function reads (``^e_y c_{1,1}^{i+1}`` in ^{c,c}f_{1,3}: written_value)
        self._written: dict[tuple[str, str, str], _Written] = {}  # (kind, slot, index m) -> it
        self._reads_written: dict[str, dict[str, str]] = {}  # function slot -> writer slot -> what
        self._function_index: dict[str, str] = {}  # function slot -> its index m ("" for none)
        self.exprs = ExpressionChecker(self)
        self.operations = OperationChecker(self)

    # ---- entry ----
    def run(self) -> model.CheckedSpec:
        slots: dict[str, str] = {}  # two constants must not become one in the generated module
        for key, decl in self.decls.constants.items():
            slot = decl.name.checked.python_name()
            if slots.setdefault(slot, key) != key:
                self.sink.report("duplicate", decl.name.span, f"constants {key} and {slots[slot]} have the same "
                                 f"Python name {slot}", "rename one of them")
        for key in self.decls.constants:
            self.constant_type(key)
        for key in self.decls.operations:
            self.operations.defined(key, None)
        operations = tuple(
            model.Operation(k, "op_" + op.name.checked.python_name(),
                            self.decls.libraries[op.library.key()].module_path if op.library.key() in
                            self.decls.libraries else "", op.function.text,
                            *self.decls.operation_types[k], op.span)
            for k, op in self.decls.operations.items()
            if op.library is not None and op.function is not None)  # (those written in the spec are expanded)
        agents = tuple(self._agent(a) for a in self.decls.agents)
        modules = tuple((k, lib.module_path) for k, lib in self.decls.libraries.items())
        return model.CheckedSpec(self.source, modules, operations,
                                 tuple(self._constant_ir[k] for k in self.decls.constants
                                       if k in self._constant_ir), agents)

    # ---- constants ----
    def constant_type(self, key: str) -> ty.Ty:
        state = self._constant_state.get(key)
        decl = self.decls.constants[key]
        if state == "done":
            return self._constant_ir[key].type if key in self._constant_ir else ty.Unknown()
        if state == "active":
            chain = self._constant_stack[self._constant_stack.index(key):] + [key]
            self.sink.report("cycle", decl.name.span, f"constant {key} is defined in terms of itself",
                             " -> ".join(chain))
            return ty.Unknown()
        if len(self._constant_stack) >= MAX_DEPENDENCY_CHAIN:
            self.sink.report("limit", decl.name.span, f"constant {key} ends a chain of more than "
                             f"{MAX_DEPENDENCY_CHAIN} constants defined in terms of one another",
                             "write the value directly")
            self._constant_state[key] = "done"
            return ty.Unknown()
        self._constant_state[key] = "active"
        self._constant_stack.append(key)
        declared = self.declarations_type(decl.type, f"constant {key}")
        scope = Scope(None, ty.Unifier())
        ir, t = self.exprs.expr(decl.value, scope)
        self.exprs.expect(t, declared, scope, decl.value.span, f"constant {key}")
        self._constant_stack.pop()
        self._constant_state[key] = "done"
        self._constant_ir[key] = model.ConstantDef(decl.name.checked, "k_" + decl.name.checked.python_name(),
                                                   declared, ir, decl.span)
        return declared

    def declarations_type(self, texpr: syntax.TypeExpr, what: str) -> ty.Ty:
        """The type of a constant or of a value's annotation (pass 1 resolved those of operations,
        buffers and memory fields): each type expression is resolved once; no frame variable."""
        return self._types.resolve_concrete(texpr, what)

    # ---- agents and elements ----
    def _agent(self, agent) -> model.AgentDef:
        elements = []
        bases = {el.symbol.python_name(): el for el in agent.elements.values()}
        for el in agent.elements.values():
            elements.append(self._element(el, bases.get(el.definition, el)))
        by_key = {e.symbol.text(): e for e in elements}
        links = []
        for producer, out, consumer, inp in agent.links:
            p, c = by_key.get(producer.key), by_key.get(consumer.key)
            if p is None or c is None:
                continue
            ps = next(b.slot for b in p.outputs if b.symbol == out.name.symbol)
            cs = next(b.slot for b in c.inputs if b.symbol == inp.name.symbol)
            links.append(model.LinkDef(p.slot, ps, c.slot, cs, inp.span))
        return model.AgentDef(agent.symbol, agent.symbol.python_name(), tuple(elements), tuple(links),
                              agent.decl.span, _transmissions(agent, elements))

    def _element(self, el: Element, base: Element) -> model.ElementDef:
        base_buffers = list(base.buffers.values())
        own_buffers = list(el.buffers.values())
        inputs: list[model.BufferDef] = []
        outputs: list[model.BufferDef] = []
        self.buffer_slots = {}
        for i, b in enumerate(own_buffers):
            slot = buffer_slot(base_buffers[i], base) if i < len(base_buffers) else buffer_slot(b, el)
            self.buffer_slots[b.name.key()] = slot
            age = None if b.max_age is None else int(round(duration_us(*b.max_age)))
            history = None if b.history is None else int(round(duration_us(*b.history)))
            bd = model.BufferDef(b.name.checked, slot, b.direction, b.name.checked.left_sup[0],
                                 el.buffer_types[b.name.key()], age, b.span, history)
            (inputs if b.direction == "input" else outputs).append(bd)
        memory_defs = []
        self.memory_fields = {}
        if el.memory is not None:
            seen_slots: dict[str, str] = {}
            for f in el.memory.fields:
                if f.name.symbol is None:
                    self.sink.report("symbol", f.name.span, f"malformed symbol `{f.name.text}`",
                                     malformed_reason(f.name.text))
                    continue
                k = f.name.key()
                slot = f.name.checked.python_name()
                if k in self.memory_fields:
                    self.sink.report("duplicate", f.name.span, f"memory field {k} is declared twice",
                                     f"first declared at {self.memory_fields[k][2]}")
                    continue
                if slot in seen_slots:
                    self.sink.report("duplicate", f.name.span,
                                     f"memory fields {k} and {seen_slots[slot]} have the same Python name {slot}",
                                     "rename one of them")
                    # known, so that its reads do not cascade into "no field" errors
                    self.memory_fields[k] = (el.memory_types[k], slot, f.name.span)
                    continue
                seen_slots[slot] = k
                t = el.memory_types[k]
                scope = Scope(el, ty.Unifier())
                ir, vt = self.exprs.expr(f.value, scope)
                self.exprs.expect(vt, t, scope, f.value.span, f"initial value of {k}")
                self.memory_fields[k] = (t, slot, f.name.span)
                memory_defs.append(model.MemoryFieldDef(k, slot, t, ir, f.span))
        functions = []
        fn_seen: dict[str, Span] = {}
        base_functions = {function_slot(fn, base): fn for fn in base.functions if fn.name.symbol}
        memory_reads: set[str] = set()
        for key in el.operations:  # checked once each, before the functions that call them
            memory_reads |= self.operations.defined(key, el).memory_reads  # type: ignore[union-attr]
        self._written, self._reads_written, self._function_index = {}, {}, {}
        for fn in el.functions:
            if not self._function_symbol(fn, el):
                continue
            key = fn.name.key()
            if not first_declaration(self.sink, fn_seen, key, fn.name.span, f"function {key} is declared twice"):
                continue
            fd, reads = self._function(fn, el)
            if fd.slot not in base_functions and base is not el:
                continue
            memory_reads |= reads
            functions.append(fd)
        behaviours = self._behaviours(el, functions, outputs)
        tasks = TaskChecker(self, el)
        behaviours = tasks.behaviours(behaviours)
        element = model.ElementDef(el.symbol, el.symbol.python_name(), el.kind, el.definition, el.period_us,
                                   el.phase_us, el.device, tuple(inputs), tuple(outputs), tuple(memory_defs),
                                   tuple(functions), behaviours, el.decl.span)
        if el.tasks:
            element = dataclasses.replace(element, tasks=tasks.tasks(behaviours, element))
        memory_reads |= tasks.memory_reads
        invariants = InvariantChecker(self, el)
        if el.invariants or any(b.invariants for b in el.behaviours):
            element = dataclasses.replace(element, invariants=invariants.invariants(behaviours))
        memory_reads |= invariants.memory_reads
        for k, (_, _, span) in self.memory_fields.items():
            if k not in memory_reads and el.kind != ElementKind.REAL_EFFECTOR:
                self.sink.report("unused-memory", span, f"memory field {k} of {el.symbol} is never read",
                                 "remove it, or read it in a transition function")
        return element

    def operation_results(self) -> dict[str, ty.Ty]:
        """The result type of each operation, by its slot in the generated module."""
        return {"op_" + op.name.checked.python_name(): self.decls.operation_types[k][1]
                for k, op in self.decls.operations.items() if k in self.decls.operation_types and not op.defined}

    def _function_symbol(self, f: syntax.FunctionDecl, el: Element) -> bool:
        s = f.name.checked
        if s.main != "f" or len(s.left_sup) != 2 or s.left_sub:
            self.sink.report("symbol", f.name.span, f"a transition function is written ^{{a,b}}f_{{...}}, got "
                             f"{f.name.text}", f"e.g. ^{{{el.letter},{el.kind.destinations[1]}}}f_{{...}}")
            return False
        src, dst = s.left_sup
        if src != el.letter:
            self.sink.report("function-kind", f.name.span,
                             f"{f.name.text} is a function of a {src} element but is declared in {el.symbol}",
                             f"functions of {el.symbol} are written ^{{{el.letter},...}}f")
            return False
        if dst not in el.kind.destinations:
            self.sink.report("function-kind", f.name.span,
                             f"{f.name.text}: a function of {el.symbol} produces values for one of "
                             f"{', '.join(el.kind.destinations)}, not {dst}")
            return False
        if el.letter == "c":
            if len(s.right_sub) != 2:
                self.sink.report("index-arity", f.name.span,
                                 f"{f.name.text}: a control-subsystem function has indices j,m (agent, number)",
                                 f"e.g. ^{{c,e}}f_{{{el.indices[0]},1}}")
                return False
            if s.right_sub[0] != el.indices[0]:
                self.sink.report("index-mismatch", f.name.span,
                                 f"{f.name.text} belongs to agent {s.right_sub[0]}, not {el.indices[0]}")
                return False
        else:
            if len(s.right_sub) not in (len(el.indices), len(el.indices) + 1):
                self.sink.report("index-arity", f.name.span,
                                 f"{f.name.text}: a function of {el.symbol} has the element's indices "
                                 f"{','.join(el.indices)} and optionally a number m")
                return False
            if s.right_sub[:len(el.indices)] != el.indices:
                self.sink.report("index-mismatch", f.name.span, f"{f.name.text} does not belong to {el.symbol}",
                                 f"its indices start with {','.join(el.indices)}")
                return False
        return True

    def _function(self, f: syntax.FunctionDecl, el: Element) -> tuple[model.FunctionDef, set[str]]:
        s = f.name.checked
        slot = function_slot(f, el)
        self._function_index[slot] = _index_of(s, el)
        self._reads_written[slot] = {}
        scope = Scope(el, ty.Unifier(), destination=s.left_sup[1], in_function=True, function=slot)
        named = Named(f.body)  # its statements, with the values the operations it calls name
        for st in f.body:
            named.take(scope, self._statement(st, scope))
        statements = named.statements
        index = self._function_index[slot] if el.letter == "c" else ""  # the functions that run together
        env = model.named_values(statements)
        for done in statements:  # what it writes, as functions of instant i: for those declared after it
            if done.kind != "local":
                self._written.setdefault((done.kind, done.slot, index), _Written(
                    model.substitute_locals(done.value, env),
                    scope.write_types.get((done.kind, done.slot), done.type), slot))
        for name, loc in scope.locals.items():
            if not loc.used:
                self.sink.report("unused-value", loc.span, f"value {name} is computed but never used",
                                 "remove it, or use it")
        writes = tuple(scope.writes)
        self._write_spans[(el.key, function_slot(f, el))] = scope.writes
        reads = tuple(sorted(set().union(*(model.input_reads(st.value) for st in statements)))) \
            if statements else ()
        fd = model.FunctionDef(s, function_slot(f, el), s.left_sup[0], s.left_sup[1], tuple(statements),
                               writes, reads, f.span)
        return fd, scope.memory_reads

    def _behaviours(self, el: Element, functions: list[model.FunctionDef],
                    outputs: list[model.BufferDef]) -> tuple[model.BehaviourDef, ...]:
        by_symbol = {fd.symbol.text(): fd for fd in functions}
        groups: list[tuple[str, Span, list[model.FunctionDef]]] = []
        if el.letter == "c":
            if functions and not el.behaviours:
                self.sink.report("behaviour", el.decl.name.span, f"{el.symbol} has functions but no behaviour",
                                 "group them: behaviour name { ^{c,e}f_{j,m} ^{c,c}f_{j,m} }")
            names: dict[str, Span] = {}
            for b in el.behaviours:
                name = plain_name(self.sink, b.name, names, "behaviour", "e.g. behaviour pb_eol_sac { ... }",
                                  f"behaviour {b.name.key()} is declared twice")
                if name is None:
                    continue
                members = []
                for fs in b.functions:
                    fd = by_symbol.get(fs.key())
                    if fd is None:
                        self.sink.report("undefined", fs.span, f"behaviour {name} lists {fs.text}, which is not "
                                         f"a function of {el.symbol}")
                        continue
                    members.append(fd)
                groups.append((name, b.span, members))
        elif functions:
            groups.append(("", el.decl.name.span, functions))
        result = []
        written = {("output", b.slot): f"output buffer {b.symbol}" for b in outputs}  # slots -> as written
        written.update({("memory", slot): f"memory field {k}" for k, (_, slot, _) in self.memory_fields.items()})
        for name, span, members in groups:
            writers: dict[tuple[str, str], model.FunctionDef] = {}
            for fd in members:
                spans = self._write_spans.get((el.key, fd.slot), {})
                for w in fd.writes:
                    if w in writers and writers[w] is not fd:
                        self.sink.report("multiple-writers", spans.get(w, fd.span),
                                         f"{written.get(w) or _write_name(w)} is written by both "
                                         f"{writers[w].symbol} and {fd.symbol}"
                                         + (f" in behaviour {name}" if name else ""),
                                         "each output buffer and memory field has exactly one writer per behaviour")
                    writers.setdefault(w, fd)
            for out in outputs:
                if ("output", out.slot) not in writers:
                    where = f"behaviour {name}" if name else f"{el.symbol}"
                    self.sink.report("not-written", span, f"output buffer {out.symbol} is written by no function "
                                     f"of {where}", "every output buffer must be produced at each step")
            self._check_values_read(name, span, members)
            if name:
                result.append(model.BehaviourDef(name, tuple(fd.slot for fd in members), span))
        return tuple(result)

    def _check_values_read(self, name: str, span: Span, members: list[model.FunctionDef]) -> None:
        """A function that reads what another writes for i+1 runs with it: else the value it reads
        would be one the behaviour never writes."""
        slots = {fd.slot: fd for fd in members}
        for fd in members:
            for writer, what in self._reads_written.get(fd.slot, {}).items():
                if writer not in slots:
                    self.sink.report("behaviour", span, f"behaviour {name} runs {fd.symbol}, which reads "
                                     f"{what}, but not the function that writes it",
                                     "list the writer in the behaviour too")

    # ---- statements ----
    def _statement(self, st: syntax.Statement, scope: Scope) -> model.StatementDef | None:
        tgt = st.target
        el = scope.owner
        ir, t = self.exprs.expr(st.value, scope)  # first: what it reads counts as read even if the target is bad
        if tgt.sym.symbol is None:
            self.sink.report("symbol", tgt.sym.span, f"malformed symbol `{tgt.sym.text}`",
                             malformed_reason(tgt.sym.text))
            return None
        key = tgt.sym.key()
        if el.memory is not None and key == el.memory.name.key():
            return self._memory_write(st, scope, ir, t)
        if key in el.buffers:
            b = el.buffers[key]
            if tgt.field is not None:
                self.sink.report("type", tgt.field.span, "buffers are written whole, not field by field")
                return None
            if b.direction == "input":
                self.sink.report("write-input", tgt.sym.span, f"{key} is an input buffer: functions only read it",
                                 "write one of the element's output buffers (left subscript y)")
                return None
            if tgt.instant != "i+1":
                self.sink.report("instant", tgt.sym.span, f"output buffer {key} is written for instant i+1, "
                                 f"got {_instant_text(tgt.instant)}", f"write {key}^{{i+1}} = ...")
            peer = b.name.checked.left_sup[0]
            if scope.destination != peer:
                self.sink.report("function-kind", tgt.sym.span,
                                 f"a ^{{{el.letter},{scope.destination}}}f function may not write {key}, which goes "
                                 f"to {peer}", f"write it in a ^{{{el.letter},{peer}}}f function")
            declared = el.buffer_types[key]
            self.exprs.expect(t, declared, scope, st.value.span, f"output buffer {key}")
            ir = as_real(ir, declared)
            slot = self.buffer_slots[key]
            written = scope.unifier.apply(t)  # the value's own type: a reader at i+1 gets it (unknown
            scope.write_types[("output", slot)] = ty.Unknown() if _unresolved(written) else written  # after an error)
            self._record_write(scope, ("output", slot), tgt.sym.span, key)
            return model.StatementDef("output", slot, ir, declared, tgt.sym.text, st.span)
        other = self.foreign(key, el)
        if other is not None:
            self.sink.report("foreign-buffer", tgt.sym.span, f"{key} belongs to {other}, not {el.symbol}",
                             "elements communicate only through their own buffers")
            return None
        if tgt.field is not None or tgt.instant is not None:
            self.sink.report("undefined", tgt.sym.span, f"{key} is neither a buffer nor the memory of {el.symbol}")
            return None
        return self.local_value(st, ir, t, scope)

    def local_value(self, st: syntax.Statement, ir: model.IR, t: ty.Ty, scope: Scope) -> model.StatementDef | None:
        """``x = value``, ``x : type = value``: a value the function (or operation) names."""
        tgt = st.target
        if tgt.sym.symbol is None:
            self.sink.report("symbol", tgt.sym.span, f"malformed symbol `{tgt.sym.text}`",
                             malformed_reason(tgt.sym.text))
            return None
        key = tgt.sym.key()
        annotation = self.declarations_type(st.annotation, f"value {key}") if st.annotation is not None else None
        if key in scope.locals:
            self.sink.report("duplicate", tgt.sym.span, f"value {key} is already defined in this function",
                             f"first defined at {scope.locals[key].span}; values are single-assignment")
            return None
        if annotation is not None:
            self.exprs.expect(t, annotation, scope, st.value.span, f"value {key}")
            t = scope.unifier.apply(annotation)
        slot = "v_" + tgt.sym.checked.python_name()
        if slot in scope.local_slots:
            self.sink.report("duplicate", tgt.sym.span, f"values {key} and {scope.local_slots[slot]} have the "
                             f"same Python name {slot[2:]}", "rename one of them")
            scope.locals[key] = Local(t, slot, tgt.sym.span, used=True)  # known: its uses do not cascade
            return None
        scope.local_slots[slot] = key
        scope.locals[key] = Local(t, slot, tgt.sym.span)
        return model.StatementDef("local", slot, ir, t, tgt.sym.text, st.span)

    def _memory_write(self, st, scope, ir, t) -> model.StatementDef | None:
        tgt, el = st.target, scope.owner
        key = tgt.sym.key()
        if tgt.field is None:
            self.sink.report("type", tgt.sym.span, "memory is written field by field",
                             f"write {key}^{{i+1}}.<field> = ...")
            return None
        if tgt.instant != "i+1":
            self.sink.report("instant", tgt.sym.span, f"memory {key} is written for instant i+1, got "
                             f"{_instant_text(tgt.instant)}", f"write {key}^{{i+1}}.{tgt.field.text} = ...")
        if scope.destination != el.letter:
            self.sink.report("function-kind", tgt.sym.span,
                             f"a ^{{{el.letter},{scope.destination}}}f function may not write the memory {key}",
                             f"memory is written by ^{{{el.letter},{el.letter}}}f functions")
        fk = tgt.field.key()
        if fk not in self.memory_fields:
            self.sink.report("undefined", tgt.field.span, f"memory {key} has no field {fk}")
            return None
        declared, slot, _ = self.memory_fields[fk]
        u = scope.unifier
        if not u.unify(t, declared) and not u.unify(ty.shift_current_to_previous(u.apply(t)), declared):
            self.exprs.mismatch(t, declared, scope, st.value.span, f"memory field {fk}")
        self._record_write(scope, ("memory", slot), tgt.field.span, f"{key}.{fk}")
        return model.StatementDef("memory", slot, as_real(ir, declared), declared,
                                  f"{tgt.sym.text}.{tgt.field.text}", st.span)

    def written_value(self, write: tuple[str, str], shown: str, span: Span, scope: Scope) -> tuple[model.IR, ty.Ty]:
        """``shown`` (``^e_y c_{1,1}^{i+1}``) read in a function: the value a function of the same
        index, declared before it, writes for i+1 — a name for that value, computed once in the
        fused step (its expression, of the snapshot at instant i, is the reader's too: each step
        stays a function of instant i, and the reader's own step computes it when run alone)."""
        reader = scope.function or ""
        index = self._function_index.get(reader, "") if scope.owner.letter == "c" else ""
        found = self._written.get((*write, index))
        if found is None:
            of = f" of index {index}" if index else ""
            self.sink.report("instant", span, f"{shown} is read in the step that computes it, and no function{of} "
                             "declared before this one writes it",
                             "a function reads a value of instant i+1 only when a function of its index declared "
                             "before it writes it (it is then that value); otherwise read it at ^i")
            return model.Lit("None", span=span), ty.Unknown()
        self._reads_written.setdefault(reader, {})[found.function] = shown
        return model.Written(found.value, found.function, span=span), found.type

    def _record_write(self, scope: Scope, w: tuple[str, str], span: Span, name: str) -> None:
        if w in scope.writes:
            self.sink.report("multiple-writers", span, f"{name} is written twice in one function",
                             f"first written at {scope.writes[w]}")
            return
        scope.writes[w] = span

    def foreign(self, key: str, el: Element) -> str | None:
        owners = self._owners.get(id(el.agent))
        if owners is None:  # buffer and memory names of the agent -> their element, built once
            owners = self._owners[id(el.agent)] = {}
            for other in el.agent.elements.values():
                names = list(other.buffers) + ([other.memory.name.key()] if other.memory is not None else [])
                for name in names:
                    owners.setdefault(name, []).append(other)
        return next((str(other.symbol) for other in owners.get(key, ()) if other is not el), None)


@dataclasses.dataclass(frozen=True)
class _Written:
    """An output or memory field a function writes for i+1: the value (of instant i alone), its
    type, and the function's slot."""

    value: model.IR
    type: ty.Ty
    function: str


def _index_of(s: Symbol, el: Element) -> str:
    """The index m of a function: a control subsystem's behaviours group the functions of one."""
    rest = s.right_sub[1:] if el.letter == "c" else s.right_sub[len(el.indices):]
    return rest[0] if rest else ""


def _unresolved(t: ty.Ty) -> bool:
    """An erroneous value's type, or one with a frame no unification fixed: not one to hand on."""
    return _has_unknown(t) or any(isinstance(f, ty.FrameVar) for f in ty.frames_of(t))


def _has_unknown(t: ty.Ty) -> bool:
    if isinstance(t, (ty.OptionalT, ty.Trajectory)):
        return _has_unknown(t.inner)
    if isinstance(t, ty.RecordT):
        return any(_has_unknown(f) for _, f in t.fields)
    return isinstance(t, ty.Unknown)


def _transmissions(agent, elements: list[model.ElementDef]) -> tuple[model.TransmissionDef, ...]:
    """The transmission buffers of the agent's control subsystem, each with its other end as the
    notation names it: ``^T_x c_{j,j'}`` is fed by ``^T_y c_{j',j}`` of c_{j'} in a_{j'}."""
    out = []
    for el in elements:
        for b in el.inputs + el.outputs:
            if b.peer != TRANSMISSION:
                continue
            other = b.symbol.right_sub[-1]
            direction = "y" if b.direction == "input" else "x"
            peer_buffer = Symbol(el.symbol.main, left_sup=(TRANSMISSION,), left_sub=(direction,),
                                 right_sub=(other, agent.number))
            out.append(model.TransmissionDef(el.slot, b, Symbol("a", right_sub=(other,)),
                                             Symbol(el.symbol.main, right_sub=(other,)), peer_buffer,
                                             "_".join([TRANSMISSION, direction, python_part(agent.number)])))
    return tuple(out)


def _instant_text(instant: str | None) -> str:
    return "no instant" if instant is None else f"^{{{instant}}}"


def _write_name(w: tuple[str, str]) -> str:
    return f"{'output buffer' if w[0] == 'output' else 'memory field'} {w[1]}"


__all__ = ["FunctionChecker", "buffer_slot", "function_slot", "Symbol"]
