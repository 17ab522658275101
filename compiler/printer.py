"""AST -> canonical spec text. Parsing the printed text gives back an equal AST (spans aside)."""
from __future__ import annotations

from easpec.runtime.kinds import ElementKind

from . import syntax

_COMPARISONS = ("<", "<=", ">", ">=", "==", "!=")
_PRECEDENCE = {"or": 1, "and": 2, **{c: 4 for c in _COMPARISONS}, "??": 5, "+": 6, "-": 6, "*": 7, "/": 7}
_NOT, _NEG = 3, 8


def print_spec(spec: syntax.Spec) -> str:
    out: list[str] = []
    for item in spec.items:
        out.extend(_item(item))
    return "\n".join(out) + "\n"


def _sym(s: syntax.Sym) -> str:
    return s.symbol.text() if s.symbol is not None else s.text


def _item(item) -> list[str]:
    if isinstance(item, syntax.LibraryDecl):
        return [f"library {_sym(item.name)} = {'.'.join(_sym(m) for m in item.module)}"]
    if isinstance(item, syntax.TypeDecl):
        return [f"type {_sym(item.name)} = {print_type(item.type)}"]
    if isinstance(item, syntax.ConstantDecl):
        return [f"constant {_sym(item.name)} : {print_type(item.type)} = {print_expr(item.value)}"]
    if isinstance(item, syntax.OperationDecl):
        return _operation(item)
    if isinstance(item, syntax.UseDecl):
        head = f'use "{item.path}" as {_sym(item.name)}'
        if not item.overrides:
            return [head]
        return [head + " {"] + ["  " + line for o in item.overrides for line in _item(o)] + ["}"]
    if isinstance(item, syntax.AgentDecl):
        lines = [f"agent {_sym(item.name)} {{"]
        for el in item.elements:
            lines.extend("  " + line for line in _element(el))
        lines.append("}")
        return lines
    raise AssertionError(item)


def _operation(op: syntax.OperationDecl) -> list[str]:
    params = ", ".join(f"{_sym(p.name)}: {print_type(p.type)}" for p in op.params)
    head = f"operation {_sym(op.name)}({params}) -> {print_type(op.result)}"
    if op.value is not None:  # written in the spec
        return [head + " {"] + ["  " + _statement(s) for s in op.body] + [f"  return {print_expr(op.value)}", "}"]
    assert op.library is not None and op.function is not None
    return [f"{head} = {_sym(op.library)}.{_sym(op.function)}"
            + (f' unchecked "{op.unchecked}"' if op.unchecked is not None else "")]


def _element(el: syntax.ElementDecl) -> list[str]:
    head = f"{ElementKind(el.kind).text} {_sym(el.name)}"
    if el.like is not None:
        head += f" like {''.join(_sym(q) + '.' for q in el.like.qualifier)}{_sym(el.like.base)}"
        if el.like.renamings:
            head += " (" + ", ".join(f"{_sym(r.old)} -> {_sym(r.new)}" for r in el.like.renamings) + ")"
    lines = [head + " {"]
    for m in el.members:
        lines.extend("  " + line for line in _member(m))
    lines.append("}")
    return lines


def _member(m) -> list[str]:
    if isinstance(m, syntax.PeriodDecl):
        phase = f" phase {m.phase_value} {m.phase_unit}" if m.phase_value is not None else ""
        return [f"period {m.value} {m.unit}{phase}"]
    if isinstance(m, syntax.DeviceDecl):
        return [f'device "{m.name}"']
    if isinstance(m, syntax.BufferDecl):
        age = f" within {m.max_age[0]} {m.max_age[1]}" if m.max_age is not None else ""
        history = f" history {m.history[0]} {m.history[1]}" if m.history is not None else ""
        return [f"{m.direction} {_sym(m.name)} : {print_type(m.type)}{age}{history}"]
    if isinstance(m, syntax.MemoryDecl):
        return ([f"memory {_sym(m.name)} {{"]
                + [f"  {_sym(f.name)} : {print_type(f.type)} = {print_expr(f.value)}" for f in m.fields]
                + ["}"])
    if isinstance(m, syntax.InitDecl):
        return [f"init {_sym(m.field)} = {print_expr(m.value)}"]
    if isinstance(m, syntax.BehaviourDecl):
        conditions = "".join(f" {_sym(c.name)}: {print_expr(c.value)}" for c in m.conditions)
        invariants = "".join(" " + _invariant(i) for i in m.invariants)
        return [f"behaviour {_sym(m.name)} {{ {' '.join(_sym(f) for f in m.functions)}{conditions}{invariants} }}"]
    if isinstance(m, syntax.InvariantDecl):
        return [_invariant(m)]
    if isinstance(m, syntax.TaskDecl):
        lines = [f"task {_sym(m.name)} {{", f"  initial {_sym(m.initial)}"]
        for t in m.transitions:
            how = f"on {_sym(t.on)}" if t.on is not None else f"when {print_expr(t.when)}"
            lines.append(f"  {_sym(t.source)} -> {_sym(t.target)} {how}")
        if m.finals:
            lines.append("  final " + " ".join(_sym(f) for f in m.finals))
        return lines + ["}"]
    if isinstance(m, syntax.FunctionDecl):
        return [f"function {_sym(m.name)} {{"] + ["  " + _statement(s) for s in m.body] + ["}"]
    if isinstance(m, syntax.OperationDecl):
        return _operation(m)
    raise AssertionError(m)


def _invariant(m: syntax.InvariantDecl) -> str:
    if len(m.clauses) == 1 and m.clauses[0].label is None:
        return f"invariant {_sym(m.name)}: {print_expr(m.clauses[0].value)}"
    clauses = " ".join(f"{_sym(c.label) if c.label is not None else 'holds'}: {print_expr(c.value)}"
                       for c in m.clauses)
    return f"invariant {_sym(m.name)} {{ {clauses} }}"


def _instant(instant: str | None) -> str:
    if instant is None:
        return ""
    return f"^{instant}" if len(instant) == 1 else f"^{{{instant}}}"


def _statement(s: syntax.Statement) -> str:
    t = s.target
    target = _sym(t.sym) + _instant(t.instant)
    if t.field is not None:
        target += "." + _sym(t.field)
    ann = f" : {print_type(s.annotation)}" if s.annotation is not None else ""
    return f"{target}{ann} = {print_expr(s.value)}"


def print_type(t) -> str:
    if isinstance(t, syntax.NamedType):
        return _sym(t.name)
    if isinstance(t, syntax.SizedType):
        return f"{_sym(t.name)}[{', '.join('?' if d is None else str(d) for d in t.dims)}]"
    if isinstance(t, syntax.CoordinateType):
        return f"real[{t.frame.text}]"
    if isinstance(t, syntax.TransformType):
        return f"T[{t.reference.text} <- {t.frame.text}]"
    if isinstance(t, syntax.PositionType):
        return f"P[{t.reference.text} <- {t.frame.text}]"
    if isinstance(t, syntax.FreeVectorType):
        return f"V[{t.frame.text}]"
    if isinstance(t, syntax.OptionalType):
        return f"optional[{print_type(t.inner)}]"
    if isinstance(t, syntax.TrajectoryType):
        return f"trajectory[{print_type(t.inner)}]"
    if isinstance(t, syntax.RecordType):
        return "record { " + ", ".join(f"{_sym(f.name)} : {print_type(f.type)}" for f in t.fields) + " }"
    if isinstance(t, syntax.OpaqueType):
        return f'opaque "{t.path}"'
    raise AssertionError(t)


def _before_keyword(text: str) -> str:
    """``x ^{-1}`` followed by ``is``, ``and`` or ``or`` would read as one symbol ``^{-1} is``
    (a left superscript and its name): bracketed, it cannot."""
    return f"({text})" if text.endswith("^{-1}") else text


def print_expr(e, parent: int = 0) -> str:
    if isinstance(e, syntax.Name):
        return _sym(e.sym) + _instant(e.instant)
    if isinstance(e, syntax.Number):
        return e.text
    if isinstance(e, syntax.String):
        return f'"{e.value}"'
    if isinstance(e, syntax.Constant):
        return e.name
    if isinstance(e, syntax.ListExpr):
        return "[" + ", ".join(print_expr(i) for i in e.items) + "]"
    if isinstance(e, syntax.Call):
        return f"{_sym(e.function)}(" + ", ".join(print_expr(a) for a in e.args) + ")"
    if isinstance(e, syntax.FrameLiteral):
        frames = e.reference.text + (f" <- {e.frame.text}" if e.frame is not None else "")
        return f"{_sym(e.kind)}[{frames}](" + ", ".join(print_expr(a) for a in e.args) + ")"
    if isinstance(e, syntax.Member):
        return f"{print_expr(e.obj, 10)}.{_sym(e.field)}"
    if isinstance(e, syntax.Inverse):
        return f"{print_expr(e.operand, 10)} ^{{-1}}"
    if isinstance(e, syntax.Neg):
        text = "-" + print_expr(e.operand, _NEG + 1)
        return f"({text})" if parent > _NEG else text
    if isinstance(e, syntax.Not):
        text = "not " + print_expr(e.operand, _NOT)
        return f"({text})" if parent > _NOT else text
    if isinstance(e, syntax.IsNone):
        text = _before_keyword(print_expr(e.operand, 5)) + (" is not none" if e.negated else " is none")
        return f"({text})" if parent >= 4 else text
    if isinstance(e, syntax.Conditional):  # the loosest: bracketed inside anything
        text = f"if {_before_keyword(print_expr(e.condition, 1))} then {_before_keyword(print_expr(e.then, 1))} " \
               f"else {print_expr(e.otherwise)}"
        return f"({text})" if parent > 0 else text
    if isinstance(e, syntax.Binary):
        p = _PRECEDENCE[e.op]
        left = p + 1 if e.op in _COMPARISONS else p  # comparisons do not chain
        text = f"{_before_keyword(print_expr(e.left, left)) if e.op in ('and', 'or') else print_expr(e.left, left)} " \
               f"{e.op} {print_expr(e.right, p + 1)}"
        return f"({text})" if p < parent else text
    raise AssertionError(e)
