"""Parse tree -> AST. Pure construction: no user error is raised here (malformed symbols are
kept with ``symbol=None`` and reported by the checker).

Two ways to the same AST: :func:`build_ast` walks a Lark parse tree (built with
``propagate_positions=True``); :func:`lalr_callbacks` gives the LALR parser callbacks that build
the AST while it reduces, with no parse tree in between (most reductions are the single-child
steps of the expression precedence chain, which then cost one call each). The callbacks give
every node the span Lark's tree would have had: they shape the children as Lark's tree builder
does (filtered tokens, ``[x]`` placeholders, inlined ``_rule`` s, ``?rule`` expansion) and take
positions as its ``propagate_positions`` does (a node from the first to the last token of its
rule, brackets and keywords included). tests/test_parser_fast.py compares the two.
"""
from __future__ import annotations

from typing import Any, Callable

from lark import Token, Tree

from . import syntax
from .source import Span
from .symbols import SymbolError, parse_symbol


def _binary_rule(op: str):
    """The builder method of a binary operator's rule."""
    def method(self, span, children):
        return syntax.Binary(op, children[0], children[1], span)
    return method


class _Builder:
    """One method per grammar rule (its alias where it has one): ``(span, children)`` -> AST node,
    the children as Lark's tree has them (tokens, ``None`` placeholders, children's AST nodes)."""

    def __init__(self, file: str) -> None:
        self.file = file

    # ---- helpers ----
    def _span(self, meta: Any) -> Span:
        if getattr(meta, "empty", False):
            return Span(self.file, 0, 0, 0, 0)
        return Span(self.file, meta.line or 0, meta.column or 0, meta.end_line or 0, meta.end_column or 0)

    def _sym(self, tok: Token) -> syntax.Sym:
        text = str(tok)
        try:
            symbol = parse_symbol(text)
        except SymbolError:
            symbol = None
        return syntax.Sym(text, symbol, Span(self.file, tok.line or 0, tok.column or 0, tok.end_line or 0,
                                             tok.end_column or 0))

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
    def start(self, span, items):
        return syntax.Spec(self.file, tuple(items), span)

    def library_decl(self, span, children):
        name, module = children
        return syntax.LibraryDecl(self._sym(name), module, span)

    def use_decl(self, span, children):
        path, name, overrides = children
        return syntax.UseDecl(str(path)[1:-1], self._sym(name), overrides or (), span)

    def use_overrides(self, span, children):
        return tuple(children)

    def dotted_name(self, span, children):
        return tuple(self._sym(t) for t in children)

    def type_decl(self, span, children):
        return syntax.TypeDecl(self._sym(children[0]), children[1], span)

    def constant_decl(self, span, children):
        return syntax.ConstantDecl(self._sym(children[0]), children[1], children[2], span)

    def operation_decl(self, span, children):
        name, *rest = children
        unchecked = rest.pop()  # None, or the reason (a str)
        lib, fn = rest[-2], rest[-1]
        result = rest[-3]
        params = tuple(p for p in rest[:-3] if p is not None)
        return syntax.OperationDecl(self._sym(name), params, result, self._sym(lib), self._sym(fn),
                                    span, unchecked)

    def defined_operation(self, span, children):
        name, *params, result, (body, value) = children
        return syntax.OperationDecl(self._sym(name), tuple(p for p in params if p is not None), result, None, None,
                                    span, None, body, value)

    def operation_body(self, span, children):
        *body, value = children
        return tuple(body), value

    def unchecked(self, span, children):
        return str(children[0])[1:-1]

    def param(self, span, children):
        return syntax.Param(self._sym(children[0]), children[1], span)

    # ---- types ----
    def named_type(self, span, children):
        return syntax.NamedType(self._sym(children[0]), span)

    def sized_type(self, span, children):
        name, dims = self._sym(children[0]), children[1:]
        if name.text == "real" and len(dims) == 1 and dims[0] is not None:
            return syntax.CoordinateType(dims[0], span)
        return syntax.SizedType(name, tuple(None if d is None else int(d.text) if _is_size(d.text) else d.text
                                            for d in dims), span)

    def dim(self, span, children):
        """A dimension, or the frame of ``real[C]``: the lexer cannot tell ``0`` the frame from ``0``
        the size, so both are a FRAME token here and sized_type decides."""
        tok = children[0]
        return None if tok.type == "ANY_DIM" else syntax.FrameRef(str(tok), span)

    def frame(self, span, children):
        return syntax.FrameRef(str(children[0]), span)

    def transform_type(self, span, children):
        return syntax.TransformType(children[0], children[1], span)

    def position_type(self, span, children):
        return syntax.PositionType(children[0], children[1], span)

    def free_vector_type(self, span, children):
        return syntax.FreeVectorType(children[0], span)

    def optional_type(self, span, children):
        return syntax.OptionalType(children[0], span)

    def trajectory_type(self, span, children):
        return syntax.TrajectoryType(children[0], span)

    def record_type(self, span, children):
        return syntax.RecordType(tuple(children), span)

    def field_type(self, span, children):
        return syntax.FieldType(self._sym(children[0]), children[1], span)

    def opaque_type(self, span, children):
        return syntax.OpaqueType(str(children[0])[1:-1], span)

    # ---- agents ----
    def agent_decl(self, span, children):
        return syntax.AgentDecl(self._sym(children[0]), tuple(children[1:]), span)

    def element_decl(self, span, children):
        kind, name, *rest = children
        like = None
        if rest and isinstance(rest[0], syntax.LikeClause):
            like, rest = rest[0], rest[1:]
        return syntax.ElementDecl(kind, self._sym(name), like, tuple(rest), span)

    def real_effector(self, span, _):
        return "real_effector"

    def real_receptor(self, span, _):
        return "real_receptor"

    def virtual_effector(self, span, _):
        return "virtual_effector"

    def virtual_receptor(self, span, _):
        return "virtual_receptor"

    def control_subsystem(self, span, _):
        return "control_subsystem"

    def like_clause(self, span, children):
        names = [self._sym(c) for c in children if isinstance(c, Token)]  # qualifier.qualifier.base
        renamings = tuple(r for r in children if r is not None and not isinstance(r, Token))
        return syntax.LikeClause(names[-1], renamings, span, tuple(names[:-1]))

    def renaming(self, span, children):
        return syntax.Renaming(self._sym(children[0]), self._sym(children[1]), span)

    def period_decl(self, span, children):
        pv, pu = children[2], children[3]
        return syntax.PeriodDecl(str(children[0]), str(children[1]), None if pv is None else str(pv),
                              None if pu is None else str(pu), span)

    def device_decl(self, span, children):
        return syntax.DeviceDecl(str(children[0])[1:-1], span)

    def buffer_decl(self, span, children):
        age = None if children[3] is None else (str(children[3]), str(children[4]))
        return syntax.BufferDecl(str(children[0]), self._sym(children[1]), children[2], age, span,
                                 children[5])

    def history(self, span, children):
        return (str(children[0]), str(children[1]))

    def memory_decl(self, span, children):
        return syntax.MemoryDecl(self._sym(children[0]), tuple(children[1:]), span)

    def memory_field(self, span, children):
        return syntax.MemoryField(self._sym(children[0]), children[1], children[2], span)

    def init_decl(self, span, children):
        return syntax.InitDecl(self._sym(children[0]), children[1], span)

    def behaviour_decl(self, span, children):
        functions = tuple(self._sym(t) for t in children[1:] if isinstance(t, Token))
        conditions = tuple(c for c in children[1:] if isinstance(c, syntax.BehaviourCondition))
        invariants = tuple(c for c in children[1:] if isinstance(c, syntax.InvariantDecl))
        return syntax.BehaviourDecl(self._sym(children[0]), functions, conditions, span, invariants)

    def invariant_line(self, span, children):
        clause = syntax.InvariantClause(None, children[1], children[1].span)
        return syntax.InvariantDecl(self._sym(children[0]), (clause,), span)

    def invariant_block(self, span, children):
        return syntax.InvariantDecl(self._sym(children[0]), tuple(children[1:]), span)

    def invariant_clause(self, span, children):
        return syntax.InvariantClause(self._sym(children[0]), children[1], span)

    def behaviour_condition(self, span, children):
        return syntax.BehaviourCondition(self._sym(children[0]), children[1], span)

    def task_decl(self, span, children):
        name, initial, *items = children
        transitions = tuple(i for i in items if isinstance(i, syntax.Transition))
        finals = tuple(s for i in items if isinstance(i, tuple) for s in i)
        return syntax.TaskDecl(self._sym(name), self._sym(initial), transitions, finals, span)

    def transition_on(self, span, children):
        return syntax.Transition(self._sym(children[0]), self._sym(children[1]), self._sym(children[2]), None,
                                 span)

    def transition_when(self, span, children):
        return syntax.Transition(self._sym(children[0]), self._sym(children[1]), None, children[2],
                                 span)

    def final_decl(self, span, children):
        return tuple(self._sym(t) for t in children)

    def function_decl(self, span, children):
        return syntax.FunctionDecl(self._sym(children[0]), tuple(children[1:]), span)

    # ---- statements ----
    def statement(self, span, children):
        target, annotation, value = children
        return syntax.Statement(target, annotation, value, span)

    def _split_instant(self, tok: Token) -> tuple[syntax.Sym, str | None]:
        sym = self._sym(tok)
        if sym.symbol is not None and sym.symbol.right_sup:
            return (syntax.Sym(sym.text, sym.symbol.without_right_sup(), sym.span),
                    ",".join(sym.symbol.right_sup))
        return sym, None

    def plain_target(self, span, children):
        sym, instant = self._split_instant(children[0])
        return syntax.Target(sym, instant, None, span)

    def field_target(self, span, children):
        sym, instant = self._split_instant(children[0])
        return syntax.Target(sym, instant, self._sym(children[1]), span)

    # ---- expressions ----
    def name(self, span, children):
        return self._name_expr(children[0])

    def call(self, span, children):
        fn, *args = children
        return syntax.Call(self._sym(fn), tuple(a for a in args if a is not None), span)

    def frame_literal(self, span, children):
        kind, reference, frame, *args = children
        return syntax.FrameLiteral(self._sym(kind), reference, frame, tuple(a for a in args if a is not None),
                                   span)

    def number(self, span, children):
        return syntax.Number(str(children[0]), span)

    def string(self, span, children):
        return syntax.String(str(children[0])[1:-1], span)

    def list(self, span, children):
        return syntax.ListExpr(tuple(c for c in children if c is not None), span)

    def none(self, span, _):
        return syntax.Constant("none", span)

    def true(self, span, _):
        return syntax.Constant("true", span)

    def false(self, span, _):
        return syntax.Constant("false", span)

    def period_value(self, span, _):
        return syntax.Constant("period", span)

    def now_value(self, span, _):
        return syntax.Constant("now", span)

    add = _binary_rule("+")
    sub = _binary_rule("-")
    mul = _binary_rule("*")
    div = _binary_rule("/")
    coalesce = _binary_rule("??")
    or_ = _binary_rule("or")
    and_ = _binary_rule("and")

    def compare(self, span, children):
        return syntax.Binary(str(children[1]), children[0], children[2], span)

    def not_(self, span, children):
        return syntax.Not(children[0], span)

    def conditional(self, span, children):
        return syntax.Conditional(children[0], children[1], children[2], span)

    def is_none(self, span, children):
        return syntax.IsNone(children[0], False, span)

    def is_not_none(self, span, children):
        return syntax.IsNone(children[0], True, span)

    def neg(self, span, children):
        return syntax.Neg(children[0], span)

    def inverse(self, span, children):
        return syntax.Inverse(children[0], span)

    def member(self, span, children):
        obj, tok = children
        field = self._sym(tok)
        if field.symbol is not None and field.symbol.right_sup == ("-1",):
            bare = syntax.Sym(field.text, field.symbol.without_right_sup(), field.span)
            return syntax.Inverse(syntax.Member(obj, bare, span), span)
        return syntax.Member(obj, field, span)


def build_ast(tree: Tree, file: str) -> syntax.Spec:
    """The AST of a Lark parse tree (parsed with ``propagate_positions=True``)."""
    builder = _Builder(file)

    def walk(node: Tree) -> Any:
        children = [walk(c) if isinstance(c, Tree) else c for c in node.children]
        return getattr(builder, node.data)(builder._span(node.meta), children)

    return walk(tree)


class _Node:
    """What a reduction leaves on the parser's stack: the AST value (or, for an inlined ``_rule``,
    its children), the positions its parent takes (Lark's meta ``container_*``; ``sl`` None: no
    token under it), and the height of the parse tree below it (parser.MAX_TREE_DEPTH)."""

    __slots__ = ("value", "kids", "sl", "sc", "el", "ec", "height")

    def __init__(self) -> None:
        self.value: Any = None
        self.kids: list | None = None
        self.sl: int | None = None
        self.sc = self.el = self.ec = 0
        self.height = 1


class Reductions:
    """The state of one parse through :func:`lalr_callbacks`: the builder of the file being
    parsed, the tallest parse-tree node and whether a number longer than ``max_number``
    was seen (the parser's limits, checked as they would be on the tree)."""

    def __init__(self, file: str, max_number: int) -> None:
        self.builder = _Builder(file)
        self.max_number = max_number
        self.long_number = False
        self.unexpected = False  # a shape the callbacks do not reproduce (never, for this grammar)


def _is_size(text: str) -> bool:
    """A dimension written as a number (at most 9 digits: a longer one is refused by the checker)."""
    return text.isdigit() and len(text) <= 9


def lalr_callbacks(rules: list, current: list[Reductions]) -> dict:
    """LALR callbacks, one per rule, building the AST of the parse ``current[0]`` describes."""
    return {rule: _callback(rule, current) for rule in rules}


def _callback(rule, current: list[Reductions]) -> Callable[[list], Any]:
    expansion = rule.expansion
    options = rule.options
    name = rule.alias or options.template_source or rule.origin.name
    inline = rule.origin.name.startswith("_") and not rule.alias
    expand1 = bool(options.expand1) and not rule.alias
    keep_all = options.keep_all_tokens
    # as lark.parse_tree_builder.maybe_create_child_filter: (index, inline it, Nones before it)
    empty = options.empty_indices
    if empty:
        flags = "".join(str(int(b)) for b in empty)
        nones = [len(ones) for ones in flags.split("0")]
    else:
        nones = [0] * (len(expansion) + 1)
    include: list[tuple[int, bool, int]] = []
    pending = 0
    for i, sym in enumerate(expansion):
        pending += nones[i]
        if keep_all or not (sym.is_term and sym.filter_out):
            include.append((i, not sym.is_term and sym.name.startswith("_"), pending))
            pending = 0
    trailing = pending + nones[len(expansion)]
    # a dimension is a FRAME token (see dim): a number there is limited as NUMBERs are
    numbers = [i for i, sym in enumerate(expansion) if sym.is_term and sym.name in ("NUMBER", "FRAME")]

    if expand1 and len(expansion) == 1 and not expansion[0].is_term and not empty:
        return _first  # ?rule: child -- the child itself, its positions unchanged

    def callback(s: list) -> Any:
        state = current[0]
        if numbers:
            for i in numbers:
                if len(s[i]) > state.max_number and (s[i].type == "NUMBER" or s[i].isdigit()):
                    state.long_number = True
        filtered: list = []
        for i, splice, add_none in include:
            if add_none:
                filtered += [None] * add_none
            if splice:
                if filtered:
                    filtered += s[i].kids
                else:
                    filtered = s[i].kids
            else:
                filtered.append(s[i])
        if trailing:
            filtered += [None] * trailing
        if expand1 and len(filtered) == 1:
            res = filtered[0]
            if type(res) is _Node:
                if res.sl is None:
                    state.unexpected = True  # Lark would give it its own position only now
                _contain(res, s)
            return res
        node = _Node()
        _contain(node, s)
        if inline:
            node.kids = filtered
            return node
        height = 0
        values = []
        for c in filtered:
            if type(c) is _Node:
                if c.height > height:
                    height = c.height
                values.append(c.value)
            else:
                values.append(c)
        node.height = height + 1
        b = state.builder
        span = Span(b.file, 0, 0, 0, 0) if node.sl is None else Span(b.file, node.sl, node.sc, node.el, node.ec)
        node.value = getattr(b, name)(span, values)
        return node

    return callback


def _first(s: list) -> Any:
    return s[0]


def _contain(node: _Node, s: list) -> None:
    """As lark.parse_tree_builder.PropagatePositions: from the first child with a position
    (a token, or a node with a token under it) to the last."""
    for c in s:
        if type(c) is _Node:
            if c.sl is not None:
                node.sl, node.sc = c.sl, c.sc
                break
        elif isinstance(c, Token):
            node.sl, node.sc = c.line or 0, c.column or 0
            break
    else:
        return
    for c in reversed(s):
        if type(c) is _Node:
            if c.sl is not None:
                node.el, node.ec = c.el, c.ec
                return
        elif isinstance(c, Token):
            node.el, node.ec = c.end_line or 0, c.end_column or 0
            return
