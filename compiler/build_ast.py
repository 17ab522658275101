"""Parse tree -> AST. Pure construction: no user error is raised here (malformed symbols are
kept with ``symbol=None`` and reported by the checker)."""
from __future__ import annotations

from lark import Token, Transformer, v_args
from lark.tree import Meta

from . import syntax
from .source import Span
from .symbols import SymbolError, parse_symbol


def _binary_rule(op: str):
    """The transformer method of a binary operator's rule."""
    @v_args(meta=True)
    def method(self, meta, children):
        return syntax.Binary(op, children[0], children[1], self._span(meta))
    return method


class _Builder(Transformer):
    def __init__(self, file: str) -> None:
        super().__init__()
        self.file = file

    # ---- helpers ----
    def _span(self, meta: Meta | Token) -> Span:
        if getattr(meta, "empty", False):
            return Span(self.file, 0, 0, 0, 0)
        return Span(self.file, meta.line or 0, meta.column or 0, meta.end_line or 0, meta.end_column or 0)

    def _sym(self, tok: Token) -> syntax.Sym:
        text = str(tok)
        try:
            symbol = parse_symbol(text)
        except SymbolError:
            symbol = None
        return syntax.Sym(text, symbol, self._span(tok))

    def _name_expr(self, tok: Token) -> syntax.Expr:
        """A SYMBOL used as a value: its right superscript is an instant or the inverse ``-1``."""
        sym = self._sym(tok)
        if sym.symbol is not None and sym.symbol.right_sup:
            sup = ",".join(sym.symbol.right_sup)
            bare = syntax.Sym(sym.text, sym.symbol.without_right_sup(), sym.span)
            if sup == "-1":
                return syntax.Inverse(syntax.Name(bare, None, sym.span), sym.span)
            return syntax.Name(bare, sup, sym.span)
        return syntax.Name(sym, None, sym.span)

    # ---- top level ----
    @v_args(meta=True)
    def start(self, meta, items):
        return syntax.Spec(self.file, tuple(items), self._span(meta))

    @v_args(meta=True)
    def library_decl(self, meta, children):
        name, module = children
        return syntax.LibraryDecl(self._sym(name), module, self._span(meta))

    def dotted_name(self, children):
        return tuple(self._sym(t) for t in children)

    @v_args(meta=True)
    def type_decl(self, meta, children):
        return syntax.TypeDecl(self._sym(children[0]), children[1], self._span(meta))

    @v_args(meta=True)
    def constant_decl(self, meta, children):
        return syntax.ConstantDecl(self._sym(children[0]), children[1], children[2], self._span(meta))

    @v_args(meta=True)
    def operation_decl(self, meta, children):
        name, *rest = children
        unchecked = rest.pop()  # None, or the reason (a str)
        lib, fn = rest[-2], rest[-1]
        result = rest[-3]
        params = tuple(p for p in rest[:-3] if p is not None)
        return syntax.OperationDecl(self._sym(name), params, result, self._sym(lib), self._sym(fn),
                                    self._span(meta), unchecked)

    def unchecked(self, children):
        return str(children[0])[1:-1]

    @v_args(meta=True)
    def param(self, meta, children):
        return syntax.Param(self._sym(children[0]), children[1], self._span(meta))

    # ---- types ----
    @v_args(meta=True)
    def named_type(self, meta, children):
        return syntax.NamedType(self._sym(children[0]), self._span(meta))

    @v_args(meta=True)
    def sized_type(self, meta, children):
        return syntax.SizedType(self._sym(children[0]), tuple(children[1:]), self._span(meta))

    def dim(self, children):
        tok = children[0]
        return None if tok.type == "ANY_DIM" else int(tok)

    @v_args(meta=True)
    def frame(self, meta, children):
        return syntax.FrameRef(str(children[0]), self._span(meta))

    @v_args(meta=True)
    def transform_type(self, meta, children):
        return syntax.TransformType(children[0], children[1], self._span(meta))

    @v_args(meta=True)
    def position_type(self, meta, children):
        return syntax.PositionType(children[0], children[1], self._span(meta))

    @v_args(meta=True)
    def free_vector_type(self, meta, children):
        return syntax.FreeVectorType(children[0], self._span(meta))

    @v_args(meta=True)
    def optional_type(self, meta, children):
        return syntax.OptionalType(children[0], self._span(meta))

    @v_args(meta=True)
    def trajectory_type(self, meta, children):
        return syntax.TrajectoryType(children[0], self._span(meta))

    @v_args(meta=True)
    def record_type(self, meta, children):
        return syntax.RecordType(tuple(children), self._span(meta))

    @v_args(meta=True)
    def field_type(self, meta, children):
        return syntax.FieldType(self._sym(children[0]), children[1], self._span(meta))

    @v_args(meta=True)
    def opaque_type(self, meta, children):
        return syntax.OpaqueType(str(children[0])[1:-1], self._span(meta))

    # ---- agents ----
    @v_args(meta=True)
    def agent_decl(self, meta, children):
        return syntax.AgentDecl(self._sym(children[0]), tuple(children[1:]), self._span(meta))

    @v_args(meta=True)
    def element_decl(self, meta, children):
        kind, name, *rest = children
        like = None
        if rest and isinstance(rest[0], syntax.LikeClause):
            like, rest = rest[0], rest[1:]
        return syntax.ElementDecl(kind, self._sym(name), like, tuple(rest), self._span(meta))

    def real_effector(self, _):
        return "real_effector"

    def real_receptor(self, _):
        return "real_receptor"

    def virtual_effector(self, _):
        return "virtual_effector"

    def virtual_receptor(self, _):
        return "virtual_receptor"

    def control_subsystem(self, _):
        return "control_subsystem"

    @v_args(meta=True)
    def like_clause(self, meta, children):
        base, *renamings = children
        return syntax.LikeClause(self._sym(base), tuple(r for r in renamings if r is not None),
                              self._span(meta))

    @v_args(meta=True)
    def renaming(self, meta, children):
        return syntax.Renaming(self._sym(children[0]), self._sym(children[1]), self._span(meta))

    @v_args(meta=True)
    def period_decl(self, meta, children):
        pv, pu = children[2], children[3]
        return syntax.PeriodDecl(str(children[0]), str(children[1]), None if pv is None else str(pv),
                              None if pu is None else str(pu), self._span(meta))

    @v_args(meta=True)
    def device_decl(self, meta, children):
        return syntax.DeviceDecl(str(children[0])[1:-1], self._span(meta))

    @v_args(meta=True)
    def buffer_decl(self, meta, children):
        age = None if children[3] is None else (str(children[3]), str(children[4]))
        return syntax.BufferDecl(str(children[0]), self._sym(children[1]), children[2], age, self._span(meta),
                                 children[5])

    def history(self, children):
        return (str(children[0]), str(children[1]))

    @v_args(meta=True)
    def memory_decl(self, meta, children):
        return syntax.MemoryDecl(self._sym(children[0]), tuple(children[1:]), self._span(meta))

    @v_args(meta=True)
    def memory_field(self, meta, children):
        return syntax.MemoryField(self._sym(children[0]), children[1], children[2], self._span(meta))

    @v_args(meta=True)
    def init_decl(self, meta, children):
        return syntax.InitDecl(self._sym(children[0]), children[1], self._span(meta))

    @v_args(meta=True)
    def behaviour_decl(self, meta, children):
        functions = tuple(self._sym(t) for t in children[1:] if isinstance(t, Token))
        conditions = tuple(c for c in children[1:] if isinstance(c, syntax.BehaviourCondition))
        return syntax.BehaviourDecl(self._sym(children[0]), functions, conditions, self._span(meta))

    @v_args(meta=True)
    def behaviour_condition(self, meta, children):
        return syntax.BehaviourCondition(self._sym(children[0]), children[1], self._span(meta))

    @v_args(meta=True)
    def task_decl(self, meta, children):
        name, initial, *items = children
        transitions = tuple(i for i in items if isinstance(i, syntax.Transition))
        finals = tuple(s for i in items if isinstance(i, tuple) for s in i)
        return syntax.TaskDecl(self._sym(name), self._sym(initial), transitions, finals, self._span(meta))

    @v_args(meta=True)
    def transition_on(self, meta, children):
        return syntax.Transition(self._sym(children[0]), self._sym(children[1]), self._sym(children[2]), None,
                                 self._span(meta))

    @v_args(meta=True)
    def transition_when(self, meta, children):
        return syntax.Transition(self._sym(children[0]), self._sym(children[1]), None, children[2],
                                 self._span(meta))

    def final_decl(self, children):
        return tuple(self._sym(t) for t in children)

    @v_args(meta=True)
    def function_decl(self, meta, children):
        return syntax.FunctionDecl(self._sym(children[0]), tuple(children[1:]), self._span(meta))

    # ---- statements ----
    @v_args(meta=True)
    def statement(self, meta, children):
        target, annotation, value = children
        return syntax.Statement(target, annotation, value, self._span(meta))

    def _split_instant(self, tok: Token) -> tuple[syntax.Sym, str | None]:
        sym = self._sym(tok)
        if sym.symbol is not None and sym.symbol.right_sup:
            return (syntax.Sym(sym.text, sym.symbol.without_right_sup(), sym.span),
                    ",".join(sym.symbol.right_sup))
        return sym, None

    @v_args(meta=True)
    def plain_target(self, meta, children):
        sym, instant = self._split_instant(children[0])
        return syntax.Target(sym, instant, None, self._span(meta))

    @v_args(meta=True)
    def field_target(self, meta, children):
        sym, instant = self._split_instant(children[0])
        return syntax.Target(sym, instant, self._sym(children[1]), self._span(meta))

    # ---- expressions ----
    @v_args(meta=True)
    def name(self, meta, children):
        return self._name_expr(children[0])

    @v_args(meta=True)
    def call(self, meta, children):
        fn, *args = children
        return syntax.Call(self._sym(fn), tuple(a for a in args if a is not None), self._span(meta))

    @v_args(meta=True)
    def frame_literal(self, meta, children):
        kind, reference, frame, *args = children
        return syntax.FrameLiteral(self._sym(kind), reference, frame, tuple(a for a in args if a is not None),
                                   self._span(meta))

    @v_args(meta=True)
    def number(self, meta, children):
        return syntax.Number(str(children[0]), self._span(meta))

    @v_args(meta=True)
    def string(self, meta, children):
        return syntax.String(str(children[0])[1:-1], self._span(meta))

    @v_args(meta=True)
    def list(self, meta, children):
        return syntax.ListExpr(tuple(c for c in children if c is not None), self._span(meta))

    @v_args(meta=True)
    def none(self, meta, _):
        return syntax.Constant("none", self._span(meta))

    @v_args(meta=True)
    def true(self, meta, _):
        return syntax.Constant("true", self._span(meta))

    @v_args(meta=True)
    def false(self, meta, _):
        return syntax.Constant("false", self._span(meta))

    @v_args(meta=True)
    def period_value(self, meta, _):
        return syntax.Constant("period", self._span(meta))

    @v_args(meta=True)
    def now_value(self, meta, _):
        return syntax.Constant("now", self._span(meta))

    add = _binary_rule("+")
    sub = _binary_rule("-")
    mul = _binary_rule("*")
    div = _binary_rule("/")
    coalesce = _binary_rule("??")
    or_ = _binary_rule("or")
    and_ = _binary_rule("and")

    @v_args(meta=True)
    def compare(self, meta, children):
        return syntax.Binary(str(children[1]), children[0], children[2], self._span(meta))

    @v_args(meta=True)
    def not_(self, meta, children):
        return syntax.Not(children[0], self._span(meta))

    @v_args(meta=True)
    def is_none(self, meta, children):
        return syntax.IsNone(children[0], False, self._span(meta))

    @v_args(meta=True)
    def is_not_none(self, meta, children):
        return syntax.IsNone(children[0], True, self._span(meta))

    @v_args(meta=True)
    def neg(self, meta, children):
        return syntax.Neg(children[0], self._span(meta))

    @v_args(meta=True)
    def inverse(self, meta, children):
        return syntax.Inverse(children[0], self._span(meta))

    @v_args(meta=True)
    def member(self, meta, children):
        obj, tok = children
        field = self._sym(tok)
        span = self._span(meta)
        if field.symbol is not None and field.symbol.right_sup == ("-1",):
            bare = syntax.Sym(field.text, field.symbol.without_right_sup(), field.span)
            return syntax.Inverse(syntax.Member(obj, bare, span), span)
        return syntax.Member(obj, field, span)


def build_ast(tree, file: str) -> syntax.Spec:
    return _Builder(file).transform(tree)
