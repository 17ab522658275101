"""Pass 2, expressions: types every expression (frames of transformations included) and lowers
it to the model's IR, each node with its own source location. The statements that use the
expressions, and the rules of transition functions and behaviours, are checked in
check_functions.py: the split of mypy's checkexpr.py from its checker.py."""
from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from . import model, syntax
from . import spec_types as ty
from .check_declarations import Element
from .source import Span
from .symbols import malformed_reason

if TYPE_CHECKING:
    from .check_functions import FunctionChecker


def as_real(ir: model.IR, want: ty.Ty) -> model.IR:
    """``ir`` where a real is due (``want``: the default of a real ``??``, a branch of a real
    conditional, the value of a real buffer or memory field), its int literals -- itself, the
    branches of a conditional, the operands of a ``??`` -- the reals they denote: the Python target
    would otherwise compute the int (``q ?? 2`` giving 2, not 2.0), and the C++ target, whose real
    is a double, would disagree with it in type."""
    w = ty.strip_optional(want)[0]
    if not (w == ty.REAL or isinstance(w, ty.Coordinate)):
        return ir
    if isinstance(ir, model.Lit):
        try:
            return model.Lit(repr(float(int(ir.python))), span=ir.span)
        except ValueError:  # (a real, true, false, none)
            return ir
    if isinstance(ir, model.Conditional):
        return model.Conditional(ir.condition, as_real(ir.then, want), as_real(ir.otherwise, want), span=ir.span)
    if isinstance(ir, model.Coalesce):
        return dataclasses.replace(ir, value=as_real(ir.value, want), default=as_real(ir.default, want))
    return ir


@dataclass
class Local:
    type: ty.Ty
    slot: str
    span: Span
    used: bool = False


@dataclass
class Scope:
    element: Element | None
    unifier: ty.Unifier
    destination: str | None = None  # for function bodies: the b of ^{a,b}f
    locals: dict[str, Local] = field(default_factory=dict)
    local_slots: dict[str, str] = field(default_factory=dict)  # Python name -> value, as written
    memory_reads: set[str] = field(default_factory=set)
    writes: dict[tuple[str, str], Span] = field(default_factory=dict)
    in_function: bool = False
    #: an invariant's expression: it also reads the outputs and memory the step wrote, at ^{i+1}
    step_after: bool = False
    #: a function body: the function (its slot), which may read at ^{i+1} what a function of its
    #: index declared before it writes (FunctionChecker.written_value)
    function: str | None = None
    #: the type of the value each output and memory field of the function is written (its writes')
    write_types: dict[tuple[str, str], ty.Ty] = field(default_factory=dict)
    #: the values the operations called so far name (check_operations.py), not yet taken
    implied: list[model.StatementDef] = field(default_factory=list)

    @property
    def owner(self) -> Element:
        """The element whose function or memory this is (constants have none)."""
        if self.element is None:
            raise AssertionError("an element's scope without an element")
        return self.element


#: "did you mean" suggestions per file (see ExpressionChecker.near)
MAX_SUGGESTIONS = 20


class _MemoryValue:
    """Marker IR for ``^e e_{1,1}^i`` (``next``: ``^e e_{1,1}^{i+1}``, in an invariant) before its
    ``.field``."""

    def __init__(self, next: bool = False, written: str = "") -> None:
        self.next = next
        self.written = written  # ^c c_1^{i+1} in a function (the memory's name): a field another writes


class ExpressionChecker:
    """Types and lowers expressions for ``chk``, the checker of the statements they are part of:
    it knows the current element's buffer slots and memory fields, and the spec's constants."""

    def __init__(self, chk: FunctionChecker) -> None:
        self.chk = chk
        self.sink = chk.sink
        self.decls = chk.decls
        self._suggestions = 0

    def near(self, key: str, candidates) -> str | None:
        """A declared name like ``key``, for "did you mean": for the first MAX_SUGGESTIONS misses of
        a file only, as each compares with every candidate and a file may hold thousands of misses."""
        if self._suggestions >= MAX_SUGGESTIONS:
            return None
        self._suggestions += 1
        return next((k for k in candidates if _similar(k, key)), None)

    def expect(self, actual: ty.Ty, expected: ty.Ty, scope: Scope, span: Span, what: str) -> None:
        if not scope.unifier.unify(actual, expected):
            self.mismatch(actual, expected, scope, span, what)

    def mismatch(self, actual, expected, scope, span, what) -> None:
        a, e = scope.unifier.apply(actual), scope.unifier.apply(expected)
        ai, ei = ty.strip_optional(a)[0], ty.strip_optional(e)[0]
        if isinstance(a, ty.OptionalT) and not isinstance(e, ty.OptionalT) and \
                scope.unifier.unify(ai, e):
            self.sink.report("type", span, f"{what} has type {e} but the value may be none ({a})",
                             "give a default with `?? value`, or declare the target optional[...]")
        elif isinstance(ai, ty.FRAMED) and type(ai) is type(ei):
            self.sink.report("frame", span, f"{what} is {e} but the value is {a}",
                             _frame_hint(ai, ei))
        elif isinstance(ai, ty.Coordinate) and ei in (ty.REAL, ty.INT):
            self.sink.report("frame", span, f"{what} is {e} but the value is a coordinate of frame "
                             f"{scope.unifier.resolve(ai.reference)} ({a})",
                             f"declare it {ai} (a component keeps its frame), or take a frame-invariant number: "
                             "a norm, a dot product")
        else:
            self.sink.report("type", span, f"{what} has type {e}, got {a}")

    def boolean(self, e: syntax.Expr, scope: Scope, code: str, what: str, optional_hint: str) -> model.IR | None:
        """A condition (a task's guard, an invariant): ``e`` lowered, or None when it is in error
        or not bool (reported under ``code``; ``optional_hint`` when it is an optional value)."""
        errors = self.sink.error_count()
        ir, t = self.expr(e, scope)
        t = scope.unifier.apply(t)
        if self.sink.error_count() != errors or isinstance(t, ty.Unknown):
            return None
        if t != ty.BOOL:
            hint = optional_hint if isinstance(t, ty.OptionalT) else "compare it: <, <=, >, >=, ==, !="
            self.sink.report(code, e.span, f"{what} must be bool, got {t}", hint)
            return None
        return ir

    def expr(self, e: syntax.Expr, scope: Scope) -> tuple[model.IR, ty.Ty]:
        ir, t = self._expr(e, scope)
        if isinstance(ir, _MemoryValue):
            memory = scope.element.memory.name.key() if scope.element and scope.element.memory else "^x x_{...}"
            self.sink.report("type", e.span, "memory is read field by field", f"write {memory}^i.<field>")
            return model.Lit("None", span=e.span), ty.Unknown()
        return ir, t

    def _expr(self, e: syntax.Expr, scope: Scope):
        u = scope.unifier
        if isinstance(e, syntax.Number):
            return model.Lit(e.text if not e.is_integer else str(int(e.text)), span=e.span), (ty.INT if e.is_integer else ty.REAL)
        if isinstance(e, syntax.String):
            return model.Lit(repr(e.value), span=e.span), ty.STRING
        if isinstance(e, syntax.Constant):
            if e.name == "none":
                return model.Lit("None", span=e.span), ty.NONE
            if e.name in ("true", "false"):
                return model.Lit("True" if e.name == "true" else "False", span=e.span), ty.BOOL
            if e.name == "now":
                if not scope.in_function:
                    self.sink.report("time", e.span, "`now` is the time of a step: initial values and constants "
                                     "are computed before the first one", "read it in a function or a condition")
                    return model.Lit("None", span=e.span), ty.Unknown()
                return model.Op("ctx.now", (), span=e.span), ty.REAL
            if scope.element is None:
                self.sink.report("undefined", e.span, "`period` is the period of an element; constants have none")
                return model.Lit("None", span=e.span), ty.Unknown()
            return model.PeriodSeconds(span=e.span), ty.REAL
        if isinstance(e, syntax.Name):
            return self._name(e, scope)
        if isinstance(e, syntax.Member):
            return self._member(e, scope)
        if isinstance(e, syntax.ListExpr):
            return self._list(e, scope)
        if isinstance(e, syntax.Call):
            return self._call(e, scope)
        if isinstance(e, syntax.FrameLiteral):
            return self._frame_literal(e, scope)
        if isinstance(e, syntax.Inverse):
            ir, t = self.expr(e.operand, scope)
            inner, opt = ty.strip_optional(u.apply(t))
            if isinstance(inner, ty.Transform):
                res: ty.Ty = ty.Transform(inner.frame, inner.reference)
            elif isinstance(inner, ty.Unknown):
                res = inner
            elif isinstance(inner, ty.Position):
                self.sink.report("frame", e.span, f"{inner} is a position with undetermined orientation: it has no "
                                 "inverse", "make it a pose first, e.g. aligned(...), or transform it with T * P")
                return model.Lit("None", span=e.span), ty.Unknown()
            else:
                self.sink.report("type", e.span, f"only transformations T[A <- B] have an inverse, got {inner}")
                return model.Lit("None", span=e.span), ty.Unknown()
            return model.Op("rt.inverse", (ir,), (0,) if opt else (), span=e.span), (ty.OptionalT(res) if opt else res)
        if isinstance(e, syntax.Neg):
            if isinstance(e.operand, syntax.Number):
                lit, t = self._expr(e.operand, scope)
                return model.Lit("-" + lit.python, span=e.span), t
            ir, t = self.expr(e.operand, scope)
            inner, opt = ty.strip_optional(u.apply(t))
            if isinstance(inner, ty.Unknown):
                return model.Lit("None", span=e.span), inner
            if not (_numeric(inner) or isinstance(inner, ty.FreeVector)):
                self.sink.report("frame" if isinstance(inner, ty.Position) else "type", e.span,
                                 f"cannot negate {inner}",
                                 "a position is a point, not a displacement: P - P is the V[A] between two points"
                                 if isinstance(inner, ty.Position) else "")
                return model.Lit("None", span=e.span), ty.Unknown()
            return model.Op("rt.neg", (ir,), (0,) if opt else (), span=e.span), t
        if isinstance(e, syntax.Binary):
            if e.op in ("and", "or"):
                return self._logical(e, scope)
            if e.op in _COMPARISONS:
                return self._comparison(e, scope)
            return self._binary(e, scope)
        if isinstance(e, syntax.Conditional):
            return self._conditional(e, scope)
        if isinstance(e, syntax.Not):
            ir, t = self.expr(e.operand, scope)
            if not self._is_bool(t, scope, e.operand.span, "the operand of not"):
                return model.Lit("None", span=e.span), ty.Unknown()
            return model.Op("rt.not", (ir,), span=e.span), ty.BOOL
        if isinstance(e, syntax.IsNone):
            ir, t = self.expr(e.operand, scope)
            t = u.apply(t)
            if not isinstance(t, (ty.OptionalT, ty.Unknown)):
                self.sink.report("type", e.operand.span, f"{t} is never none, so `is none` is always "
                                 f"{'false' if not e.negated else 'true'}", "only optional[...] values may be none")
                return model.Lit("None", span=e.span), ty.Unknown()
            test = model.Op("rt.is_none", (ir,), span=e.span)
            return (model.Op("rt.not", (test,), span=e.span) if e.negated else test), ty.BOOL
        raise AssertionError(e)

    def _is_bool(self, t: ty.Ty, scope: Scope, span: Span, what: str) -> bool:
        t = scope.unifier.apply(t)
        if isinstance(t, ty.Unknown):
            return False
        if t != ty.BOOL:
            hint = "test it first: `x is not none and ...`, or give a default with ??" \
                if isinstance(t, ty.OptionalT) else "compare it: <, <=, >, >=, ==, !="
            self.sink.report("type", span, f"{what} must be bool, got {t}", hint)
            return False
        return True

    def _conditional(self, e: syntax.Conditional, scope: Scope):
        """``if c then a else b``: c a bool (never none: test it first, or give it a default), the
        branches of one type; one optional (or ``none``) makes the result optional, a plain number
        with a coordinate real[A] is a real[A], an int with a real a real."""
        u = scope.unifier
        cir, ct = self.expr(e.condition, scope)
        air, at = self.expr(e.then, scope)
        bir, bt = self.expr(e.otherwise, scope)
        ok = self._is_bool(ct, scope, e.condition.span, "the condition of if")
        at, bt = u.apply(at), u.apply(bt)
        if not ok or isinstance(at, ty.Unknown) or isinstance(bt, ty.Unknown):
            return model.Lit("None", span=e.span), ty.Unknown()
        (ai, ao), (bi, bo) = ty.strip_optional(at), ty.strip_optional(bt)
        if isinstance(ai, ty.Unknown) or isinstance(bi, ty.Unknown):  # a `none` branch: the other's, optional
            result: ty.Ty = bi if isinstance(ai, ty.Unknown) else ai
        elif u.unify(bi, ai):
            result = u.apply(ai)
        elif u.unify(ai, bi):
            result = u.apply(bi)
        else:
            self.mismatch(bt, at, scope, e.otherwise.span, "the else branch (the then branch's type)")
            return model.Lit("None", span=e.span), ty.Unknown()
        air, bir = as_real(air, result), as_real(bir, result)
        if ao or bo:
            result = ty.OptionalT(result)
        return model.Conditional(cir, air, bir, span=e.span), result

    def _logical(self, e: syntax.Binary, scope: Scope):
        lir, lt = self.expr(e.left, scope)
        rir, rt = self.expr(e.right, scope)
        ok = self._is_bool(lt, scope, e.left.span, f"the left side of {e.op}")
        if not self._is_bool(rt, scope, e.right.span, f"the right side of {e.op}") or not ok:
            return model.Lit("None", span=e.span), ty.Unknown()
        return model.Op("rt." + e.op, (lir, rir), span=e.span), ty.BOOL

    def _comparison(self, e: syntax.Binary, scope: Scope):
        u = scope.unifier
        lir, lt = self.expr(e.left, scope)
        rir, rt = self.expr(e.right, scope)
        lt, rt = u.apply(lt), u.apply(rt)
        if isinstance(lt, ty.Unknown) or isinstance(rt, ty.Unknown):
            return model.Lit("None", span=e.span), ty.Unknown()
        scalars = _number(lt) and _number(rt)
        if scalars and self._coordinate_frame(e, lt, rt, u, "compare") is None:
            return model.Lit("None", span=e.span), ty.Unknown()
        bools = lt == rt == ty.BOOL and e.op in ("==", "!=")
        if not (scalars or bools):
            hint = "test it first with `is none`, or give a default with ??" \
                if isinstance(lt, ty.OptionalT) or isinstance(rt, ty.OptionalT) else \
                "comparisons are of numbers (int, real), or == and != of bools; take a norm of a position " \
                "or transformation first"
            self.sink.report("type", e.span, f"cannot compare {lt} {e.op} {rt}", hint)
            return model.Lit("None", span=e.span), ty.Unknown()
        return model.Op(_COMPARISONS[e.op], (lir, rir), span=e.span), ty.BOOL

    def _name(self, e: syntax.Name, scope: Scope):
        if e.sym.symbol is None:
            self.sink.report("symbol", e.span, f"malformed symbol `{e.sym.text}`", malformed_reason(e.sym.text))
            return model.Lit("None", span=e.span), ty.Unknown()
        key = e.sym.key()
        el = scope.element
        if key in scope.locals:
            loc = scope.locals[key]
            loc.used = True
            if e.instant is not None:
                self.sink.report("instant", e.span, f"{key} is a value computed in this step; only buffers and "
                                 "memory have instants", f"write {key} without ^{{{e.instant}}}")
            return model.Ref("local", loc.slot, span=e.span), loc.type
        if el is not None and scope.in_function:
            if key in el.buffers:
                b = el.buffers[key]
                if b.direction == "output" and scope.step_after:
                    if e.instant != "i+1":
                        self.sink.report("instant", e.span, f"output buffer {key} has a value at instant i+1 only: "
                                         "an invariant reads what the step wrote", f"write {key}^{{i+1}}")
                    return model.Ref("output", self.chk.buffer_slots[key], span=e.span), el.buffer_types[key]
                if b.direction == "output" and scope.function is not None and e.instant == "i+1":
                    return self.chk.written_value(("output", self.chk.buffer_slots[key]), f"{key}^{{i+1}}", e.span, scope)
                if b.direction == "output":
                    self.sink.report("read-output", e.span, f"{key} is an output buffer: functions do not read it",
                                     "read the element's input buffers (left subscript x) and memory")
                    return model.Lit("None", span=e.span), ty.Unknown()
                self._check_read_instant(e, key)
                return model.Ref("input", self.chk.buffer_slots[key], span=e.span), el.buffer_types[key]
            if el.memory is not None and key == el.memory.name.key():
                if scope.step_after and e.instant == "i+1":
                    return _MemoryValue(next=True), ty.Unknown()
                if scope.function is not None and e.instant == "i+1":
                    return _MemoryValue(written=key), ty.Unknown()
                self._check_read_instant(e, key)
                return _MemoryValue(), ty.Unknown()
            other = self.chk.foreign(key, el)
            if other is not None:
                self.sink.report("foreign-buffer", e.span, f"{key} belongs to {other}, not {el.symbol}",
                                 f"{el.symbol} may read only its own input buffers and memory")
                return model.Lit("None", span=e.span), ty.Unknown()
        if key in self.decls.constants:
            t = self.chk.constant_type(key)
            return model.Ref("constant", "k_" + e.sym.checked.python_name(), span=e.span), t
        hint = ""
        if el is not None and not scope.in_function and (key in el.buffers or
                                                         (el.memory and key == el.memory.name.key())):
            hint = "initial values are computed before the first step: use constants and literals"
        elif scope.in_function and el is not None:
            near = self.near(key, list(scope.locals) + list(el.buffers))
            hint = f"did you mean {near}?" if near else "values must be defined before they are used"
        self.sink.report("undefined", e.span, f"{key} is not defined", hint)
        return model.Lit("None", span=e.span), ty.Unknown()

    def _check_read_instant(self, e: syntax.Name, key: str) -> None:
        if e.instant in (None, "i"):
            return
        if e.instant == "i+1":
            self.sink.report("instant", e.span, f"{key}^{{i+1}} is read in the step that computes it",
                             "functions compute instant i+1 from the buffers and memory at instant i: read "
                             f"{key}^i")
        else:
            self.sink.report("instant", e.span, f"unknown instant ^{{{e.instant}}} on {key}",
                             "buffers and memory are read at ^i (the default) and written at ^{i+1}")

    def _member(self, e: syntax.Member, scope: Scope):
        obj, t = self._expr(e.obj, scope)
        if e.field.symbol is None:
            self.sink.report("symbol", e.field.span, f"malformed symbol `{e.field.text}`",
                             malformed_reason(e.field.text))
            return model.Lit("None", span=e.span), ty.Unknown()
        fk = e.field.key()
        if isinstance(obj, _MemoryValue):
            entry = self.chk.memory_fields.get(fk)
            if entry is None:
                self.sink.report("undefined", e.field.span, f"memory of {scope.owner.symbol} has no field {fk}",
                                 f"fields: {', '.join(self.chk.memory_fields) or 'none'}")
                return model.Lit("None", span=e.span), ty.Unknown()
            scope.memory_reads.add(fk)
            if obj.written:
                return self.chk.written_value(("memory", entry[1]), f"{obj.written}^{{i+1}}.{fk}", e.span, scope)
            return model.Ref("next_memory" if obj.next else "memory", entry[1], span=e.span), entry[0]
        inner, opt = ty.strip_optional(scope.unifier.apply(t))
        if isinstance(inner, ty.Unknown):
            return model.Lit("None", span=e.span), inner
        if isinstance(inner, (ty.Position, ty.FreeVector)) and fk in _COMPONENTS:
            read = model.Op("rt.component", (obj, model.Lit(str(_COMPONENTS[fk]), span=e.field.span)),
                            (0,) if opt else (), span=e.span)
            component = ty.Coordinate(scope.unifier.resolve(inner.reference))
            return read, (ty.OptionalT(component) if opt else component)
        if not isinstance(inner, ty.RecordT):
            hint = "a position or free vector has components .x, .y, .z" \
                if isinstance(inner, (ty.Position, ty.FreeVector)) else ""
            self.sink.report("type", e.field.span, f"{inner} has no fields (reading .{fk})", hint)
            return model.Lit("None", span=e.span), ty.Unknown()
        ft = inner.field(fk)
        if ft is None:
            self.sink.report("undefined", e.field.span, f"{inner} has no field {fk}",
                             f"fields: {', '.join(k for k, _ in inner.fields)}")
            return model.Lit("None", span=e.span), ty.Unknown()
        return model.Field(obj, fk, opt, span=e.span), (ty.OptionalT(ft) if opt and not isinstance(ft, ty.OptionalT) else ft)

    def _list(self, e: syntax.ListExpr, scope: Scope):
        if not e.items:
            self.sink.report("type", e.span, "an empty list has no type")
            return model.Lit("None", span=e.span), ty.Unknown()
        parts = [self.expr(x, scope) for x in e.items]
        types = [scope.unifier.apply(t) for _, t in parts]
        coordinate = next((x for x, t in zip(e.items, types) if isinstance(t, ty.Coordinate)), None)
        if coordinate is not None:
            self.sink.report("frame-cast", coordinate.span,
                             f"a list of numbers is an untyped vector: the coordinate {types[e.items.index(coordinate)]} "
                             "would lose its frame in it",
                             "keep the value itself (P, V), or its frame-invariant numbers (a norm, a dot product)")
            return model.Lit("None", span=e.span), ty.Unknown()
        if all(t in (ty.INT, ty.REAL) for t in types):
            return model.ListLit(tuple(ir for ir, _ in parts), "vector", span=e.span), ty.Array("vector", (len(parts),))
        first = types[0]
        if isinstance(first, ty.Transform):
            for (_, t), item in zip(parts, e.items):
                self.expect(t, first, scope, item.span, "trajectory waypoint")
            return model.ListLit(tuple(ir for ir, _ in parts), "trajectory", span=e.span), ty.Trajectory(first)
        if any(isinstance(t, ty.Unknown) for t in types):
            return model.Lit("None", span=e.span), ty.Unknown()
        self.sink.report("type", e.span, f"a list is a vector of numbers or a trajectory of poses, got {first}")
        return model.Lit("None", span=e.span), ty.Unknown()

    def _call(self, e: syntax.Call, scope: Scope):
        if e.function.symbol is None:
            self.sink.report("symbol", e.function.span, f"malformed symbol `{e.function.text}`",
                             malformed_reason(e.function.text))
            return model.Lit("None", span=e.span), ty.Unknown()
        key = e.function.key()
        if key in TIME_BUILTINS:
            return self._time(e, key, scope)
        signature, owner = self.chk.operations.signature(key, scope)
        if signature is not None and owner is not None and not scope.in_function:
            self.sink.report("operation", e.function.span, f"operation {key} of {owner.symbol} reads its values at "
                             "instant i: initial values are computed before the first step",
                             "use constants and literals here, or an operation declared at the top of the file")
            return model.Lit("None", span=e.span), ty.Unknown()
        if signature is None:
            candidates = list(self.decls.operation_types) + list(scope.element.operation_types if scope.element else ())
            near = self.near(key, candidates)
            self.sink.report("undefined", e.function.span, f"operation {key} is not declared",
                             f"did you mean {near}?" if near else
                             "declare it: operation name(param: type, ...) -> type = library.function")
            for a in e.args:
                self.expr(a, scope)
            return model.Lit("None", span=e.span), ty.Unknown()
        params, result = signature
        if len(params) != len(e.args):
            self.sink.report("call", e.span, f"{key} takes {len(params)} argument(s), got {len(e.args)}",
                             f"{key}({', '.join(f'{n}: {t}' for n, t in params)})")
            for a in e.args:
                self.expr(a, scope)
            return model.Lit("None", span=e.span), ty.Unknown()
        if key in self.decls.literal_constructors:
            for arg in e.args:
                if not self._written_number(arg, scope):
                    self.sink.report(
                        "frame-cast", arg.span,
                        f"{key} makes {result} from numbers alone, so its arguments must be numbers written "
                        "in the spec (literals, constants)",
                        "its frames are named where it is used; coordinates computed from values (a "
                        "component .x of another frame's position) would be relabelled: transform the value "
                        "instead (T * P, T * V)")
        frames: dict = {}
        u = scope.unifier
        args, lifted = [], []
        arg_types = []
        coordinates: list[tuple[syntax.Expr, ty.Coordinate]] = []
        for i, ((pname, ptype), arg) in enumerate(zip(params, e.args)):
            ir, at = self.expr(arg, scope)
            args.append(ir)
            arg_types.append(at)
            expected = ty.instantiate(ptype, u, frames)
            actual = u.apply(at)
            if isinstance(actual, ty.OptionalT) and not isinstance(expected, ty.OptionalT) and \
                    not isinstance(actual.inner, ty.Unknown):
                lifted.append(i)
                actual = actual.inner
            if isinstance(ty.strip_optional(actual)[0], ty.Coordinate) and \
                    ty.strip_optional(u.apply(expected))[0] == ty.REAL:
                coordinates.append((arg, ty.strip_optional(actual)[0]))  # type: ignore[arg-type]
                actual = ty.OptionalT(ty.REAL) if isinstance(actual, ty.OptionalT) else ty.REAL
            if not u.unify(actual, expected):
                got, want = u.apply(actual), u.apply(expected)
                code = "frame" if isinstance(got, ty.FRAMED) and type(got) is type(want) else "call"
                self.sink.report(code, arg.span, f"argument {pname} of {key} must be {want}, got {got}",
                                 _frame_hint(got, want) if code == "frame" else
                                 f"{key}({', '.join(f'{n}: {t}' for n, t in params)})")
        rt = u.apply(ty.instantiate(result, u, frames))
        if lifted and not isinstance(rt, ty.OptionalT):
            rt = ty.OptionalT(rt)
        if any(isinstance(u.apply(t), ty.Unknown) for t in arg_types):
            rt = ty.Unknown()  # an argument is in error (reported): do not cascade from a made-up result
        op = owner.operations[key] if owner is not None else self.decls.operations[key]
        if coordinates and not isinstance(rt, ty.Unknown) and key not in self.decls.literal_constructors:
            rt = self._coordinate_result(key, op.unchecked is not None, coordinates, rt, u)
        defined = self.chk.operations.defined(key, owner)
        if defined is not None:
            scope.implied += self.chk.operations.implied(defined, args, lambda t: u.apply(ty.instantiate(t, u, frames)))
            return self.chk.operations.expand(defined, args, lifted, e.span), rt
        return model.Op("op_" + op.name.checked.python_name(), tuple(args), tuple(lifted), span=e.span), rt

    def _coordinate_result(self, key: str, unchecked: bool, coordinates: list[tuple[syntax.Expr, ty.Coordinate]],
                           rt: ty.Ty, u: ty.Unifier) -> ty.Ty:
        """An operation given coordinates for its real parameters: a real result is a coordinate
        of their frame (they must share one); a frame-typed result made from them needs
        ``unchecked``, as a signature that concretises a frame does."""
        (first_arg, first), frame = coordinates[0], coordinates[0][1].reference
        for arg, c in coordinates[1:]:
            if not u.unify_frames(frame, c.reference):
                self.sink.report("frame", arg.span, f"{key} is given coordinates of two frames, "
                                 f"{u.resolve(frame)} and {u.resolve(c.reference)}",
                                 "transform the values into one frame before taking their components")
                return ty.Unknown()
        inner, opt = ty.strip_optional(rt)
        if inner == ty.REAL:
            coordinate = ty.Coordinate(u.resolve(frame))
            return ty.OptionalT(coordinate) if opt else coordinate
        if ty.frames_of(inner) and not unchecked:
            self.sink.report("frame-cast", first_arg.span,
                             f"{key} would make {inner} from a coordinate of frame {u.resolve(first.reference)}",
                             "a component keeps its frame; give the operation the value itself (P, V), or "
                             "declare it unchecked \"why\" if its frames are right")
            return ty.Unknown()
        return rt

    def _binary(self, e: syntax.Binary, scope: Scope):
        u = scope.unifier
        lir, lt = self.expr(e.left, scope)
        rir, rt = self.expr(e.right, scope)
        lt, rt = u.apply(lt), u.apply(rt)
        if e.op == "??":
            if not isinstance(lt, ty.OptionalT):
                if not isinstance(lt, ty.Unknown):
                    self.sink.report("type", e.left.span, f"the left side of ?? is {lt}, which is never none",
                                     "`a ?? b` gives b when a is none; a must be optional[...]")
                return lir, lt
            if isinstance(rt, ty.OptionalT):  # a ?? b with b optional too: an optional, none if both are
                if not u.unify(rt.inner, lt.inner):
                    self.mismatch(rt, lt, scope, e.right.span, "the default of ??")
                return model.Coalesce(lir, rir, span=e.span), u.apply(rt)
            if not u.unify(rt, lt.inner):
                self.mismatch(rt, lt.inner, scope, e.right.span, "the default of ??")
            return model.Coalesce(lir, as_real(rir, u.apply(lt.inner)), span=e.span), u.apply(lt.inner)
        (li, lo), (ri, ro) = ty.strip_optional(lt), ty.strip_optional(rt)
        lifted = tuple(i for i, o in ((0, lo), (1, ro)) if o)
        if isinstance(li, ty.Unknown) or isinstance(ri, ty.Unknown):
            return model.Lit("None", span=e.span), ty.Unknown()

        def wrap(t: ty.Ty) -> ty.Ty:
            return ty.OptionalT(t) if lifted else t

        if isinstance(li, (ty.Position, ty.FreeVector)) or isinstance(ri, (ty.Position, ty.FreeVector)):
            algebra = self._point_algebra(e, li, ri, u)
            if algebra is None:
                return model.Lit("None", span=e.span), ty.Unknown()
            fn, res = algebra
            return model.Op(fn, (lir, rir), lifted, span=e.span), wrap(res)
        if e.op == "*" and isinstance(li, ty.Transform) and isinstance(ri, (ty.Transform, ty.Position)):
            if not u.unify_frames(li.frame, ri.reference):
                self.sink.report("frame", e.span,
                                 f"cannot compose {li} with {ri}: inner frames {u.resolve(li.frame)} and "
                                 f"{u.resolve(ri.reference)} differ",
                                 "T[A <- B] * T[B <- C] = T[A <- C]; maybe one side needs ^{-1}")
                return model.Lit("None", span=e.span), ty.Unknown()
            res = type(ri)(u.resolve(li.reference), u.resolve(ri.frame))
            fn = "rt.compose" if isinstance(ri, ty.Transform) else "rt.transform_point"
            return model.Op(fn, (lir, rir), lifted, span=e.span), wrap(res)
        if e.op == "*" and (isinstance(li, ty.Position) or isinstance(ri, ty.Position) or
                            isinstance(li, ty.Transform) or isinstance(ri, ty.Transform)):
            self.sink.report("frame" if isinstance(li, ty.Position) else "type", e.span,
                             f"cannot compose {li} with {ri}",
                             "a position P[A <- B] has no orientation: transform it (T[X <- A] * P[A <- B])"
                             if isinstance(li, ty.Position) else "T * T and T * P are the compositions")
            return model.Lit("None", span=e.span), ty.Unknown()
        if isinstance(li, ty.Coordinate) or isinstance(ri, ty.Coordinate):
            return self._coordinate_arithmetic(e, li, ri, lir, rir, lifted, u)
        if _numeric(li) and _numeric(ri):
            arith = _arith_type(e.op, li, ri)
            if arith is None:
                self.sink.report("type", e.span, f"cannot apply {e.op} to {li} and {ri}")
                return model.Lit("None", span=e.span), ty.Unknown()
            fn = {"*": "rt.mul", "/": "rt.div", "+": "rt.add", "-": "rt.sub"}[e.op]
            return model.Op(fn, (lir, rir), lifted, span=e.span), wrap(arith)
        self.sink.report("type", e.span, f"cannot apply {e.op} to {li} and {ri}")
        return model.Lit("None", span=e.span), ty.Unknown()

    def _coordinate_arithmetic(self, e: syntax.Binary, li: ty.Ty, ri: ty.Ty, lir: model.IR, rir: model.IR,
                               lifted: tuple[int, ...], u: ty.Unifier):
        """``+ - * /`` with a coordinate ``real[A]`` on a side (no vector: _point_algebra has those):
        with a number or a coordinate of A, a coordinate of A; never an untyped array."""
        if not (_number(li) and _number(ri)):
            self.sink.report("frame-cast", e.span, f"cannot apply {e.op} to {li} and {ri}: an untyped array would "
                             "carry a coordinate without its frame",
                             "keep the value itself (P, V), or its frame-invariant numbers (a norm, a dot product)")
            return model.Lit("None", span=e.span), ty.Unknown()
        coordinate = self._coordinate_frame(e, li, ri, u, {"+": "add", "-": "subtract", "*": "multiply",
                                                           "/": "divide"}[e.op])
        if coordinate is None:
            return model.Lit("None", span=e.span), ty.Unknown()
        fn = {"*": "rt.mul", "/": "rt.div", "+": "rt.add", "-": "rt.sub"}[e.op]
        return model.Op(fn, (lir, rir), lifted, span=e.span), (ty.OptionalT(coordinate) if lifted else coordinate)

    def _coordinate_frame(self, e: syntax.Binary, li: ty.Ty, ri: ty.Ty, u: ty.Unifier,
                          what: str) -> ty.Ty | None:
        """The frame two numbers share, as the type of their combination: a coordinate of A with a
        plain number or another coordinate of A is real[A]; two plain numbers, real (unused);
        coordinates of two frames do not mix (reported, None)."""
        frames = [t.reference for t in (li, ri) if isinstance(t, ty.Coordinate)]
        if len(frames) == 2 and not u.unify_frames(frames[0], frames[1]):
            self.sink.report("frame", e.span, f"cannot {what} {li} and {ri}: coordinates of different frames, "
                             f"{u.resolve(frames[0])} and {u.resolve(frames[1])}",
                             "transform one value into the other's frame (T * P, T * V) before taking components")
            return None
        return ty.Coordinate(u.resolve(frames[0])) if frames else ty.REAL

    def _time(self, e: syntax.Call, key: str, scope: Scope):
        """``new(x)``, ``age(x)``, ``origin(x)``, ``at(x, t)`` of an input buffer ``x`` of the element:
        what the runtime knows of the value x holds at instant i (see docs/language.md, "Time")."""
        arity = 2 if key == "at" else 1
        if len(e.args) != arity:
            self.sink.report("call", e.span, f"{key} takes {arity} argument(s), got {len(e.args)}",
                             TIME_BUILTINS[key])
            for a in e.args:
                self.expr(a, scope)
            return model.Lit("None", span=e.span), ty.Unknown()
        el = scope.element
        arg = e.args[0]
        if el is None or not scope.in_function:
            self.sink.report("time", e.span, f"{key}(...) is about the values of a step: initial values and "
                             "constants are computed before the first one", "use it in a function or a condition")
            return model.Lit("None", span=e.span), ty.Unknown()
        name = arg.sym.key() if isinstance(arg, syntax.Name) else ""
        if isinstance(arg, syntax.Name):
            ir, t = self._name(arg, scope)
        else:
            ir, t = self.expr(arg, scope)
        if isinstance(ir, model.Lit) and ir.python == "None" and isinstance(t, ty.Unknown):
            return ir, t  # reported
        if not (isinstance(ir, model.Ref) and ir.space == "input"):
            self.sink.report("time", arg.span, f"{key}(...) takes an input buffer of {el.symbol}",
                             "the runtime keeps the times of the values its input buffers receive: "
                             f"{TIME_BUILTINS[key]}")
            return model.Lit("None", span=e.span), ty.Unknown()
        buffer = el.buffers[name]
        optional = isinstance(t, ty.OptionalT)
        if key == "new":
            return model.Op("ctx.new", (ir,), span=e.span), ty.BOOL
        if key in ("age", "origin"):
            return model.Op("ctx." + key, (ir,), span=e.span), (ty.OptionalT(ty.REAL) if optional else ty.REAL)
        tir, tt = self.expr(e.args[1], scope)
        inner, lifted = ty.strip_optional(scope.unifier.apply(tt))
        if isinstance(inner, ty.Unknown):
            return model.Lit("None", span=e.span), inner
        if inner not in (ty.REAL, ty.INT):
            self.sink.report("type", e.args[1].span, f"the time of at(x, t) is a real (seconds), got {inner}",
                             "e.g. at(x, origin(y)): x's value when y's reading was taken")
            return model.Lit("None", span=e.span), ty.Unknown()
        if buffer.history is None:
            self.sink.report("time", arg.span, f"at({name}, t) needs the history of {name}",
                             f"declare how far back it reaches: input {name} : ... history 100 ms")
            return model.Lit("None", span=e.span), ty.Unknown()
        result = t if optional else ty.OptionalT(t)
        return model.Op("ctx.at", (ir, tir), (1,) if lifted else (), span=e.span), result

    def _point_algebra(self, e: syntax.Binary, li: ty.Ty, ri: ty.Ty,
                       u: ty.Unifier) -> tuple[str, ty.Ty] | None:
        """The operators on positions and free vectors: ``P[A <- B] - P[A <- C] : V[A]``,
        ``P[A <- B] + V[A] : P[A <- ?]`` (a new point: the use site names its frame),
        ``V[A] + V[A]``, ``V[A] * real``, ``V[A] / real``, ``T[A <- B] * P[B <- C] : P[A <- C]``,
        ``T[A <- B] * V[B] : V[A]`` (rotated only). None: reported."""
        op = e.op
        P, V = ty.Position, ty.FreeVector

        def same_reference(a, b, what: str, hint: str) -> bool:
            if u.unify_frames(a.reference, b.reference):
                return True
            self.sink.report("frame", e.span, f"cannot {what} {a} and {b}: they are expressed in different "
                             f"frames, {u.resolve(a.reference)} and {u.resolve(b.reference)}", hint)
            return False

        rotate = "rotate one into the other's frame first: T[A <- B] * V[B] is V[A]"
        transform = "transform one into the other's frame first: T[A <- B] * P[B <- C] is P[A <- C]"
        if op == "*" and isinstance(li, ty.Transform) and isinstance(ri, (P, V)):
            if not u.unify_frames(li.frame, ri.reference):
                self.sink.report("frame", e.span,
                                 f"cannot compose {li} with {ri}: inner frames {u.resolve(li.frame)} and "
                                 f"{u.resolve(ri.reference)} differ",
                                 f"T[A <- B] * {'P[B <- C]' if isinstance(ri, P) else 'V[B]'}; maybe the "
                                 "transformation needs ^{-1}")
                return None
            if isinstance(ri, P):
                return "rt.transform_point", P(u.resolve(li.reference), u.resolve(ri.frame))
            return "rt.rotate", V(u.resolve(li.reference))
        if isinstance(li, V) and isinstance(ri, V) and op in "+-":
            if not same_reference(li, ri, "add" if op == "+" else "subtract", rotate):
                return None
            return ("rt.add" if op == "+" else "rt.sub"), V(u.resolve(li.reference))
        if isinstance(li, P) and isinstance(ri, P) and op == "-":
            if not same_reference(li, ri, "subtract", transform):
                return None
            return "rt.sub", V(u.resolve(li.reference))
        if isinstance(li, P) and isinstance(ri, V) and op in "+-" or \
                isinstance(li, V) and isinstance(ri, P) and op == "+":
            p, v = (li, ri) if isinstance(li, P) else (ri, li)
            if not same_reference(p, v, "add" if op == "+" else "subtract", rotate):
                return None
            # a displaced point is no longer p's frame origin: a fresh frame, named where it is used
            return ("rt.add" if op == "+" else "rt.sub"), P(u.resolve(p.reference), u.fresh("?moved"))
        if isinstance(li, V) and _number(ri) and op in "*/" or _number(li) and isinstance(ri, V) and op == "*":
            scaled, k = (li, ri) if isinstance(li, V) else (ri, li)
            assert isinstance(scaled, V)
            if isinstance(k, ty.Coordinate) and not u.unify_frames(scaled.reference, k.reference):
                self.sink.report("frame", e.span, f"cannot scale {scaled} by {k}, a coordinate of frame "
                                 f"{u.resolve(k.reference)}: the result would carry {u.resolve(k.reference)}'s "
                                 f"coordinates in {u.resolve(scaled.reference)}",
                                 "transform the value whose component this is into the vector's frame first "
                                 "(T * P, T * V)")
                return None
            return ("rt.mul" if op == "*" else "rt.div"), V(u.resolve(scaled.reference))
        if isinstance(li, P) and isinstance(ri, P) and op == "+":
            self.sink.report("frame", e.span, f"cannot add {li} and {ri}: the sum of two points is no point",
                             "P - P is the V[A] between two points; P + V[A] moves a point")
        elif isinstance(li, V) and isinstance(ri, P):
            self.sink.report("frame", e.span, f"cannot subtract a position {ri} from a free vector {li}",
                             "P - V moves a point back; P - P is the V[A] between two points")
        elif isinstance(li, P) or isinstance(ri, P):
            self.sink.report("frame", e.span, f"cannot apply {op} to {li} and {ri}",
                             "a position P[A <- B] is a point: transform it (T[X <- A] * P[A <- B]), move it "
                             "(P + V[A]), or subtract another point (P - P : V[A])")
        else:
            self.sink.report("type", e.span, f"cannot apply {op} to {li} and {ri}",
                             "a free vector V[A] adds to a V[A] or a P[A <- B], scales by a real (* and /), and is "
                             "rotated by a T[X <- A]; dot(a, b), cross(a, b) and norm(v) are operations")
        return None

    def _frame_literal(self, e: syntax.FrameLiteral, scope: Scope):
        """``P[A <- B](x, y, z)``, ``V[A](x, y, z)``: coordinates written in the spec, frames named."""
        kind = e.kind.text
        if (kind, e.frame is None) not in (("P", False), ("V", True)):
            self.sink.report("type", e.span, f"`{_literal_head(e)}(...)` is not a literal",
                             "literals in named frames are P[A <- B](x, y, z) and V[A](x, y, z)")
            return model.Lit("None", span=e.span), ty.Unknown()
        frames = [e.reference] + ([e.frame] if e.frame is not None else [])
        variable = next((f for f in frames if f.text.startswith("?")), None)
        if variable is not None:
            self.sink.report("frame", variable.span, f"a literal names its frames: {variable.text} is a frame variable",
                             "frame variables belong to operation signatures; write the frame, e.g. V[0](...)")
            return model.Lit("None", span=e.span), ty.Unknown()
        if len(e.args) != 3:
            self.sink.report("call", e.span, f"a literal {kind}[...] has 3 coordinates, got {len(e.args)}",
                             f"{kind}[...](x, y, z)")
            return model.Lit("None", span=e.span), ty.Unknown()
        items = []
        ok = True
        for arg in e.args:
            ir, t = self.expr(arg, scope)
            t = scope.unifier.apply(t)
            items.append(ir)
            if isinstance(t, ty.Unknown):
                ok = False
            elif not _number(t):
                self.sink.report("type", arg.span, f"a coordinate is a real, got {t}")
                ok = False
            elif not self._written_number(arg, scope):
                self.sink.report("frame-cast", arg.span,
                                 "the coordinates of a literal are numbers written in the spec (literals, "
                                 "constants)",
                                 "coordinates computed from values (a component .x of another frame's position) "
                                 "would be relabelled in the literal's frame: transform the value instead "
                                 "(T * P, T * V), or scale a literal: V[0](0, 0, 1) * speed")
                ok = False
        if not ok:
            return model.Lit("None", span=e.span), ty.Unknown()
        ref = ty.normalize_frame(e.reference.text)
        res: ty.Ty = ty.Position(ref, ty.normalize_frame(e.frame.text)) if e.frame is not None else ty.FreeVector(ref)
        return model.ListLit(tuple(items), "vector", span=e.span), res

    def _written_number(self, e: syntax.Expr, scope: Scope) -> bool:
        """Is ``e`` a number written in the spec: literals and constants, with arithmetic?"""
        if isinstance(e, syntax.Number):
            return True
        if isinstance(e, syntax.Neg):
            return self._written_number(e.operand, scope)
        if isinstance(e, syntax.Binary) and e.op in "+-*/":
            return self._written_number(e.left, scope) and self._written_number(e.right, scope)
        if isinstance(e, syntax.Name) and e.sym.symbol is not None:
            key = e.sym.key()
            el = scope.element
            shadowed = key in scope.locals or (el is not None and (key in el.buffers or (
                el.memory is not None and key == el.memory.name.key())))
            return not shadowed and key in self.decls.constants
        return False


def _literal_head(e: syntax.FrameLiteral) -> str:
    return f"{e.kind.text}[{e.reference.text}{' <- ' + e.frame.text if e.frame is not None else ''}]"


#: the built-ins about time, with their signatures for hints
TIME_BUILTINS = {
    "new": "new(x) : bool, x received a value since the element's previous step",
    "age": "age(x) : real, seconds since x's value was produced (what `within` compares)",
    "origin": "origin(x) : real, the time (s) of the oldest reading behind x's value",
    "at": "at(x, t) : optional, x's value whose origin is the latest at or before t (x declares a history)",
}

#: components of positions and free vectors
_COMPONENTS = {"x": 0, "y": 1, "z": 2}

#: comparison operators -> their runtime primitives
_COMPARISONS = {"<": "rt.lt", "<=": "rt.le", ">": "rt.gt", ">=": "rt.ge", "==": "rt.eq", "!=": "rt.ne"}


def _numeric(t: ty.Ty) -> bool:
    return _number(t) or (isinstance(t, ty.Array) and t.kind in ("vector", "matrix"))


def _number(t: ty.Ty) -> bool:
    """A number: int, real, or a coordinate real[A]."""
    return t in (ty.INT, ty.REAL) or isinstance(t, ty.Coordinate)


def _arith_type(op: str, a: ty.Ty, b: ty.Ty) -> ty.Ty | None:
    if isinstance(a, ty.Scalar) and isinstance(b, ty.Scalar):
        return ty.INT if a == b == ty.INT and op != "/" else ty.REAL
    if isinstance(a, ty.Array) and isinstance(b, ty.Scalar) and op in "*/":
        return a
    if isinstance(a, ty.Scalar) and isinstance(b, ty.Array) and op == "*":
        return b
    if isinstance(a, ty.Array) and a == b and op in "+-":
        return a
    return None


def _frame_hint(actual, expected) -> str:
    if isinstance(actual, ty.FreeVector) and isinstance(expected, ty.FreeVector):
        return f"the vector is expressed in {actual.reference}: rotate it, T[{expected.reference} <- " \
               f"{actual.reference}] * V[{actual.reference}] is {expected}"
    if not isinstance(actual, (ty.Transform, ty.Position)):
        return ""

    def fits(a, x) -> bool:  # a frame variable of a signature (?c) fits any frame
        return a == x or isinstance(x, ty.FrameVar) or isinstance(a, ty.FrameVar)

    if isinstance(actual, ty.Transform) and fits(actual.reference, expected.frame) and \
            fits(actual.frame, expected.reference):
        return f"the transformation is used in the wrong direction: invert it ({actual} ^{{-1}} is " \
               f"{ty.Transform(actual.frame, actual.reference)})"
    return (f"{expected} is the pose of {expected.frame} in {expected.reference}; the value is the pose of "
            f"{actual.frame} in {actual.reference}")


def _similar(a: str, b: str) -> bool:
    if a == b:
        return False
    m = difflib.SequenceMatcher(None, a, b)
    return m.real_quick_ratio() > 0.75 and m.quick_ratio() > 0.75 and m.ratio() > 0.75  # upper bounds first
