"""One dataflow diagram per transition function, in the style of the paper's Figs. 5-11.

Input buffers and memory fields at instant i on the left, one block per operation or operator
(named with its symbol), the named intermediate values (``\\Theta_c``, ``{}^{0}_{E}T_c``) as labels
between blocks, and the output buffers and memory fields at i+1 on the right. Written as SVG (laid
out by :mod:`layout`) and as Graphviz DOT.

A function too big to read so (more than ``BANDED_EDGES`` wires: the predictive servos, whose
filters take a dozen arguments each) is drawn *banded*: one band per statement, top to bottom in
the order written, each laid out on its own from the buffers, memory fields and named values it
reads (a named value computed by an earlier band is a node of its own here, not a wire across the
figure) to what it computes; the inputs of a block with three or more are labelled with the
operation's parameter names. Its PDF is cut between bands into pages the LaTeX page can hold.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from . import document as doc
from . import dot
from . import notation as nt
from .layout import Layout, LayoutNode, layered
from .pdf import page_breaks
from .svg import Canvas, measure

#: Graph roles, the layout role they take, and how they are drawn (fill colour, corner radius).
KINDS = {
    "input": ("source", "#e8f0fb", 0.0),
    "memory": ("source", "#fdf3dc", 0.0),
    "constant": ("source", "#f1f1f1", 0.0),
    "literal": ("floating", "#ffffff", 0.0),
    "operation": ("inner", "#ffffff", 6.0),
    "value": ("inner", None, 0.0),
    "value-ref": ("source", "#eaf5ea", 3.0),  # a named value read in a band (banded figures only)
    "next": ("source", "#eaf5ea", 3.0),  # a value of instant i+1 another function of the step writes
    "output": ("sink", "#e8f0fb", 0.0),
    "memory-out": ("sink", "#fdf3dc", 0.0),
}
LABEL_SIZE, PORT_SIZE, TITLE_SIZE = 10.0, 7.0, 12.0
PAD_X, PAD_Y = 7.0, 5.0
#: More wires than this and the figure is drawn in bands, one per statement.
BANDED_EDGES = 60
#: A block with this many inputs or more has them labelled (banded figures).
PORT_LABELS = 3
PORT_STEP, BAND_GAP = 11.0, 14.0
VALUE_FILL = "#eaf5ea"


@dataclass(frozen=True)
class Node:
    id: str
    kind: str  # a key of KINDS
    tex: str  # its label, LaTeX math
    title: str  # what it is, in spec text: the buffer, field or operation
    band: int = 0  # the statement it belongs to, in a banded figure


@dataclass(frozen=True)
class Graph:
    function: doc.Function
    element: doc.Element
    nodes: tuple[Node, ...]
    edges: tuple[tuple[str, str], ...]
    banded: bool = False
    ports: tuple[str, ...] = ()  # per edge: the name of the parameter it feeds ("" unlabelled)


def param_tex(name: str) -> str:
    r"""A parameter's name: ``\Theta_p`` -> ``\Theta_{p}``, ``pose_c`` -> ``\mathrm{pose\_c}``."""
    if name.startswith("\\"):
        main, _, sub = name.partition("_")
        return main + ("_{" + sub + "}" if sub else "")
    return nt.escape_name(name)


@dataclass
class _Builder:
    banded: bool
    params: dict[str, tuple[str, ...]]
    nodes: dict[str, Node] = field(default_factory=dict)
    edges: list[tuple[str, str]] = field(default_factory=list)
    ports: list[str] = field(default_factory=list)
    locals: dict[str, str] = field(default_factory=dict)
    named: dict[doc.Named, str] = field(default_factory=dict)  # labels of operations' named values
    counter: int = 0
    band: int = 0

    def add(self, key: str, kind: str, tex: str, title: str) -> str:
        if self.banded:  # each band has its own sources
            key = f"{self.band}/{key}"
        if key not in self.nodes:
            self.nodes[key] = Node(key, kind, tex, title, self.band)
        return key

    def fresh(self, kind: str, tex: str, title: str) -> str:
        self.counter += 1
        return self.add(f"{kind}{self.counter}", kind, tex, title)

    def edge(self, a: str, b: str, port: str = "") -> None:
        self.edges.append((a, b))
        self.ports.append(port)

    def visit(self, e: doc.Expr) -> str:
        if isinstance(e, doc.Ref):
            return self._ref(e)
        if isinstance(e, doc.Call) and e.expanded is not None:  # as the generated code computes it
            return self.visit(e.expanded)
        if isinstance(e, doc.Named):
            return self._named(e)
        if isinstance(e, doc.Field) and isinstance(e.obj, doc.Ref) and e.obj.role == "memory" and e.obj.instant == "i+1":
            return self.add(f"next:{e.field.spec}", "next", nt.field_tex(e.obj.sym, e.field, e.obj.instant),
                            f"{e.obj.sym.spec}^{{i+1}}.{e.field.spec}")
        if isinstance(e, doc.Field) and isinstance(e.obj, doc.Ref) and e.obj.role == "memory":
            return self.add(f"memory:{e.field.spec}", "memory", nt.field_tex(e.obj.sym, e.field, e.obj.instant),
                            f"{e.obj.sym.spec}.{e.field.spec}")
        if isinstance(e, (doc.Number, doc.String)):
            return self.fresh("literal", nt.expr_tex(e), nt.expr_tex(e))
        if isinstance(e, doc.Keyword):
            return self.add(f"constant:{e.name}", "constant", nt.KEYWORD_TEX[e.name], e.name)
        tex, title = _block_label(e)
        block = self.fresh("operation", tex, title)
        args = doc.children(e)
        names = self.params.get(e.operation, ()) if isinstance(e, doc.Call) and self.banded else ()
        for n, child in enumerate(args):
            port = names[n] if len(args) >= PORT_LABELS and n < len(names) else ""
            self.edge(self.visit(child), block, port)
        return block

    def _named(self, e: doc.Named) -> str:
        """A value an operation's body names: labelled as a function's named values are (once for
        the same value; a second value of that name, from another call, is a label of its own)."""
        if e in self.named:
            return self.named[e]
        value = self.visit(e.value)
        key, n = f"value:{e.sym.spec}", 1
        while (f"{self.band}/{key}" if self.banded else key) in self.nodes:
            n += 1
            key = f"value:{e.sym.spec}#{n}"
        label = self.named[e] = self.add(key, "value", nt.symbol_tex(e.sym), e.sym.spec)
        self.edge(value, label)
        return label

    def _ref(self, e: doc.Ref) -> str:
        if e.role == "local":
            if self.banded:  # a named value read here: a node of this band
                return self.add(f"value-ref:{e.sym.spec}", "value-ref", nt.symbol_tex(e.sym), e.sym.spec)
            return self.locals[e.sym.spec]
        if e.role == "output" and e.instant == "i+1":  # what another function of the step writes
            return self.add(f"next:{e.sym.spec}", "next", nt.symbol_tex(e.sym, e.instant), f"{e.sym.spec}^{{i+1}}")
        kind = {"input": "input", "memory": "memory"}.get(e.role, "constant")
        return self.add(f"{kind}:{e.sym.spec}", kind, nt.symbol_tex(e.sym, e.instant), e.sym.spec)

    def statement(self, s: doc.Statement) -> None:
        value = self.visit(s.value)
        if s.kind == "local":
            target = self.add(f"value:{s.target.spec}", "value", nt.symbol_tex(s.target), s.target.spec)
            self.locals[s.target.spec] = target
        elif s.kind == "memory" and s.field is not None:
            target = self.add(f"memory-out:{s.field.spec}", "memory-out", nt.target_tex(s),
                              f"{s.target.spec}.{s.field.spec}")
        else:
            target = self.add(f"output:{s.target.spec}", "output", nt.target_tex(s), s.target.spec)
        self.edge(value, target)


def _block_label(e: doc.Expr) -> tuple[str, str]:
    """An operation's or operator's block: its label (LaTeX) and title (spec text)."""
    if isinstance(e, doc.Field):
        return "." + nt.symbol_tex(e.field), "." + e.field.spec
    if isinstance(e, doc.Call):
        return nt.escape_name(e.operation), e.operation
    if isinstance(e, doc.Literal):
        return nt.type_tex(e.type), e.type
    if isinstance(e, doc.Binary):
        return nt.OPERATOR_TEX[e.op], e.op
    if isinstance(e, doc.Inverse):
        return nt.INVERSE_TEX, "^{-1}"
    if isinstance(e, doc.Neg):
        return nt.NEG_TEX, "-"
    if isinstance(e, doc.ListOf):
        return r"[\ldots]", "[...]"
    if isinstance(e, doc.Conditional):  # a selector: the condition, then the two branches
        return r"\mathbf{if}", "if then else"
    raise TypeError(type(e).__name__)


def _graph(f: doc.Function, element: doc.Element, banded: bool, params: dict[str, tuple[str, ...]]) -> Graph:
    b = _Builder(banded, params)
    for n, s in enumerate(f.statements):
        b.band = n if banded else 0
        b.statement(s)
    return Graph(f, element, tuple(b.nodes.values()), tuple(b.edges), banded, tuple(b.ports))


def build(f: doc.Function, element: doc.Element, operations: tuple[doc.Operation, ...] = ()) -> Graph:
    """The function's graph: wired as one, or banded when it has more than BANDED_EDGES wires."""
    wired = _graph(f, element, False, {})
    if len(wired.edges) <= BANDED_EDGES:
        return wired
    return _graph(f, element, True, {o.name: tuple(p.spec for p, _ in o.params) for o in operations})


# ---- drawing -----------------------------------------------------------------------------------------
def _size(node: Node, inputs: int, ports: list[str], banded: bool) -> tuple[float, float]:
    """Label and padding; a block with many inputs is tall enough to keep their arrows apart, and
    with labelled inputs wide and tall enough for the labels under its name."""
    box = measure(node.tex, LABEL_SIZE)
    if node.kind == "value" and not banded:
        return box.width + 4, box.total + 4
    if any(ports):
        widest = max(measure(param_tex(p), PORT_SIZE).width for p in ports if p)
        return max(box.width, widest + 8) + 2 * PAD_X, box.total + 2 * PAD_Y + PORT_STEP * len(ports)
    return box.width + 2 * PAD_X, max(box.total + 2 * PAD_Y, 20.0, 6.0 * inputs)


def _layout(g: Graph, nodes: list[Node], edge_ids: list[int]) -> Layout:
    lnodes = []
    for n in nodes:
        ks = [k for k in edge_ids if g.edges[k][1] == n.id]
        ports = [g.ports[k] for k in ks] if g.ports else []
        w, h = _size(n, len(ks), ports, g.banded)
        lnodes.append(LayoutNode(n.id, w, h, KINDS[n.kind][0]))
    return layered(lnodes, [g.edges[k] for k in edge_ids])


def to_svg(g: Graph) -> str:
    return draw(g).to_string()


def draw(g: Graph) -> Canvas:
    """The diagram, drawn once for its SVG and its PDF."""
    title_tex = nt.symbol_tex(g.function.sym)
    head = measure(title_tex, TITLE_SIZE)
    top = head.total + 16
    if not g.banded:
        lay = _layout(g, list(g.nodes), list(range(len(g.edges))))
        canvas = Canvas(max(lay.width, head.width + 24), lay.height + top,
                        f"{g.function.sym.spec} of {g.element.sym.spec}")
        canvas.math(title_tex, canvas.width / 2, 8 + head.total / 2, TITLE_SIZE)
        _draw_part(canvas, g, lay, list(range(len(g.edges))), top)
        return canvas
    bands = sorted({n.band for n in g.nodes})
    parts = []
    for band in bands:
        ids = [k for k, (a, _) in enumerate(g.edges) if _band_of(g, a) == band]
        parts.append((ids, _layout(g, [n for n in g.nodes if n.band == band], ids)))
    width = max([head.width + 24] + [lay.width for _, lay in parts])
    canvas = Canvas(width, top + sum(lay.height for _, lay in parts) + BAND_GAP * (len(parts) - 1),
                    f"{g.function.sym.spec} of {g.element.sym.spec}")
    canvas.math(title_tex, canvas.width / 2, 8 + head.total / 2, TITLE_SIZE)
    y, cuts = top, []
    for n, (ids, lay) in enumerate(parts):
        if n:
            canvas.curve([(8.0, y - BAND_GAP / 2), (width - 8.0, y - BAND_GAP / 2)], arrow=False, stroke="#ccc")
            cuts.append(y - BAND_GAP / 2)
        _draw_part(canvas, g, lay, ids, y, band=n)
        y += lay.height + BAND_GAP
    canvas.breaks = page_breaks(cuts, width, canvas.height)
    return canvas


def _band_of(g: Graph, node_id: str) -> int:
    return next(n.band for n in g.nodes if n.id == node_id)


def _arrivals(g: Graph, lay: Layout, edge_ids: list[int]) -> dict[int, float]:
    """Where each edge meets its target: an edge into a block with several inputs arrives at its
    own point on the block's side (below the block's name when its inputs are labelled), in the
    order the edges come, so that they do not cross."""
    by_id = {n.id: n for n in g.nodes}
    incoming: dict[str, list[int]] = {}
    for j, (_, b, _) in enumerate(lay.edges):
        incoming.setdefault(b, []).append(j)

    def arrival(j: int) -> float:  # where the edge leaves the column before its target's
        points, left = lay.edges[j][2], lay.columns[lay.nodes[lay.edges[j][1]].layer][0]
        return next((y for x, y in reversed(points) if x < left - 1e-9), points[-1][1])

    ends: dict[int, float] = {}
    for b, js in incoming.items():
        node = lay.nodes[b]
        js.sort(key=arrival)
        lo, hi = node.y - node.height / 2 + 4.0, node.y + node.height / 2 - 4.0
        if g.ports and any(g.ports[edge_ids[j]] for j in js):  # under the name, one step per input
            lo = node.y - node.height / 2 + measure(by_id[b].tex, LABEL_SIZE).total + 2 * PAD_Y + PORT_STEP / 2
            hi = lo + PORT_STEP * (len(js) - 1)
        if by_id[b].kind == "value" and not g.banded:
            lo = hi = node.y
        for i, j in enumerate(js):
            ends[j] = lo + ((hi - lo) * i / (len(js) - 1) if len(js) > 1 else (hi - lo) / 2)
    return ends


def _draw_part(canvas: Canvas, g: Graph, lay: Layout, edge_ids: list[int], top: float, band: int = 0) -> None:
    """A layout's edges and nodes, ``top`` down the canvas."""
    ends = _arrivals(g, lay, edge_ids)
    for j, (_, b, points) in enumerate(lay.edges):
        left = lay.columns[lay.nodes[b].layer][0]  # the straight run into the target, at its own height
        canvas.curve([(x, (ends[j] if x >= left - 1e-9 else y) + top) for x, y in points])
    for n in (n for n in g.nodes if n.id in lay.nodes):
        ln = lay.nodes[n.id]
        _, fill, radius = KINDS[n.kind]
        canvas.open_group(f"node {n.kind}", n.title, kind=n.kind, spec=n.title, **({"band": str(band)} if g.banded else {}))
        x0, y0 = ln.x - ln.width / 2, ln.y - ln.height / 2 + top
        if n.kind == "value" and g.banded:
            canvas.rect(x0, y0, ln.width, ln.height, fill=VALUE_FILL, rx=3.0)
        elif fill is not None:
            canvas.rect(x0, y0, ln.width, ln.height, fill=fill, rx=radius, dash="3,2" if n.kind == "literal" else "")
        else:  # a named value: a label on its line, on a white ground
            canvas.rect(x0, y0, ln.width, ln.height, fill="#fff", stroke="none")
        ports = [(ends[j], g.ports[edge_ids[j]]) for j, e in enumerate(lay.edges)
                 if e[1] == n.id and g.ports and g.ports[edge_ids[j]]]
        if ports:  # the name on top, each input's parameter where it arrives
            box = measure(n.tex, LABEL_SIZE)
            canvas.math(n.tex, ln.x, y0 + PAD_Y + box.total / 2, LABEL_SIZE)
            for y, name in ports:
                tex = param_tex(name)
                canvas.open_group("port", name, parameter=name, block=n.title)
                canvas.math(tex, x0 + 4 + measure(tex, PORT_SIZE).width / 2, y + top, PORT_SIZE)
                canvas.close_group()
        else:
            canvas.math(n.tex, ln.x, ln.y + top, LABEL_SIZE)
        canvas.close_group()


# ---- DOT ---------------------------------------------------------------------------------------------
_dot_id = dot.quote


DOT_SHAPES = {"operation": "box, style=rounded", "value": "plaintext", "literal": "box, style=dashed",
              "value-ref": "box, style=rounded", "next": "box, style=rounded"}


def to_dot(g: Graph) -> str:
    """Graphviz DOT; ``label`` is the spec text, ``texlbl`` the LaTeX (as dot2tex reads it). A banded
    figure has a cluster per band, and its labelled inputs as edge head labels."""
    lines = [f"digraph {_dot_id(g.function.sym.spec)} {{", "  rankdir=LR;",
             f"  label={_dot_id(g.function.sym.spec)}; labelloc=t;", "  node [shape=box, fontsize=10];"]
    for band in sorted({n.band for n in g.nodes}):
        indent = "  "
        if g.banded:
            lines.append(f"  subgraph {_dot_id(f'cluster_{band}')} {{ label=\"\"; style=dotted;")
            indent = "    "
        for n in (n for n in g.nodes if n.band == band):
            lines.append(f"{indent}{_dot_id(n.id)} [label={_dot_id(n.title)}, texlbl={dot.tex(n.tex)}, "
                         f"shape={DOT_SHAPES.get(n.kind, 'box')}, class={_dot_id(n.kind)}];")
        if g.banded:
            lines.append("  }")
    for rank, kinds in (("source", ("input", "memory", "constant", "next")), ("sink", ("output", "memory-out"))):
        members = " ".join(_dot_id(n.id) + ";" for n in g.nodes if n.kind in kinds)
        if members and not g.banded:
            lines.append(f"  {{ rank={rank}; {members} }}")
    for k, (a, b) in enumerate(g.edges):
        port = g.ports[k] if g.ports else ""
        extra = f" [headlabel={_dot_id(port)}, fontsize=7]" if port else ""
        lines.append(f"  {_dot_id(a)} -> {_dot_id(b)}{extra};")
    lines.append("}")
    return "\n".join(lines) + "\n"
