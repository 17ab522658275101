"""Pass 2, invariants: properties of one step of an element, stated in the spec.

An invariant is a bool over what one step sees and makes: the element's input buffers and memory at
instant i (as its functions read them; a symbol without superscript is instant i) and its output
buffers and memory at instant i+1 (written ``^{i+1}``: outputs exist at i+1 only). Its optional
assumption is a bool over instant i alone: the invariant is required of the steps from snapshots
that satisfy it. Both follow the rules of function bodies (check_expressions.py): only the
element's own buffers and memory, instants respected. ``spec-test`` checks invariants on drawn
snapshots, ``spec-run`` monitors them at every step of the closed loop.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from . import model, syntax
from . import spec_types as ty
from .check_declarations import Element, plain_name
from .check_expressions import Scope
from .printer import print_expr
from .source import Span

if TYPE_CHECKING:
    from .check_functions import FunctionChecker

_CLAUSES = ("assume", "holds")


class InvariantChecker:
    """Checks the invariants of element ``el`` for ``chk``: the element's own, then those of each
    behaviour (one name space per element); the memory fields they read are in ``memory_reads``."""

    def __init__(self, chk: FunctionChecker, el: Element) -> None:
        self.chk = chk
        self.sink = chk.sink
        self.el = el
        self.memory_reads: set[str] = set()
        self._names: dict[str, Span] = {}

    def invariants(self, behaviours: tuple[model.BehaviourDef, ...]) -> tuple[model.InvariantDef, ...]:
        out = [d for d in (self._invariant(i, "") for i in self.el.invariants) if d is not None]
        checked = {b.name for b in behaviours}
        for b in self.el.behaviours:
            if b.name.key() in checked:
                out += [d for d in (self._invariant(i, b.name.key()) for i in b.invariants) if d is not None]
        return tuple(out)

    def _invariant(self, decl: syntax.InvariantDecl, behaviour: str) -> model.InvariantDef | None:
        name = plain_name(self.sink, decl.name, self._names, "invariant", "e.g. invariant bounded_increment: ...",
                          f"{self.el.symbol} declares invariant {decl.name.key()} twice (the element's "
                          "and its behaviours' invariants share one name space)")
        clauses: dict[str, syntax.InvariantClause] = {}
        for c in decl.clauses:
            label = "holds" if c.label is None else c.label.key()
            where = c.label.span if c.label is not None else c.span
            if label not in _CLAUSES:
                self.sink.report("invariant", where, f"an invariant has the clauses assume: and holds:, not {label}:",
                                 "invariant name { assume: <bool over instant i>  holds: <bool over i and i+1> }")
            elif label in clauses:
                self.sink.report("invariant", where, f"invariant {decl.name.key()} has two {label}: clauses",
                                 "join them with and")
            else:
                clauses[label] = c
        if "holds" not in clauses:
            if "assume" in clauses or not decl.clauses:
                self.sink.report("invariant", decl.name.span, f"invariant {decl.name.key()} has no holds: clause",
                                 "say what must hold: holds: <bool expression>")
            return None
        what = f"invariant {decl.name.key()}"
        assume = None
        if "assume" in clauses:
            assume = self._bool(clauses["assume"].value, step_after=False, what=f"the assumption of {what}")
        holds = self._bool(clauses["holds"].value, step_after=True, what=what)
        if name is None or holds is None or ("assume" in clauses and assume is None):
            return None
        assumes = print_expr(clauses["assume"].value) if "assume" in clauses else ""
        reads = model.input_reads(holds) | (model.input_reads(assume) if assume is not None else set())
        return model.InvariantDef(name, behaviour, assume, holds, print_expr(clauses["holds"].value), assumes,
                                  tuple(sorted(reads)), decl.span)

    def _bool(self, expr: syntax.Expr, step_after: bool, what: str) -> model.IR | None:
        scope = Scope(self.el, ty.Unifier(), in_function=True, step_after=step_after)
        ir = self.chk.exprs.boolean(expr, scope, "invariant", what, "an optional value may be none: say what none "
                                    "means, e.g. (finite(x) ?? true), or test it with `is none`")
        self.memory_reads |= scope.memory_reads
        return ir
