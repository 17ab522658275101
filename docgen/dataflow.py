"""One dataflow diagram per transition function, in the style of the paper's Figs. 5-11.

Input buffers and memory fields at instant i on the left, one block per operation or operator
(named with its symbol), the named intermediate values (``\\Theta_c``, ``{}^{0}_{E}T_c``) as labels
between blocks, and the output buffers and memory fields at i+1 on the right. Written as SVG (laid
out by :mod:`layout`) and as Graphviz DOT.
"""
from __future__ import annotations

from dataclasses import dataclass

from . import document as doc
from . import notation as nt
from .layout import LayoutNode, layered
from .svg import Canvas, measure

#: Graph roles, the layout role they take, and how they are drawn (fill colour, corner radius).
KINDS = {
    "input": ("source", "#e8f0fb", 0.0),
    "memory": ("source", "#fdf3dc", 0.0),
    "constant": ("source", "#f1f1f1", 0.0),
    "literal": ("floating", "#ffffff", 0.0),
    "operation": ("inner", "#ffffff", 6.0),
    "value": ("inner", None, 0.0),
    "output": ("sink", "#e8f0fb", 0.0),
    "memory-out": ("sink", "#fdf3dc", 0.0),
}
LABEL_SIZE = 10.0
PAD_X, PAD_Y = 7.0, 5.0


@dataclass(frozen=True)
class Node:
    id: str
    kind: str  # a key of KINDS
    tex: str  # its label, LaTeX math
    title: str  # what it is, in spec text: the buffer, field or operation


@dataclass(frozen=True)
class Graph:
    function: doc.Function
    element: doc.Element
    nodes: tuple[Node, ...]
    edges: tuple[tuple[str, str], ...]


def build(f: doc.Function, element: doc.Element) -> Graph:
    nodes: dict[str, Node] = {}
    edges: list[tuple[str, str]] = []
    local_nodes: dict[str, str] = {}
    counter = [0]

    def add(key: str, kind: str, tex: str, title: str) -> str:
        if key not in nodes:
            nodes[key] = Node(key, kind, tex, title)
        return key

    def fresh(kind: str, tex: str, title: str) -> str:
        counter[0] += 1
        return add(f"{kind}{counter[0]}", kind, tex, title)

    def visit(e: doc.Expr) -> str:
        if isinstance(e, doc.Ref):
            if e.role == "local":
                return local_nodes[e.sym.spec]
            kind = {"input": "input", "memory": "memory"}.get(e.role, "constant")
            return add(f"{kind}:{e.sym.spec}", kind, nt.symbol_tex(e.sym, e.instant), e.sym.spec)
        if isinstance(e, doc.Field) and isinstance(e.obj, doc.Ref) and e.obj.role == "memory":
            return add(f"memory:{e.field.spec}", "memory", nt.field_tex(e.obj.sym, e.field, e.obj.instant),
                       f"{e.obj.sym.spec}.{e.field.spec}")
        if isinstance(e, (doc.Number, doc.String)):
            return fresh("literal", nt.expr_tex(e), nt.expr_tex(e))
        if isinstance(e, doc.Keyword):
            return add(f"constant:{e.name}", "constant", nt.KEYWORD_TEX[e.name], e.name)
        if isinstance(e, doc.Field):
            tex, title = "." + nt.symbol_tex(e.field), "." + e.field.spec
        elif isinstance(e, doc.Call):
            tex, title = nt.escape_name(e.operation), e.operation
        elif isinstance(e, doc.Literal):
            tex, title = nt.type_tex(e.type), e.type
        elif isinstance(e, doc.Binary):
            tex, title = nt.OPERATOR_TEX[e.op], e.op
        elif isinstance(e, doc.Inverse):
            tex, title = nt.INVERSE_TEX, "^{-1}"
        elif isinstance(e, doc.Neg):
            tex, title = nt.NEG_TEX, "-"
        elif isinstance(e, doc.ListOf):
            tex, title = r"[\ldots]", "[...]"
        else:
            raise TypeError(type(e).__name__)
        block = fresh("operation", tex, title)
        for child in doc.children(e):
            edges.append((visit(child), block))
        return block

    for s in f.statements:
        value = visit(s.value)
        if s.kind == "local":
            target = add(f"value:{s.target.spec}", "value", nt.symbol_tex(s.target), s.target.spec)
            local_nodes[s.target.spec] = target
        elif s.kind == "memory" and s.field is not None:
            target = add(f"memory-out:{s.field.spec}", "memory-out", nt.target_tex(s),
                         f"{s.target.spec}.{s.field.spec}")
        else:
            target = add(f"output:{s.target.spec}", "output", nt.target_tex(s), s.target.spec)
        edges.append((value, target))
    return Graph(f, element, tuple(nodes.values()), tuple(edges))


def _size(node: Node, inputs: int) -> tuple[float, float]:
    """Label and padding; a block with many inputs is tall enough to keep their arrows apart."""
    box = measure(node.tex, LABEL_SIZE)
    if node.kind == "value":
        return box.width + 4, box.total + 4
    return box.width + 2 * PAD_X, max(box.total + 2 * PAD_Y, 20.0, 6.0 * inputs)


def to_svg(g: Graph) -> str:
    lnodes = []
    for n in g.nodes:
        w, h = _size(n, sum(1 for _, b in g.edges if b == n.id))
        lnodes.append(LayoutNode(n.id, w, h, KINDS[n.kind][0]))
    lay = layered(lnodes, list(g.edges))
    title_tex = nt.symbol_tex(g.function.sym)
    head = measure(title_tex, 12.0)
    top = head.total + 16
    canvas = Canvas(max(lay.width, head.width + 24), lay.height + top, f"{g.function.sym.spec} of {g.element.sym.spec}")
    canvas.math(title_tex, canvas.width / 2, 8 + head.total / 2, 12.0)
    by_id = {n.id: n for n in g.nodes}
    # an edge into a block with several inputs arrives at its own point on the block's side
    incoming: dict[str, list[int]] = {}
    for k, (_, b, _) in enumerate(lay.edges):
        incoming.setdefault(b, []).append(k)
    ends: dict[int, float] = {}
    def arrival(k: int) -> float:  # where the edge leaves the column before its target's
        points, left = lay.edges[k][2], lay.columns[lay.nodes[lay.edges[k][1]].layer][0]
        return next((y for x, y in reversed(points) if x < left - 1e-9), points[-1][1])

    for b, ks in incoming.items():
        node = lay.nodes[b]
        ks.sort(key=arrival)
        span = node.height - 8.0 if by_id[b].kind != "value" else 0.0
        for i, k in enumerate(ks):
            ends[k] = node.y - span / 2 + (span * i / (len(ks) - 1) if len(ks) > 1 else span / 2)
    for k, (_, b, points) in enumerate(lay.edges):
        left = lay.columns[lay.nodes[b].layer][0]  # the straight run into the target, at its own height
        canvas.curve([(x, (ends[k] if x >= left - 1e-9 else y) + top) for x, y in points])
    for n in g.nodes:
        ln = lay.nodes[n.id]
        _, fill, radius = KINDS[n.kind]
        canvas.open_group(f"node {n.kind}", n.title, kind=n.kind, spec=n.title)
        if fill is not None:
            canvas.rect(ln.x - ln.width / 2, ln.y - ln.height / 2 + top, ln.width, ln.height, fill=fill, rx=radius,
                        dash="3,2" if n.kind == "literal" else "")
        else:  # a named value: a label on its line, on a white ground
            canvas.rect(ln.x - ln.width / 2, ln.y - ln.height / 2 + top, ln.width, ln.height, fill="#fff",
                        stroke="none")
        canvas.math(n.tex, ln.x, ln.y + top, LABEL_SIZE)
        canvas.close_group()
    return canvas.to_string()


def _dot_id(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


DOT_SHAPES = {"operation": "box, style=rounded", "value": "plaintext", "literal": "box, style=dashed"}


def to_dot(g: Graph) -> str:
    """Graphviz DOT; ``label`` is the spec text, ``texlbl`` the LaTeX (as dot2tex reads it)."""
    lines = [f"digraph {_dot_id(g.function.sym.spec)} {{", "  rankdir=LR;",
             f"  label={_dot_id(g.function.sym.spec)}; labelloc=t;", "  node [shape=box, fontsize=10];"]
    for n in g.nodes:
        lines.append(f"  {_dot_id(n.id)} [label={_dot_id(n.title)}, texlbl={_dot_id('$' + n.tex + '$')}, "
                     f"shape={DOT_SHAPES.get(n.kind, 'box')}, class={_dot_id(n.kind)}];")
    for rank, kinds in (("source", ("input", "memory", "constant")), ("sink", ("output", "memory-out"))):
        members = " ".join(_dot_id(n.id) + ";" for n in g.nodes if n.kind in kinds)
        if members:
            lines.append(f"  {{ rank={rank}; {members} }}")
    for a, b in g.edges:
        lines.append(f"  {_dot_id(a)} -> {_dot_id(b)};")
    lines.append("}")
    return "\n".join(lines) + "\n"
