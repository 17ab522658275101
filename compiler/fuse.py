"""Pass: fuse the functions that run together into one step, computing shared work once.

The paper notes that the functions of one element may repeat computations and that optimisation
belongs to the implementation: ${}^{e,E}f_{1,1}$ and ${}^{e,e}f_{1,1}$ both solve the same inverse
kinematics. Since operations are pure functions of the snapshot at instant i, every expression that
occurs in several functions of one step (all functions of a virtual effector or receptor; one
behaviour of a control subsystem) is evaluated once. The per-function code is still generated, and
debug mode runs it instead, so each function can be checked on its own.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from . import model
from .source import Span

_SHAREABLE = (model.Op, model.Field, model.Coalesce, model.ListLit)


@dataclass(frozen=True)
class FusedStep:
    name: str  # method name: "step" or "step_<behaviour>"
    functions: tuple[str, ...]  # the function slots it replaces
    temps: tuple[tuple[str, model.IR, Span], ...]  # named values, in evaluation order
    writes: tuple[tuple[str, str, model.IR, Span], ...]  # (output|memory, slot, value, span)


def _substitute(ir: model.IR, env: dict[str, model.IR]) -> model.IR:
    if isinstance(ir, model.Ref):
        return env.get(ir.slot, ir) if ir.space == "local" else ir
    if isinstance(ir, model.Op):
        return model.Op(ir.function, tuple(_substitute(a, env) for a in ir.args), ir.lifted)
    if isinstance(ir, model.ListLit):
        return model.ListLit(tuple(_substitute(a, env) for a in ir.items), ir.kind)
    if isinstance(ir, model.Field):
        return model.Field(_substitute(ir.obj, env), ir.name, ir.lifted)
    if isinstance(ir, model.Coalesce):
        return model.Coalesce(_substitute(ir.value, env), _substitute(ir.default, env), ir.site)
    return ir


def _children(ir: model.IR) -> tuple[model.IR, ...]:
    if isinstance(ir, model.Op):
        return ir.args
    if isinstance(ir, model.ListLit):
        return ir.items
    if isinstance(ir, model.Field):
        return (ir.obj,)
    if isinstance(ir, model.Coalesce):
        return (ir.value, ir.default)
    return ()


def fuse(name: str, functions: tuple[model.FunctionDef, ...]) -> FusedStep:
    writes: list[tuple[str, str, model.IR, Span]] = []
    local_names: dict[model.IR, tuple[str, Span]] = {}
    for fn in functions:
        env: dict[str, model.IR] = {}
        for st in fn.statements:
            value = _substitute(st.value, env)
            if st.kind == "local":
                env[st.slot] = value
                if isinstance(value, _SHAREABLE) and value not in local_names:
                    taken = {n for n, _ in local_names.values()}
                    slot, k = st.slot, 2
                    while slot in taken:
                        slot, k = f"{st.slot}_{k}", k + 1
                    local_names[value] = (slot, st.span)
            else:
                writes.append((st.kind, st.slot, value, st.span))

    counts: Counter = Counter()

    def count(ir: model.IR) -> None:
        counts[ir] += 1
        if counts[ir] == 1:
            for c in _children(ir):
                count(c)

    for _, _, value, _ in writes:
        count(value)

    names: dict[model.IR, str] = {}
    temps: list[tuple[str, model.IR, Span]] = []
    anonymous = 0

    def render(ir: model.IR, span: Span) -> model.IR:
        nonlocal anonymous
        if ir in names:
            return model.Ref("local", names[ir])
        shared = isinstance(ir, _SHAREABLE) and (counts[ir] > 1 or ir in local_names)
        if isinstance(ir, model.Op):
            out: model.IR = model.Op(ir.function, tuple(render(a, span) for a in ir.args), ir.lifted)
        elif isinstance(ir, model.ListLit):
            out = model.ListLit(tuple(render(a, span) for a in ir.items), ir.kind)
        elif isinstance(ir, model.Field):
            out = model.Field(render(ir.obj, span), ir.name, ir.lifted)
        elif isinstance(ir, model.Coalesce):
            out = model.Coalesce(render(ir.value, span), render(ir.default, span), ir.site)
        else:
            return ir
        if not shared:
            return out
        if ir in local_names:
            slot, origin = local_names[ir]
        else:
            anonymous += 1
            slot, origin = f"t_{anonymous}", span
        names[ir] = slot
        temps.append((slot, out, origin))
        return model.Ref("local", slot)

    rendered = [(kind, slot, render(value, span), span) for kind, slot, value, span in writes]
    return FusedStep(name, tuple(fn.slot for fn in functions), tuple(temps), tuple(rendered))


def fused_steps(element: model.ElementDef) -> tuple[FusedStep, ...]:
    """One fused step for a virtual effector or receptor, one per behaviour for a control subsystem."""
    if not element.functions:
        return ()
    by_slot = {fn.slot: fn for fn in element.functions}
    if element.behaviours:
        return tuple(fuse(f"step_{b.name}", tuple(by_slot[s] for s in b.functions)) for b in element.behaviours)
    return (fuse("step", element.functions),)
