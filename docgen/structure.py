"""The structure figure of an agent, in the style of the paper's Figs. 2-3.

Real effectors and receptors at the bottom, virtual effectors and receptors above them, the control
subsystem on top; each element's buffers sit on the side that faces their peer, and every link runs
from an output buffer to the input buffer it feeds. Each element shows its memory and its transition
functions. Written as SVG and as Graphviz DOT.
"""
from __future__ import annotations

from dataclasses import dataclass

from . import document as doc
from . import dot
from . import notation as nt
from .layout import spread
from .svg import Canvas, measure

ROWS = {"control_subsystem": 0, "virtual_effector": 1, "virtual_receptor": 1, "real_effector": 2,
        "real_receptor": 2}
KIND_ORDER = ["control_subsystem", "virtual_effector", "virtual_receptor", "real_effector", "real_receptor"]
FILL = {0: "#eef2fb", 1: "#f6f6f6", 2: "#e8e8e8"}
BUFFER_SIZE, LABEL_SIZE, SMALL, PEER_SIZE = 9.0, 13.0, 8.0, 11.0
BUF_PAD, BUF_GAP, ROW_GAP, ELEMENT_GAP, MARGIN = 4.0, 10.0, 64.0, 28.0, 16.0


@dataclass
class _Buffer:
    buffer: doc.Buffer
    side: str  # top | bottom
    width: float
    height: float
    x: float = 0.0
    y: float = 0.0  # centre, on the element's edge


@dataclass
class _Element:
    element: doc.Element
    row: int
    width: float
    height: float
    lines: list[tuple[str, float, bool]]  # (tex, size, framed) inside the box, top to bottom
    buffers: list[_Buffer]
    x: float = 0.0  # centre
    y: float = 0.0  # top


def _function_syms(e: doc.Element) -> tuple[doc.Sym, ...]:
    return e.like.functions if e.like is not None else tuple(f.sym for f in e.functions)


def _partners(agent: doc.Agent) -> dict[tuple[str, str], tuple[str, str]]:
    """(element, buffer) -> (element, buffer) at the other end of its link."""
    out = {}
    for ln in agent.links:
        out[(ln.producer.spec, ln.output.spec)] = (ln.consumer.spec, ln.input.spec)
        out[(ln.consumer.spec, ln.input.spec)] = (ln.producer.spec, ln.output.spec)
    return out


def _side(e: doc.Element, b: doc.Buffer, partners, rows: dict[str, int]) -> str:
    """The side of its element a buffer sits on: the one facing its partner."""
    row = ROWS[e.kind]
    peer = partners.get((e.sym.spec, b.sym.spec))
    if peer is not None:
        return "top" if rows[peer[0]] < row else "bottom"
    # by its peer letter: the control subsystem and other agents (T) are above, hardware below
    return "top" if row == 2 or b.peer == "T" or (row == 1 and b.peer == "c") else "bottom"


def _measure_element(e: doc.Element, partners, rows: dict[str, int]) -> _Element:
    row = ROWS[e.kind]
    lines = [(nt.symbol_tex(e.sym), LABEL_SIZE, False)]
    if e.memory is not None:  # the memory, in a box of its own
        lines.append((nt.symbol_tex(e.memory), BUFFER_SIZE, True))
    fns = _function_syms(e)
    for k in range(0, len(fns), 3):  # three to a line
        lines.append((r",\ ".join(nt.symbol_tex(f) for f in fns[k:k + 3]), SMALL, False))
    buffers = []
    for b in e.buffers:
        box = measure(nt.symbol_tex(b.sym), BUFFER_SIZE)
        buffers.append(_Buffer(b, _side(e, b, partners, rows), box.width + 2 * BUF_PAD, box.total + 2 * BUF_PAD))
    inner = max(measure(t, s).width for t, s, _ in lines) + 24
    sides = [sum(b.width for b in buffers if b.side == side) + BUF_GAP * (1 + sum(b.side == side for b in buffers))
             for side in ("top", "bottom")]
    height = sum(measure(t, s).total + (14 if framed else 6) for t, s, framed in lines) + 2 * 14
    return _Element(e, row, max(inner, *sides), height, lines, buffers)


@dataclass
class _Peer:
    """Another agent at the other end of transmission buffers: a box above the control subsystem
    with the peer's buffers on its lower edge, each linked to its transmission buffer here."""

    agent: doc.Sym
    element: doc.Sym
    buffers: list[_Buffer]  # the peer's buffers (direction as the peer declares it)
    ends: list[tuple[str, str]]  # (element, buffer) of this agent each of them is linked to
    width: float
    height: float
    x: float = 0.0  # centre
    y: float = 0.0  # top


def _peers(agent: doc.Agent) -> list[_Peer]:
    """One box per other agent that transmission buffers link this one to (when both are read)."""
    out: dict[str, _Peer] = {}
    for t in agent.transmissions:
        if not t.connected:
            continue
        box = measure(nt.symbol_tex(t.peer_buffer), BUFFER_SIZE)
        buf = _Buffer(doc.Buffer(t.peer_buffer, "output" if t.direction == "input" else "input", "T", "", None), "bottom",
                      box.width + 2 * BUF_PAD, box.total + 2 * BUF_PAD)
        peer = out.setdefault(t.peer.spec, _Peer(t.peer, t.peer_element, [], [], 0.0, 0.0))
        peer.buffers.append(buf)
        peer.ends.append((t.element.spec, t.buffer.spec))
    for peer in out.values():
        label = measure(_peer_label(peer), PEER_SIZE)
        peer.width = max(label.width + 24, sum(b.width for b in peer.buffers) + BUF_GAP * (len(peer.buffers) + 1))
        peer.height = label.total + 2 * 12
    return list(out.values())


def _peer_label(peer: _Peer) -> str:
    return nt.symbol_tex(peer.element) + r"\ \mathrm{of}\ " + nt.symbol_tex(peer.agent)


def _place_columns(in_row: list[list[_Element]], neighbours: dict[str, list[str]], by_spec) -> None:
    """The middle row side by side, the others under or over what they are linked to."""
    x = 0.0
    for b in in_row[1]:
        b.x = x + b.width / 2
        x += b.width + ELEMENT_GAP
    placed = set(id(b) for b in in_row[1])
    for r in (2, 0):
        def target(b, r=r):
            xs = [by_spec[n].x for n in neighbours[b.element.sym.spec] if id(by_spec[n]) in placed]
            return sum(xs) / len(xs) if xs else 0.0
        row = sorted(in_row[r], key=target)
        for b, cx in zip(row, spread([target(b) for b in row], [b.width for b in row], ELEMENT_GAP)):
            b.x = cx
        in_row[r] = row
        placed.update(id(b) for b in row)


def _place_rows(in_row: list[list[_Element]], y: float) -> float:
    heights = [max((b.height for b in row), default=0.0) for row in in_row]
    for r, row in enumerate(in_row):
        for b in row:
            b.y = y + (heights[r] - b.height) / 2
        y += heights[r] + (ROW_GAP if r < 2 else 0)
    return y


def _place_buffers(in_row: list[list[_Element]], partners, by_spec) -> None:
    """The upper rows' first, each side ordered by where its partner (or peer) is."""
    for row in in_row:
        for b in row:
            for side in ("top", "bottom"):
                bufs = [u for u in b.buffers if u.side == side]

                def key(u, b=b):
                    p = partners.get((b.element.sym.spec, u.buffer.sym.spec))
                    if p is None:
                        return b.x
                    other = by_spec[p[0]]
                    placed_buf = next((v for v in other.buffers if v.buffer.sym.spec == p[1] and v.x), None)
                    return placed_buf.x if placed_buf is not None else other.x
                bufs.sort(key=key)
                _line_up(bufs, b.x, b.y if side == "top" else b.y + b.height)


def _line_up(bufs: list[_Buffer], centre: float, y: float) -> None:
    total = sum(u.width for u in bufs) + BUF_GAP * (len(bufs) - 1)
    bx = centre - total / 2
    for u in bufs:
        u.x = bx + u.width / 2
        u.y = y
        bx += u.width + BUF_GAP


def _place_peers(peers: list[_Peer], index: dict[tuple[str, str], _Buffer], y: float) -> None:
    """Each peer over the buffers it is linked to, its own buffers in their order."""
    def over(p: _Peer) -> float:
        return sum(index[e].x for e in p.ends) / len(p.ends)
    peers.sort(key=over)
    for p, cx in zip(peers, spread([over(p) for p in peers], [p.width for p in peers], ELEMENT_GAP)):
        p.x, p.y = cx, y
        order = sorted(range(len(p.buffers)), key=lambda k: index[p.ends[k]].x)
        p.buffers[:], p.ends[:] = [p.buffers[k] for k in order], [p.ends[k] for k in order]
        _line_up(p.buffers, p.x, p.y + p.height)


def _layout(agent: doc.Agent) -> tuple[list[_Element], list[_Peer], float, float]:
    partners = _partners(agent)
    rows = {e.sym.spec: ROWS[e.kind] for e in agent.elements}
    boxes = [_measure_element(e, partners, rows) for e in agent.elements]
    by_spec = {b.element.sym.spec: b for b in boxes}
    neighbours: dict[str, list[str]] = {b.element.sym.spec: [] for b in boxes}
    for ln in agent.links:
        neighbours[ln.producer.spec].append(ln.consumer.spec)
        neighbours[ln.consumer.spec].append(ln.producer.spec)
    in_row = [sorted((b for b in boxes if b.row == r), key=lambda b: KIND_ORDER.index(b.element.kind))
              for r in range(3)]
    _place_columns(in_row, neighbours, by_spec)
    peers = _peers(agent)
    top = 2 * MARGIN + 22  # room for the agent's name
    peer_height = max((p.height + ROW_GAP for p in peers), default=0.0)
    y = _place_rows(in_row, top + peer_height)
    _place_buffers(in_row, partners, by_spec)
    _place_peers(peers, {(b.element.sym.spec, u.buffer.sym.spec): u for b in boxes for u in b.buffers}, top)
    left = min([b.x - b.width / 2 for b in boxes] + [p.x - p.width / 2 for p in peers], default=0.0)
    shift = 2 * MARGIN - left
    for b in boxes:
        b.x += shift
        for u in b.buffers:
            u.x += shift
    for p in peers:
        p.x += shift
        for u in p.buffers:
            u.x += shift
    width = max([b.x + b.width / 2 for b in boxes] + [p.x + p.width / 2 for p in peers], default=0.0) + 2 * MARGIN
    return boxes, peers, width, y + 2 * MARGIN


def to_svg(agent: doc.Agent) -> str:
    return draw(agent).to_string()


def draw(agent: doc.Agent) -> Canvas:
    """The figure, drawn once for its SVG and its PDF."""
    boxes, peers, width, height = _layout(agent)
    canvas = Canvas(width, height, f"structure of agent {agent.sym.spec}")
    canvas.rect(MARGIN, MARGIN, width - 2 * MARGIN, height - 2 * MARGIN, fill="none", rx=12, dash="6,4")
    canvas.math(nt.symbol_tex(agent.sym), MARGIN + 20, MARGIN + 14, LABEL_SIZE)
    for b in boxes:
        _draw_element(canvas, b)
    index = {(b.element.sym.spec, u.buffer.sym.spec): u for b in boxes for u in b.buffers}
    for ln in agent.links:
        canvas.open_group("link", f"{ln.output.spec} -> {ln.input.spec}", producer=ln.producer.spec,
                          consumer=ln.consumer.spec)
        canvas.curve([_end(index[(ln.producer.spec, ln.output.spec)]), _end(index[(ln.consumer.spec, ln.input.spec)])],
                     horizontal=False)
        canvas.close_group()
    for p in peers:
        _draw_peer(canvas, p, index)
    for b in boxes:
        for u in b.buffers:
            canvas.open_group("buffer " + u.buffer.direction, u.buffer.sym.spec, element=b.element.sym.spec,
                              direction=u.buffer.direction)
            _draw_buffer(canvas, u)
            canvas.close_group()
    return canvas


def _end(u: _Buffer) -> tuple[float, float]:
    """Where a link meets a buffer: its outer edge."""
    return u.x, u.y - u.height / 2 if u.side == "top" else u.y + u.height / 2


def _draw_buffer(canvas: Canvas, u: _Buffer) -> None:
    canvas.rect(u.x - u.width / 2, u.y - u.height / 2, u.width, u.height,
                fill="#e8f0fb" if u.buffer.direction == "input" else "#fff")
    canvas.math(nt.symbol_tex(u.buffer.sym), u.x, u.y, BUFFER_SIZE)


def _draw_element(canvas: Canvas, b: _Element) -> None:
    e = b.element
    canvas.open_group("element " + e.kind, e.sym.spec, kind=e.kind, spec=e.sym.spec)
    canvas.rect(b.x - b.width / 2, b.y, b.width, b.height, fill=FILL[b.row], rx=8)
    y = b.y + 14
    for tex, size, framed in b.lines:
        box = measure(tex, size)
        if framed:
            canvas.rect(b.x - box.width / 2 - 6, y, box.width + 12, box.total + 8, fill="#fdf3dc", dash="3,2")
            canvas.math(tex, b.x, y + 4 + box.total / 2, size)
            y += box.total + 14
            continue
        canvas.math(tex, b.x, y + box.total / 2 + 3, size)
        y += box.total + 6
    canvas.close_group()


def _draw_peer(canvas: Canvas, p: _Peer, index: dict[tuple[str, str], _Buffer]) -> None:
    """The other agent, dashed, and each transmission from its buffer to ours (or back)."""
    canvas.open_group("peer-agent", p.agent.spec, agent=p.agent.spec, element=p.element.spec)
    canvas.rect(p.x - p.width / 2, p.y, p.width, p.height, fill="#fafafa", rx=8, dash="5,3")
    canvas.math(_peer_label(p), p.x, p.y + (p.height - p.buffers[0].height / 2) / 2, PEER_SIZE)
    canvas.close_group()
    for u, end in zip(p.buffers, p.ends):
        ours = index[end]
        theirs = (u.x, u.y + u.height / 2)
        source, target = (theirs, _end(ours)) if u.buffer.direction == "output" else (_end(ours), theirs)
        canvas.open_group("transmission", f"{u.buffer.sym.spec} of {p.agent.spec} - {end[1]}", agent=p.agent.spec,
                          peer=u.buffer.sym.spec, buffer=end[1], connected="true")
        canvas.curve([source, target], horizontal=False)
        canvas.close_group()
        canvas.open_group("peer-buffer " + u.buffer.direction, u.buffer.sym.spec, agent=p.agent.spec,
                          direction=u.buffer.direction)
        _draw_buffer(canvas, u)
        canvas.close_group()


def _element_id(e: doc.Element) -> str:
    return "element " + e.sym.spec


def to_dot(agent: doc.Agent) -> str:
    """Graphviz DOT, top to bottom as the paper draws it: one cluster per element, its buffers facing
    up above a node for the element (and its memory) and those facing down below it; ranks by kind
    (other agents, then the control subsystem, the virtual effectors and receptors, the real ones),
    each a ``rank=same`` subgraph; every link an edge from the upper buffer to the lower one, its
    arrow at the consumer (``dir=back`` where data flows up)."""
    partners = _partners(agent)
    rows = {e.sym.spec: ROWS[e.kind] for e in agent.elements}
    lines = [f"digraph {dot.quote(agent.sym.spec)} {{", "  rankdir=TB; newrank=true; compound=true; ranksep=0.35;",
             "  node [shape=box, fontsize=10];"]
    ranks: dict[tuple[int, str], list[str]] = {}
    for e in agent.elements:
        lines += _dot_element(e, partners, rows, ranks)
    for t in agent.transmissions:
        if t.connected:
            node = f"{t.peer.spec}: {t.peer_buffer.spec}"
            lines.append(f"  subgraph {dot.quote('cluster_' + t.peer.spec)} {{ label={dot.quote(t.peer.spec)}; "
                         f"texlbl={dot.tex(nt.symbol_tex(t.peer))}; style=dashed; "
                         f"{dot.quote(node)} [label={dot.quote(t.peer_buffer.spec)}, texlbl={dot.tex(nt.symbol_tex(t.peer_buffer))}]; }}")
            ranks.setdefault((-1, "bottom"), []).append(node)
    for (row, part), members in sorted(ranks.items(), key=lambda kv: (kv[0][0], RANK_PARTS.index(kv[0][1]))):
        lines.append(f"  {{ rank=same; {' '.join(dot.quote(m) + ';' for m in members)} }}  // {RANK_NAMES[row]}, {part}")
    lines += _dot_links(agent, partners, rows)
    lines.append("}")
    return "\n".join(lines) + "\n"


RANK_PARTS = ["top", "element", "bottom"]
RANK_NAMES = {-1: "other agents", 0: "control subsystem", 1: "virtual effectors and receptors",
              2: "real effectors and receptors"}


def _dot_element(e: doc.Element, partners, rows: dict[str, int], ranks: dict[tuple[int, str], list[str]]) -> list[str]:
    row = ROWS[e.kind]
    core = _element_id(e)
    out = [f"  subgraph {dot.quote('cluster_' + e.sym.spec)} {{",
           f"    label={dot.quote(e.sym.spec)}; texlbl={dot.tex(nt.symbol_tex(e.sym))}; class={dot.quote(e.kind)};",
           f"    {dot.quote(core)} [label={dot.quote(e.sym.spec)}, texlbl={dot.tex(nt.symbol_tex(e.sym))}, shape=box, "
           f"style=rounded, class={dot.quote(e.kind)}];"]
    ranks.setdefault((row, "element"), []).append(core)
    if e.memory is not None:
        out.append(f"    {dot.quote(e.memory.spec)} [label={dot.quote(e.memory.spec)}, style=dashed, "
                   f"texlbl={dot.tex(nt.symbol_tex(e.memory))}];")
        ranks[(row, "element")].append(e.memory.spec)
    for b in e.buffers:
        side = _side(e, b, partners, rows)
        out.append(f"    {dot.quote(b.sym.spec)} [label={dot.quote(b.sym.spec)}, texlbl={dot.tex(nt.symbol_tex(b.sym))}, "
                   f"class={dot.quote(b.direction)}];")
        ranks.setdefault((row, side), []).append(b.sym.spec)
        upper, lower = (b.sym.spec, core) if side == "top" else (core, b.sym.spec)
        out.append(f"    {dot.quote(upper)} -> {dot.quote(lower)} [style=invis];")
    return out + ["  }"]


def _dot_links(agent: doc.Agent, partners, rows: dict[str, int]) -> list[str]:
    out = []
    for ln in agent.links:
        if rows[ln.producer.spec] < rows[ln.consumer.spec]:  # data flows down
            out.append(f"  {dot.quote(ln.output.spec)} -> {dot.quote(ln.input.spec)};")
        else:
            out.append(f"  {dot.quote(ln.input.spec)} -> {dot.quote(ln.output.spec)} [dir=back];")
    for t in agent.transmissions:
        if t.connected:
            node = f"{t.peer.spec}: {t.peer_buffer.spec}"
            back = " [dir=back]" if t.direction == "output" else ""
            out.append(f"  {dot.quote(node)} -> {dot.quote(t.buffer.spec)}{back};")
    return out
