"""Pass 2, operations written in the spec: ``operation f(x: T) -> R { named values  return e }``.

Lustre's nodes, in the paper's notation: a formula said once and used by several functions. An
operation at the top of a file is pure (its parameters and the constants); one written in an
element also reads that element's input buffers and memory at instant i, as its functions do, so
that a law's constant arguments (gains, bounds, the increment sent before) are not repeated at
each use. It writes nothing and reads no value of instant i+1: the i -> i+1 rules are those of the
function that calls it.

Each body is checked once, against its signature: a frame variable ``?a`` of a parameter is a frame
of its own there, equal to no other, so a body that checks holds for every frame a call binds (the
call is checked as any operation's). At each call the body's expression is the call's value, its
parameters replaced by the arguments (:meth:`OperationChecker.expand`): the generated code computes
it inline, each node still located at its line of the body, and the fusion pass shares it between
the functions of a step as it shares any value written twice.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

from . import model, syntax
from . import spec_types as ty
from .check_declarations import Element, Signature
from .check_expressions import Local, Scope
from .source import Span

if TYPE_CHECKING:
    from .check_functions import FunctionChecker


@dataclass(frozen=True)
class Defined:
    """An operation's body, checked: ``value`` is its result as an expression of its parameters
    (read as ``Ref("local", slot)``, slots in ``params``) and of instant-i values; None when the
    body is in error (reported there: its calls do not report again)."""

    params: tuple[str, ...]
    value: model.IR | None
    memory_reads: frozenset[str]
    #: the values the body names (and those of the operations it calls), each as an expression of
    #: its parameters, with its type (frame variables as in the signature)
    named: tuple[model.StatementDef, ...] = ()


class OperationChecker:
    """The operations written in the spec, for ``chk``: their bodies checked once each, and their
    calls expanded."""

    def __init__(self, chk: FunctionChecker) -> None:
        self.chk = chk
        self.sink = chk.sink
        self._done: dict[tuple[int, str], Defined | None] = {}
        self._active: list[str] = []  # the operations being checked, outermost first: a cycle's trail

    def signature(self, key: str, scope: Scope) -> tuple[Signature | None, Element | None]:
        """The signature ``key`` names where ``scope`` is, and the element whose operation it is
        (None: a top-level one, or not declared)."""
        el = scope.element
        if el is not None and key in el.operation_types:
            return el.operation_types[key], el
        return self.chk.decls.operation_types.get(key), None

    def defined(self, key: str, el: Element | None) -> Defined | None:
        """The checked body of ``key`` (an operation of ``el``, or a top-level one when None); None
        if ``key`` is bound to a library. One in a cycle of operations calling one another is
        reported, and its calls are in error (no value)."""
        op = el.operations[key] if el is not None else self.chk.decls.operations.get(key)
        if op is None or not op.defined:
            return None
        done = (id(el), key)
        if done in self._done:
            return self._done[done]
        if key in self._active:
            trail = self._active[self._active.index(key):] + [key]
            self.sink.report("cycle", op.name.span, f"operation {key} calls itself: {' -> '.join(trail)}",
                             "an operation is expanded where it is called, so it may not call itself")
            return Defined((), None, frozenset())
        self._active.append(key)
        try:
            result = self._done[done] = self._check(key, op, el)
        finally:
            self._active.pop()
        return result

    def _check(self, key: str, op: syntax.OperationDecl, el: Element | None) -> Defined:
        params, result = (el.operation_types if el is not None else self.chk.decls.operation_types)[key]
        scope = Scope(el, ty.Unifier(), in_function=el is not None)
        errors = self.sink.error_count()
        slots = []
        for (name, t), p in zip(params, op.params):
            slot = "p_" + p.name.checked.python_name()
            scope.locals[name] = Local(t, slot, p.name.span)
            slots.append(slot)
        named = Named(op.body)
        for s in op.body:
            st = self._statement(s, scope, key)
            named.take(scope, st)
        assert op.value is not None
        ir, t = self.chk.exprs.expr(op.value, scope)
        self.chk.exprs.expect(t, result, scope, op.value.span, f"the result of {key}")
        named.take(scope, None)
        for name, loc in scope.locals.items():
            if not loc.used:
                what = "parameter" if loc.slot.startswith("p_") else "value"
                self.sink.report("unused-value", loc.span, f"{what} {name} of operation {key} is never used",
                                 "remove it, or use it")
        if self.sink.error_count() != errors:
            return Defined(tuple(slots), None, frozenset(scope.memory_reads))
        env: dict[str, model.IR] = {}  # the body's own values (what its Refs name), as they are reached
        out = []
        for st in named.statements:
            expressed = model.substitute_locals(st.value, env)
            if not st.implied:
                env[st.slot] = expressed
            out.append(dataclasses.replace(st, value=expressed, type=scope.unifier.apply(st.type), implied=True))
        return Defined(tuple(slots), model.substitute_locals(ir, env), frozenset(scope.memory_reads), tuple(out))

    def _statement(self, st: syntax.Statement, scope: Scope, key: str) -> model.StatementDef | None:
        tgt = st.target
        ir, t = self.chk.exprs.expr(st.value, scope)
        if tgt.sym.symbol is None:
            return self.chk.local_value(st, ir, t, scope)  # (reports the malformed symbol)
        name = tgt.sym.key()
        el = scope.element
        writes = tgt.field is not None or tgt.instant is not None or el is not None and (
            name in el.buffers or el.memory is not None and name == el.memory.name.key())
        if writes:
            self.sink.report("operation", tgt.sym.span, f"operation {key} writes {tgt.sym.text}: an operation "
                             "computes a value, and the function that calls it writes it",
                             "name a value here (x = ...) and return what the caller writes")
            return None
        return self.chk.local_value(st, ir, t, scope)

    def implied(self, defined: Defined, args: list[model.IR], frames) -> list[model.StatementDef]:
        """The values the called body names, for the call's arguments, their frames those the call
        binds (``frames``: a signature's type -> the call's): named values of the calling function."""
        given = dict(zip(defined.params, args))
        return [dataclasses.replace(st, value=model.substitute_locals(st.value, given), type=frames(st.type))
                for st in defined.named]

    def expand(self, defined: Defined, args: list[model.IR], lifted: list[int], span: Span) -> model.IR:
        """A call's value: the body's with the arguments for its parameters. An argument that may
        be none where the parameter may not (``lifted``) makes the call none when it is, as a
        library operation's call is: the body is then evaluated only when none of them is (a
        conditional, at the line of the body's result; a body of several lines is then computed
        on that one line, its parts located there)."""
        if defined.value is None:
            return model.Lit("None", span=span)
        value = model.substitute_locals(defined.value, dict(zip(defined.params, args)))
        tests = [model.Op("rt.is_none", (args[i],), span=args[i].span) for i in lifted]
        if not tests:
            return value
        condition = tests[0]
        for test in tests[1:]:
            condition = model.Op("rt.or", (condition, test), span=span)
        # located at the body's result, as the expansion is: a branch is one expression of one line
        value = _on_line(value, value.span)
        return model.Conditional(condition, model.Lit("None", span=value.span), value, span=value.span)


def _on_line(ir: model.IR, span: Span) -> model.IR:
    """``ir`` with every computation on ``span``'s line: a part of a body of several lines
    (``d = translation_norm(p)`` before ``return 2 * d``) is computed, in a branch, on the line of
    the body's result, and located there (generated comments, runtime errors, ``??`` counts)."""
    if isinstance(ir, (model.Ref, model.Lit, model.PeriodSeconds)):
        return ir
    out = model.with_children(ir, [_on_line(c, span) for c in model.children(ir)])
    return out if out.span.line == span.line else dataclasses.replace(out, span=span)


class Named:
    """The values a function or an operation's body names, in order: its own, and before each the
    values of the operations its value calls (``Scope.implied``); one of those is left out when
    its Python name is one the body names itself, or one taken already (the same operation
    called twice: its first call's)."""

    def __init__(self, body: tuple[syntax.Statement, ...]) -> None:
        self.statements: list[model.StatementDef] = []
        self._taken = {"v_" + st.target.sym.checked.python_name() for st in body
                       if st.target.sym.symbol is not None and st.target.field is None and st.target.instant is None}

    def take(self, scope: Scope, own: model.StatementDef | None) -> None:
        for st in scope.implied:
            if st.slot not in self._taken:
                self._taken.add(st.slot)
                self.statements.append(st)
        scope.implied.clear()
        if own is not None:
            self.statements.append(own)
