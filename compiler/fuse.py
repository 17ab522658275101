"""Pass: lower the functions that run together into one step, computing shared work once.

The paper notes that the functions of one element may repeat computations and that optimisation
belongs to the implementation: ${}^{e,E}f_{1,1}$ and ${}^{e,e}f_{1,1}$ both solve the same inverse
kinematics. Operations are pure functions of the snapshot at instant i, so every expression that
occurs in several functions of one step (all functions of a virtual effector or receptor; one
behaviour of a control subsystem) is evaluated once.

This is the one lowering of function bodies: each function alone is a step of one function (run in
debug mode, so that each can be checked on its own) and each group of functions that run together
is a fused step. A step is a sequence of named values (:class:`Temp`) and writes, each an
expression whose every node is on one line of the spec. A value becomes a named temporary when it is
shared, when it is a value the spec names, when a ``None`` check reads it (the argument of a lifted
call, the left side of ``??``), or when it is written on another spec line than the expression that
uses it: so every generated line has one spec line, and the line table points a runtime error at
the line where the failing call is written.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from . import model
from .source import Span

_SHAREABLE = (model.Op, model.Field, model.Coalesce, model.ListLit, model.Conditional)
_ATOMIC = (model.Ref, model.Lit, model.PeriodSeconds)


@dataclass(frozen=True)
class Temp:
    """A named value of a step: ``slot = value``; ``symbol`` is the spec's name for it, if any."""

    slot: str
    value: model.IR
    symbol: str | None

    @property
    def span(self) -> Span:
        return self.value.span


@dataclass(frozen=True)
class Write:
    """``kind`` (output | memory) ``slot`` at instant i+1 = ``value``, as the statement at ``span``."""

    kind: str
    slot: str
    value: model.IR
    symbol: str
    span: Span


@dataclass(frozen=True)
class Step:
    name: str  # method name: the function's slot, "step" or "step_<behaviour>"
    functions: tuple[str, ...]  # the function slots it computes
    temps: tuple[Temp, ...]  # in evaluation order
    writes: tuple[Write, ...]


_rebuild = model.with_children


def _checked(ir: model.IR) -> tuple[bool, ...]:
    """For each child of ``ir``: whether the generated code tests it for None."""
    if isinstance(ir, model.Op):
        return tuple(i in ir.lifted for i in range(len(ir.args)))
    if isinstance(ir, model.Field):
        return (ir.lifted,)
    if isinstance(ir, model.Coalesce):
        return (True, False)
    return tuple(False for _ in model.children(ir))


def _lazy(ir: model.IR) -> tuple[bool, ...]:
    """For each child of ``ir``: whether the generated code may not evaluate it (the operands of
    a lifted call after a None test, the right side of ``and`` / ``or``, the default of ``??``)."""
    if isinstance(ir, model.Op):
        if ir.lifted:
            return tuple(i not in ir.lifted for i in range(len(ir.args)))
        if ir.function in ("rt.and", "rt.or"):
            return (False, True)
    if isinstance(ir, model.Coalesce):
        return (False, True)
    if isinstance(ir, model.Conditional):
        return (False, True, True)
    return tuple(False for _ in model.children(ir))


def _always_evaluated(ir: model.IR, lazy: bool, out: list[model.Coalesce],
                      seen: set[tuple[model.IR, bool]]) -> None:
    """The ``??`` in ``ir`` that the step evaluates whatever the values (not under a lazy operand).
    ``seen``: the subexpressions already walked (walking one again would add nothing)."""
    if (ir, lazy) in seen:
        return
    seen.add((ir, lazy))
    if isinstance(ir, model.Coalesce) and not lazy and ir not in out:
        out.append(ir)
    for child, maybe in zip(model.children(ir), _lazy(ir)):
        _always_evaluated(child, lazy or maybe, out, seen)


def _replace(ir: model.IR, mapping: dict[model.IR, model.IR]) -> model.IR:
    if ir in mapping:
        return mapping[ir]
    return _rebuild(ir, [_replace(c, mapping) for c in model.children(ir)])


def _share_coalesces(values: list[model.IR], named: dict[model.IR, tuple[str, str]]) -> dict[model.IR, model.IR]:
    """One ``??`` for the ``??`` of the same operands on different spec lines that the step
    evaluates at every step: e_{1,1}'s joint guard ``admissible_joints(...) ?? Θ_p`` is written
    in three functions. The value is computed once, and when it falls back it counts every site it
    stands for, as the three would (each is evaluated, so each would fall back, once per step).
    A ``??`` under a lazy operand keeps its own count: it might not be evaluated. The first one
    (in the order of the writes) stands for the others."""
    found: list[model.Coalesce] = []
    seen: set[tuple[model.IR, bool]] = set()
    for v in values:
        _always_evaluated(v, False, found, seen)
    groups: dict[tuple[model.IR, model.IR, bool], list[model.Coalesce]] = {}
    for c in found:
        groups.setdefault((c.value, c.default, c.counted), []).append(c)
    mapping: dict[model.IR, model.IR] = {}
    for group in groups.values():
        if len(group) < 2:
            continue
        first = group[0]
        spans = tuple(c.span for c in group[1:])
        shared = model.Coalesce(first.value, first.default, span=first.span, also=spans, counted=first.counted)
        for c in group:
            mapping[c] = shared
    return mapping


def _at_own_line(ir: model.IR, span: Span) -> model.IR:
    """A write of a named value located at its own statement, not where the value is computed
    (a value shared with another function, the body of an operation written in the spec)."""
    if isinstance(ir, model.Ref) and ir.space == "local":
        return model.Ref(ir.space, ir.slot, span=span)
    return ir


_substitute = model.substitute_locals


def _resolve_written(ir: model.IR, computed: set[str]) -> model.IR:
    """Each value read from the function that writes it (model.Written): that function's value, one
    with its occurrence in the writer when the step computes the writer (``computed``), else the
    reader's own, whose ``??`` do not count (the writer's step counts them)."""
    if isinstance(ir, model.Written):
        value = _resolve_written(ir.value, computed)
        return value if ir.function in computed else _uncounted(value)
    return _rebuild(ir, [_resolve_written(c, computed) for c in model.children(ir)])


def _uncounted(ir: model.IR) -> model.IR:
    children = [_uncounted(c) for c in model.children(ir)]
    if isinstance(ir, model.Coalesce):
        return model.Coalesce(children[0], children[1], span=ir.span, also=ir.also, counted=False)
    return _rebuild(ir, children)


class Lowering:
    """Turns expressions into named temporaries and expressions on one spec line each (see the
    module docstring). ``counts`` says how often each value occurs in what is lowered: a value that
    occurs more than once is computed once; ``named`` gives the spec's names of values."""

    def __init__(self, counts: Counter | None = None,
                 named: dict[model.IR, tuple[str, str]] | None = None) -> None:
        self.counts: Counter = counts if counts is not None else Counter()
        self.named = named or {}
        self.slots: dict[model.IR, str] = {}
        self.temps: list[Temp] = []
        self._anonymous = 0

    def take_temps(self) -> tuple[Temp, ...]:
        """The temporaries made since the last call, in evaluation order."""
        temps, self.temps = tuple(self.temps), []
        return temps

    def expression(self, ir: model.IR, line: int | None = None) -> model.IR:
        """``ir`` rendered on ``line`` (its own, by default): what is written on another line is
        a named temporary of its own."""
        return self._render(ir, ir.span.line if line is None else line, False)

    def _render(self, ir: model.IR, line: int, checked: bool) -> model.IR:
        if ir in self.slots:
            return model.Ref("local", self.slots[ir], span=ir.span)
        if isinstance(ir, _ATOMIC):
            return ir
        own = ir.span.line
        if isinstance(ir, model.Conditional):  # its branches are evaluated only when taken
            out: model.IR = model.Conditional(self._render(ir.condition, own, False), self._branch(ir.then),
                                              self._branch(ir.otherwise), span=ir.span)
        else:
            out = _rebuild(ir, [self._render(c, own, chk) for c, chk in zip(model.children(ir), _checked(ir))])
        if not (self.counts[ir] > 1 or ir in self.named or checked or own != line):
            return out
        if ir in self.named:
            slot, symbol = self.named[ir]
        else:
            self._anonymous += 1
            slot, symbol = f"t_{self._anonymous}", None
        self.slots[ir] = slot
        self.temps.append(Temp(slot, out, symbol))
        return model.Ref("local", slot, span=ir.span)


    def _branch(self, ir: model.IR) -> model.IR:
        """A branch of a conditional, evaluated only when taken: nothing of it becomes a temporary
        of the step (values the step computed before it are read by name), and the operand of a
        None test is bound where the test evaluates it (:class:`model.Bind`). So a branch is one
        expression, located at the conditional's line."""
        if ir in self.slots:
            return model.Ref("local", self.slots[ir], span=ir.span)
        if isinstance(ir, _ATOMIC):
            return ir
        return _rebuild(ir, [self._bound(c) if chk else self._branch(c) for c, chk in zip(model.children(ir), _checked(ir))])

    def _bound(self, ir: model.IR) -> model.IR:
        value = self._branch(ir)
        if isinstance(value, (model.Ref, model.Lit)):
            return value
        self._anonymous += 1
        return model.Bind(f"t_{self._anonymous}", value, span=ir.span)


def fuse(name: str, functions: tuple[model.FunctionDef, ...]) -> Step:
    """The step ``name`` computing ``functions`` from one snapshot."""
    writes: list[tuple[model.StatementDef, model.IR]] = []
    named: dict[model.IR, tuple[str, str]] = {}  # values the spec names -> (slot, symbol)
    computed = {fn.slot for fn in functions}
    for fn in functions:
        env: dict[str, model.IR] = {}
        for st in fn.statements:
            value = _substitute(_resolve_written(st.value, computed), env)
            if st.kind != "local":
                writes.append((st, value))
                continue
            env[st.slot] = value
            if isinstance(value, _SHAREABLE) and value not in named:
                taken = {slot for slot, _ in named.values()}
                slot, k = st.slot, 2
                while slot in taken:  # the same name for different values in two functions
                    slot, k = f"{st.slot}_{k}", k + 1
                named[value] = (slot, st.symbol)

    shared = _share_coalesces([value for _, value in writes], named)
    if shared:
        writes, named = _merged(writes, named, shared)
    # values the step evaluates at every step (its temporaries, its writes) that differ only in
    # where their ``??`` are written (^0_O P_c of a predictive servo, in ^{c,e}f and ^{c,c}f):
    # one value, each ``??`` in it counting the sites of the same ``??`` in the others; what is
    # computed from them becomes equal and is shared in turn
    while True:
        lowering, values = _lower(writes, named)
        shared = _share_evaluated(list(lowering.slots) + [value for _, value in writes])
        if not shared:
            break
        writes, named = _merged(writes, named, shared)
    rendered = tuple(Write(st.kind, st.slot, _at_own_line(v, st.span), st.symbol, st.span)
                     for (st, _), v in zip(writes, values))
    return Step(name, tuple(fn.slot for fn in functions), lowering.take_temps(), rendered)


def _merged(writes: list, named: dict, shared: dict) -> tuple[list, dict]:
    """The writes and named values with the values in ``shared`` replaced (the first name kept)."""
    renamed: dict[model.IR, tuple[str, str]] = {}
    for value, slot_symbol in named.items():
        renamed.setdefault(_replace(value, shared), slot_symbol)
    return [(st, _replace(value, shared)) for st, value in writes], renamed


def _lower(writes: list, named: dict) -> tuple[Lowering, list[model.IR]]:
    """The lowering of the writes' values (each value counted where it occurs) and what they become."""
    counts: Counter = Counter()

    def count(ir: model.IR) -> None:
        counts[ir] += 1
        if counts[ir] == 1:
            for c in model.children(ir):
                count(c)

    for _, value in writes:
        count(value)
    lowering = Lowering(counts, named)
    return lowering, [lowering.expression(value, st.span.line) for st, value in writes]


_NOWHERE = Span("", 0, 0, 0, 0)


def _strip(ir: model.IR, memo: dict[model.IR, model.IR]) -> model.IR:
    """``ir`` with every ``??`` at one place: equal for values that differ only in where their ``??`` are.
    ``memo``: the values already stripped (the values of a step share their subexpressions)."""
    done = memo.get(ir)
    if done is not None:
        return done
    if isinstance(ir, model.Coalesce):
        done = model.Coalesce(_strip(ir.value, memo), _strip(ir.default, memo), span=_NOWHERE, counted=ir.counted)
    else:
        done = _rebuild(ir, [_strip(c, memo) for c in model.children(ir)])
    memo[ir] = done
    return done


def _has_coalesce(ir: model.IR, memo: dict[model.IR, bool]) -> bool:
    found = memo.get(ir)
    if found is None:
        found = memo[ir] = isinstance(ir, model.Coalesce) or any(_has_coalesce(c, memo) for c in model.children(ir))
    return found


def _coalesces(ir: model.IR, out: list[model.Coalesce]) -> list[model.Coalesce]:
    """The ``??`` in ``ir``, in pre-order."""
    if isinstance(ir, model.Coalesce):
        out.append(ir)
    for c in model.children(ir):
        _coalesces(c, out)
    return out


def _with_sites(ir: model.IR, extra: dict[int, tuple[Span, ...]], counter: list[int]) -> model.IR:
    """``ir`` with the k-th ``??`` (pre-order) also counting ``extra[k]``."""
    if isinstance(ir, model.Coalesce):
        k = counter[0]
        counter[0] += 1
        value = _with_sites(ir.value, extra, counter)
        default = _with_sites(ir.default, extra, counter)
        return model.Coalesce(value, default, span=ir.span, also=ir.also + extra.get(k, ()), counted=ir.counted)
    return _rebuild(ir, [_with_sites(c, extra, counter) for c in model.children(ir)])


def _descendants(ir: model.IR, out: set) -> set:
    for c in model.children(ir):
        out.add(c)
        _descendants(c, out)
    return out


def _share_evaluated(evaluated: list[model.IR]) -> dict[model.IR, model.IR]:
    """One value for the values the step evaluates at every step (``evaluated``: its temporaries,
    computed in sequence, and its writes) that are equal but for where their ``??`` are written.
    Each ``??`` of the one kept counts the sites of its counterparts: the same operands under the
    same conditions, so each of them would have fallen back at the same steps. The smallest such
    values are merged first: what contains them is equal once they are (the caller lowers again)."""
    groups: dict[model.IR, list[model.IR]] = {}
    stripped: dict[model.IR, model.IR] = {}
    has_coalesce: dict[model.IR, bool] = {}
    for ir in evaluated:
        if not isinstance(ir, _ATOMIC) and _has_coalesce(ir, has_coalesce):
            members = groups.setdefault(_strip(ir, stripped), [])
            if ir not in members:
                members.append(ir)
    mapping: dict[model.IR, model.IR] = {}
    for key in sorted((k for k, g in groups.items() if len(g) > 1), key=lambda k: len(_descendants(k, set()))):
        group = groups[key]
        if any(_descendants(ir, set()) & mapping.keys() for ir in group):
            continue  # it contains a value merged now: the next round sees it again
        first, *others = group
        extra: dict[int, tuple[Span, ...]] = {}
        for other in others:
            for k, c in enumerate(_coalesces(other, [])):
                extra[k] = extra.get(k, ()) + (c.span, *c.also)
        merged = _with_sites(first, extra, [0])
        for ir in group:
            mapping[ir] = merged
    return mapping


def function_steps(element: model.ElementDef) -> tuple[Step, ...]:
    """Each transition function of the element as a step of its own."""
    return tuple(fuse(fn.slot, (fn,)) for fn in element.functions)


def fused_steps(element: model.ElementDef) -> tuple[Step, ...]:
    """One step for a virtual effector or receptor, one per behaviour for a control subsystem; a
    step of a single function is that function's own step (the generated table names it)."""
    if not element.functions:
        return ()
    by_slot = {fn.slot: fn for fn in element.functions}
    groups = [(f"step_{b.name}", tuple(by_slot[s] for s in b.functions)) for b in element.behaviours] \
        if element.behaviours else [("step", element.functions)]
    return tuple(fuse(name, fns) for name, fns in groups if len(fns) > 1)


def step_table(element: model.ElementDef) -> tuple[tuple[str, str], ...]:
    """(behaviour, or "" for all functions) -> the method that computes it."""
    if not element.functions:
        return ()
    if element.behaviours:
        return tuple((b.name, b.functions[0] if len(b.functions) == 1 else f"step_{b.name}")
                     for b in element.behaviours if b.functions)
    return (("", element.functions[0].slot if len(element.functions) == 1 else "step"),)
