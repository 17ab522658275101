"""What an agent's document says, as blocks that both the LaTeX and the HTML writer set.

Text is plain; :class:`Math` pieces are LaTeX math. Long equations are broken into lines here
(measured with mathtext, whose Computer Modern widths are close to LaTeX's), so both documents
break them alike.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Union

from . import document as doc
from . import notation as nt
from .svg import measure

#: Widest line of an equation, in points at 10 pt: the article class's text width is 345 pt.
LINE_LIMIT = 300.0


@dataclass(frozen=True)
class Math:
    tex: str


@dataclass(frozen=True)
class Linked:
    """A formula that names something the document has a section for (``anchor``): a link in HTML."""

    math: Math
    anchor: str


Inline = Union[str, Math, Linked]


@dataclass(frozen=True)
class Heading:
    level: int  # 1 section, 2 subsection
    parts: tuple[Inline, ...]
    anchor: str = ""  # an id for links to it (HTML), a label (LaTeX)


@dataclass(frozen=True)
class Para:
    parts: tuple[Inline, ...]


@dataclass(frozen=True)
class Items:
    items: tuple[tuple[Inline, ...], ...]
    anchors: tuple[str, ...] = ()  # one per item, when they are linked to


@dataclass(frozen=True)
class Table:
    header: tuple[str, ...]
    rows: tuple[tuple[tuple[Inline, ...], ...], ...]


@dataclass(frozen=True)
class EqRow:
    lhs: str
    rel: str  # = or :
    lines: tuple[str, ...]  # the right side, broken into lines


@dataclass(frozen=True)
class Equations:
    rows: tuple[EqRow, ...]


@dataclass(frozen=True)
class Figure:
    file: str
    caption: tuple[Inline, ...]


Block = Union[Heading, Para, Items, Table, Equations, Figure]


def _width(tex: str) -> float:
    return measure(tex, 10.0).width


def equation(lhs: str, rel: str, pieces: list[nt.Piece]) -> EqRow:
    return EqRow(lhs, rel, tuple(nt.break_lines(pieces, _width, LINE_LIMIT, _width(lhs + " " + rel + " "))))


def row_formulas(row: EqRow) -> list[str]:
    """Each line of an equation as a formula of its own (the first with its left side)."""
    first = f"{row.lhs} {row.rel} {row.lines[0]}"
    return [first] + [r"\quad " + line for line in row.lines[1:]]


def formulas(blocks: list[Block]) -> list[str]:
    """Every formula the blocks set, for the mathtext test."""
    out: list[str] = []

    def inline(parts):
        out.extend(p.tex if isinstance(p, Math) else p.math.tex for p in parts if isinstance(p, (Math, Linked)))

    for b in blocks:
        if isinstance(b, (Heading, Para, Figure)):
            inline(b.parts if not isinstance(b, Figure) else b.caption)
        elif isinstance(b, Items):
            for item in b.items:
                inline(item)
        elif isinstance(b, Table):
            for cells in b.rows:
                for cell in cells:
                    inline(cell)
        elif isinstance(b, Equations):
            for row in b.rows:
                out.extend(row_formulas(row))
    return out


def file_stem(s: doc.Sym) -> str:
    """``a_1`` -> ``a_1``; ``^{c,e}f_{1,3}`` -> ``f_c_e_1_3`` (case matters: ``f_e_E`` is not ``f_e_e``)."""
    parts = [s.main] + list(s.ls) + list(s.rb)
    return "_".join(p.replace("'", "prime") for p in parts)


def _duration(us: int) -> str:
    return f"{us / 1000:g} ms" if us % 1000 == 0 or us >= 1000 else f"{us} us"


def _peer_of(element: doc.Element, b: doc.Buffer, agent: doc.Agent) -> tuple[Inline, ...]:
    for ln in agent.links:
        if ln.consumer == element.sym and ln.input == b.sym:
            return ("from ", Math(nt.symbol_tex(ln.producer)))
        if ln.producer == element.sym and ln.output == b.sym:
            return ("to ", Math(nt.symbol_tex(ln.consumer)))
    for t in agent.transmissions:
        if t.element == element.sym and t.buffer == b.sym:
            return _transmission_peer(t)
    return ("not connected",)


def _transmission_peer(t: doc.Transmission) -> tuple[Inline, ...]:
    """``from ^T_y c_{2,1} of c_2 in a_2``; a peer agent not among the specs read is named as such."""
    where: tuple[Inline, ...] = (Math(nt.symbol_tex(t.peer_buffer)), " of ", Math(nt.symbol_tex(t.peer_element)),
                                 " in ", Math(nt.symbol_tex(t.peer)))
    head = "from " if t.direction == "input" else "to "
    if t.connected:
        return (head,) + where
    return (head,) + where + (" (not among the specs read)",)


def function_anchor(f: doc.Sym) -> str:
    """The id of a function's section: its figure's name, ``f_c_e_1_3`` (unique over the specs read)."""
    return file_stem(f)


def behaviour_anchor(agent: doc.Agent, element: doc.Element, name: str) -> str:
    return f"behaviour-{file_stem(agent.sym)}-{file_stem(element.sym)}-{name}"


def task_anchor(agent: doc.Agent, element: doc.Element, task: doc.Task) -> str:
    return f"task-{file_stem(agent.sym)}-{file_stem(element.sym)}-{task.name}"


def task_file(agent: doc.Agent, element: doc.Element, task: doc.Task) -> str:
    """The state machine figure of a task: ``a_1-c_1-track_ball.svg``."""
    return f"{file_stem(agent.sym)}-{file_stem(element.sym)}-{task.name}.svg"


def agent_blocks(spec: doc.Spec, agent: doc.Agent) -> list[Block]:
    blocks: list[Block] = [Para((
        "Agent ", Math(nt.symbol_tex(agent.sym)), f" of {spec.file}, in the notation of ",
        "Specification of visual servo structures (PAR 2/2012). Every function reads its element's input "
        "buffers and memory at instant ", Math("i"), " and writes output buffers and memory for instant ",
        Math("i+1"), ". ", Math(r"a \ \mathrm{??}\ b"), " is ", Math("a"), ", or ", Math("b"),
        " where ", Math("a"), " is none (", Math(nt.KEYWORD_TEX["none"]), "); ", Math(nt.KEYWORD_TEX["period"]),
        " is the period of the element computing it; juxtaposition composes transformations."))]
    blocks.append(Figure(f"{file_stem(agent.sym)}-structure.svg", (
        "Structure of ", Math(nt.symbol_tex(agent.sym)), ": real effectors and receptors at the bottom, "
        "virtual ones above, the control subsystem on top.")))
    blocks.append(Heading(1, ("Elements and buffers",)))
    for e in agent.elements:
        blocks.extend(_element_blocks(e, agent))
    blocks.extend(_link_blocks(agent))
    blocks.append(Heading(1, ("Transition functions",)))
    for e in agent.elements:
        blocks.extend(_element_function_blocks(e))
    blocks.extend(_behaviour_blocks(agent))
    blocks.extend(_invariant_blocks(agent))
    for e in agent.elements:
        for t in e.tasks:
            blocks.extend(_task_blocks(agent, e, t))
    blocks.extend(_spec_blocks(spec))
    return blocks


def _link_blocks(agent: doc.Agent) -> list[Block]:
    """The links inside the agent, then those to other agents (its transmission buffers)."""
    items: list[tuple[Inline, ...]] = [
        (Math(nt.symbol_tex(ln.output) + r" \rightarrow " + nt.symbol_tex(ln.input)),
         " (", Math(nt.symbol_tex(ln.producer)), " to ", Math(nt.symbol_tex(ln.consumer)), ")") for ln in agent.links]
    for t in agent.transmissions:
        ours, theirs = Math(nt.symbol_tex(t.element)), Math(nt.symbol_tex(t.peer_element))
        where: tuple[Inline, ...] = (" of ", Math(nt.symbol_tex(t.peer)))
        source, target = (t.peer_buffer, t.buffer) if t.direction == "input" else (t.buffer, t.peer_buffer)
        ends = (theirs, *where, " to ", ours) if t.direction == "input" else (ours, " to ", theirs, *where)
        state = () if t.connected else ("; ", Math(nt.symbol_tex(t.peer)), " is not among the specs read")
        items.append((Math(nt.symbol_tex(source) + r" \rightarrow " + nt.symbol_tex(target)), " (", *ends, *state,
                      ")"))
    return [Heading(2, ("Links",)), Items(tuple(items))] if items else []


def _element_function_blocks(e: doc.Element) -> list[Block]:
    blocks: list[Block] = []
    for f in e.functions:
        blocks.extend(_function_blocks(f, e))
    if e.like is not None and e.like.functions:
        computes: list[Inline] = [Math(nt.symbol_tex(e.sym)), " computes "]
        blocks.append(Para(tuple(
            computes
            + _joined([Math(nt.symbol_tex(s)) for s in e.like.functions])
            + [": the functions of ", Math(nt.symbol_tex(e.like.base)), " with "]
            + _joined([Math(nt.symbol_tex(a) + r" \mapsto " + nt.symbol_tex(b)) for a, b in e.like.renamings])
            + ["."])))
    return blocks


def _behaviour_blocks(agent: doc.Agent) -> list[Block]:
    behaviours = [(e, b) for e in agent.elements for b in e.behaviours]
    if not behaviours:
        return []
    defined = {f.sym for e in agent.elements for f in e.functions}

    def fn(s: doc.Sym) -> Inline:
        return Linked(Math(nt.symbol_tex(s)), function_anchor(s)) if s in defined else Math(nt.symbol_tex(s))

    always = [f.sym for e in agent.elements if e.kind != "control_subsystem" for f in e.functions]
    always += [s for e in agent.elements if e.like is not None for s in e.like.functions]
    items = []
    for e, b in behaviours:
        head: list[Inline] = [Math(nt.escape_name(b.name)), " of ", Math(nt.symbol_tex(e.sym)), ": "]
        conditions: list[Inline] = []
        for name, value in b.conditions:  # evaluated on the instant-i values its functions read
            conditions += ["; ", name, ": ", Math(nt.expr_tex(value))]
        items.append(tuple(head + _joined([fn(s) for s in b.functions]) + conditions))
    blocks: list[Block] = [Heading(1, ("Behaviours",)),
                           Items(tuple(items), tuple(behaviour_anchor(agent, e, b.name) for e, b in behaviours))]
    if always:
        blocks.append(Para(tuple(["The virtual effectors and receptors compute all their functions in every "
                                  "behaviour: "] + _joined([fn(s) for s in always]) + ["."])))
    return blocks


def _invariant_blocks(agent: doc.Agent) -> list[Block]:
    invariants = [(e, i) for e in agent.elements for i in e.invariants]
    if not invariants:
        return []
    items = []
    for e, inv in invariants:
        line: list[Inline] = [Math(nt.escape_name(inv.name)), " of ", Math(nt.symbol_tex(e.sym))]
        if inv.behaviour:
            line += [" (behaviour ", Math(nt.escape_name(inv.behaviour)), ")"]
        line += [": ", Math(nt.expr_tex(inv.holds))]
        if inv.assume is not None:
            line += [", assuming ", Math(nt.expr_tex(inv.assume))]
        items.append(tuple(line))
    return [Heading(1, ("Invariants",)),
            Para(("Properties of one step of an element, over its inputs and memory at instant ", Math("i"),
                  " and its outputs and memory at ", Math("i+1"), "; each is required of the steps whose "
                  "snapshot satisfies its assumption.")),
            Items(tuple(items))]


def _task_blocks(agent: doc.Agent, e: doc.Element, t: doc.Task) -> list[Block]:
    def state(name: str) -> Inline:
        b = behaviour_anchor(agent, e, name)
        return Linked(Math(nt.escape_name(name)), b) if any(x.name == name for x in e.behaviours) \
            else Math(nt.escape_name(name))

    ends: list[Inline] = [", and ends in "] if t.finals else []
    ends += _joined([state(f) for f in t.finals])
    moves = []
    for tr in t.transitions:
        arrow: list[Inline] = [Math(nt.escape_name(tr.source) + r" \rightarrow " + nt.escape_name(tr.target))]
        if tr.on is not None:
            arrow += [" on ", tr.on]
        if tr.when is not None:
            arrow += [" when ", Math(nt.expr_tex(tr.when))]
        moves.append(tuple(arrow))
    return [Heading(1, ("Task ", Math(nt.escape_name(t.name)), " of ", Math(nt.symbol_tex(e.sym))),
                    task_anchor(agent, e, t)),
            Para(("It starts with ", state(t.initial), *ends,
                  ". A condition holding at instant ", Math("i"), " makes the step at ",
                  Math("i+1"), " run the next behaviour; the first transition written wins.")),
            Items(tuple(moves)),
            Figure(task_file(agent, e, t), ("The task ", Math(nt.escape_name(t.name)), " as a state machine: "
                                            "its behaviours as states, each transition labelled with the "
                                            "condition it waits on."))]


def _joined(parts: list[Inline], sep: str = ", ") -> list[Inline]:
    out: list[Inline] = []
    for n, p in enumerate(parts):
        if n:
            out.append(sep)
        out.append(p)
    return out


KIND_NAMES = {"control_subsystem": "Control subsystem", "virtual_effector": "Virtual effector",
              "virtual_receptor": "Virtual receptor", "real_effector": "Real effector",
              "real_receptor": "Real receptor"}


def _element_blocks(e: doc.Element, agent: doc.Agent) -> list[Block]:
    out: list[Block] = [Heading(2, (KIND_NAMES[e.kind] + " ", Math(nt.symbol_tex(e.sym))))]
    facts: list[Inline] = [f"Period {_duration(e.period_us)}"]
    if e.phase_us:
        facts.append(f", phase {_duration(e.phase_us)}")
    if e.device:
        facts.append(f"; device {e.device}")
    if e.like is not None:
        facts += ["; the definition of ", Math(nt.symbol_tex(e.like.base)), " with "]
        facts += _joined([Math(nt.symbol_tex(a) + r" \mapsto " + nt.symbol_tex(b)) for a, b in e.like.renamings])
    out.append(Para(tuple(facts) + (".",)))
    rows = []
    for b in e.buffers:
        age = f"within {_duration(b.max_age_us)}" if b.max_age_us is not None else ""
        if b.history_us is not None:
            age += ("; " if age else "") + f"history {_duration(b.history_us)}"
        rows.append(((Math(nt.symbol_tex(b.sym)),), (b.direction + " ",) + _peer_of(e, b, agent),
                     (Math(nt.type_tex(b.type)),), (age,)))
    out.append(Table(("buffer", "direction", "type", "age limit"), tuple(rows)))
    if e.memory is not None and e.fields:
        out.append(Para(("Memory ", Math(nt.symbol_tex(e.memory)), ": fields, types and initial values.")))
        out.append(Table(("field", "type"), tuple(((Math(nt.symbol_tex(f.name)),), (Math(nt.type_tex(f.type)),))
                                                  for f in e.fields)))
        out.append(Equations(tuple(equation(nt.symbol_tex(f.name), "=", nt.pieces(f.initial)) for f in e.fields)))
    if e.operations:
        out.append(Para(("Operations written in ", Math(nt.symbol_tex(e.sym)),
                         ": what its functions call, expanded where they call it (their figures show it so); "
                         "each reads the element's values at instant ", Math("i"), ".")))
        out.extend(_written_blocks(e.operations))
    return out


def _signature_row(o: doc.Operation) -> EqRow:
    """An operation's signature as a formula: ``name : T_1 x ... -> R``."""
    params = [(nt.type_tex(t) + (r" \times " if n < len(o.params) - 1 else ""), 0) for n, (_, t) in enumerate(o.params)]
    return equation(nt.escape_name(o.name), ":", (params or [("()", 0)]) + [(r" \to " + nt.type_tex(o.result), 0)])


def _written_blocks(operations: tuple[doc.Operation, ...]) -> list[Block]:
    """Each operation written in the spec: its signature, then its named values and its result."""
    out: list[Block] = []
    for o in operations:
        params = ", ".join(nt.symbol_tex(p) for p, _ in o.params)
        head = nt.escape_name(o.name)
        rows = [_signature_row(o)]
        rows += [equation(nt.symbol_tex(name), "=", nt.pieces(value)) for name, value in o.values]
        assert o.value is not None
        rows.append(equation(f"{head}({params})", "=", nt.pieces(o.value)))
        out.append(Equations(tuple(rows)))
    return out


def _function_blocks(f: doc.Function, e: doc.Element) -> list[Block]:
    lhs, rhs = nt.signature_tex(f, e)
    out: list[Block] = [Heading(2, ("Function ", Math(nt.symbol_tex(f.sym)), " of ", Math(nt.symbol_tex(e.sym))),
                                function_anchor(f.sym)),
                        Equations((EqRow(lhs, "=", (rhs,)),))]
    out.append(Equations(tuple(equation(nt.target_tex(s), "=", nt.pieces(s.value)) for s in f.statements)))
    out.append(Table(("value", "type"), tuple(((Math(nt.target_tex(s)),), (Math(nt.type_tex(s.type)),))
                                              for s in f.statements)))
    out.append(Figure(f"{file_stem(f.sym)}.svg", ("Dataflow of ", Math(nt.symbol_tex(f.sym)),
                                                   f" ({f.location}).")))
    return out


def _type_pieces(text: str) -> list[nt.Piece]:
    """A type, breakable after ``opaque`` (whose path is long)."""
    parts = nt.type_tex(text).split(r"\ ")
    return [((r"\ " if n else "") + p, 0) for n, p in enumerate(parts)]


def _spec_blocks(spec: doc.Spec) -> list[Block]:
    out: list[Block] = []
    if spec.types:
        out.append(Heading(1, ("Types",)))
        out.append(Equations(tuple(equation(nt.symbol_tex(t.name), "=", _type_pieces(t.type)) for t in spec.types)))
    if spec.operations:
        out.append(Heading(1, ("Operations",)))
        out.append(Para(("The blocks of the dataflow diagrams: each operation's parameters and result, "
                         "frames included (", Math("?a"), " is a frame variable).",)))
        out.append(Equations(tuple(_signature_row(o) for o in spec.operations if o.value is None)))
        written = tuple(o for o in spec.operations if o.value is not None)
        if written:
            out.append(Para(("Written in the spec, and expanded where they are called:",)))
            out.extend(_written_blocks(written))
    if spec.constants:
        out.append(Heading(1, ("Constants",)))
        out.append(Table(("constant", "type"), tuple(((Math(nt.symbol_tex(c.sym)),), (Math(nt.type_tex(c.type)),))
                                                     for c in spec.constants)))
        out.append(Equations(tuple(equation(nt.symbol_tex(c.sym), "=", nt.pieces(c.value)) for c in spec.constants)))
    return out
