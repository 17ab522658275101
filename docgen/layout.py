"""A layered (Sugiyama-style) left-to-right layout of a small directed acyclic graph, in pure Python.

Layers by longest path (sources first, sinks last), dummy nodes on edges that skip layers, crossing
reduction by barycentres, and vertical positions by isotonic regression (each node as close to the
mean of its neighbours as the order and the spacing allow). Nodes never overlap: each layer is a
column as wide as its widest node, and nodes in a column keep ``gap`` between them; an edge crosses a
column only through its own dummy's slot.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class LayoutNode:
    id: str
    width: float
    height: float
    role: str = "inner"  # source (first layer) | sink (last layer) | floating (a source placed by its consumer)
    x: float = 0.0  # centre
    y: float = 0.0
    layer: int = 0


@dataclass
class Layout:
    nodes: dict[str, LayoutNode]
    edges: list[tuple[str, str, list[tuple[float, float]]]]  # source, target, polyline
    width: float
    height: float
    columns: list[tuple[float, float]] = field(default_factory=list)  # left, right of each layer


DUMMY_HEIGHT = 4.0


def layered(nodes: list[LayoutNode], edges: list[tuple[str, str]], column_gap: float = 36.0,
            gap: float = 10.0, margin: float = 12.0) -> Layout:
    by_id = {n.id: n for n in nodes}
    succ: dict[str, list[str]] = {n.id: [] for n in nodes}
    pred: dict[str, list[str]] = {n.id: [] for n in nodes}
    for a, b in edges:
        succ[a].append(b)
        pred[b].append(a)
    order = _topological(nodes, succ, pred)
    last = _assign_layers(nodes, order, by_id, succ, pred)
    layers, chains, nbrs_up, nbrs_down = _with_dummies(order, edges, by_id, last)
    _reduce_crossings(layers, nbrs_up, nbrs_down)
    columns, width = _columns(layers, by_id, column_gap, margin)
    height = _rows(layers, by_id, nbrs_up, nbrs_down, gap, margin)
    routed = [(a, b, _route(chain, a, b, by_id, columns)) for a, b, chain in chains]
    real = {n.id: n for n in nodes}
    return Layout(real, routed, width, height, columns)


def _assign_layers(nodes: list[LayoutNode], order: list[str], by_id: dict[str, LayoutNode],
                   succ: dict[str, list[str]], pred: dict[str, list[str]]) -> int:
    """Longest path from the sources; sinks in the last layer; a floating source (a literal) just
    before its first consumer. Returns the last layer."""
    for nid in order:
        n = by_id[nid]
        n.layer = 0 if n.role in ("source", "floating") or not pred[nid] else \
            max(by_id[p].layer for p in pred[nid]) + 1
    last = max((n.layer + 1 for n in nodes if n.role != "sink" and succ[n.id]), default=0)
    last = max(last, max((n.layer for n in nodes), default=0))
    for n in nodes:
        if n.role == "sink":
            n.layer = last
    for nid in reversed(order):
        n = by_id[nid]
        if n.role == "floating" and succ[nid]:
            n.layer = max(0, min(by_id[s].layer for s in succ[nid]) - 1)
    return last


def _with_dummies(order: list[str], edges: list[tuple[str, str]], by_id: dict[str, LayoutNode], last: int):
    """The layers, with a dummy node wherever an edge crosses one; each edge as its chain of nodes."""
    chains: list[tuple[str, str, list[str]]] = []
    layers: list[list[str]] = [[] for _ in range(last + 1)]
    for nid in order:
        layers[by_id[nid].layer].append(nid)
    nbrs_up: dict[str, list[str]] = {nid: [] for nid in by_id}
    nbrs_down: dict[str, list[str]] = {nid: [] for nid in by_id}
    count = 0
    for a, b in edges:
        la, lb = by_id[a].layer, by_id[b].layer
        chain = [a]
        for index in range(la + 1, lb):
            d = f"\0dummy{count}"
            count += 1
            by_id[d] = LayoutNode(d, 0.0, DUMMY_HEIGHT, "dummy", layer=index)
            layers[index].append(d)
            nbrs_up[d], nbrs_down[d] = [], []
            chain.append(d)
        chain.append(b)
        for u, v in zip(chain, chain[1:]):
            nbrs_down[u].append(v)
            nbrs_up[v].append(u)
        chains.append((a, b, chain))
    return layers, chains, nbrs_up, nbrs_down


def _columns(layers: list[list[str]], by_id: dict[str, LayoutNode], column_gap: float, margin: float) -> tuple[list[tuple[float, float]], float]:
    """Each layer a column as wide as its widest node; the layout's width."""
    columns = []
    x = margin
    for layer in layers:
        w = max((by_id[nid].width for nid in layer), default=0.0)
        columns.append((x, x + w))
        for nid in layer:
            by_id[nid].x = x + w / 2
        x += w + column_gap
    return columns, x - column_gap + margin


def _rows(layers: list[list[str]], by_id: dict[str, LayoutNode], nbrs_up: dict[str, list[str]],
          nbrs_down: dict[str, list[str]], gap: float, margin: float) -> float:
    """Stack each column, then pull each node towards its neighbours; the layout's height."""
    for layer in layers:
        _stack(layer, by_id, gap)
    for _ in range(8):
        for layer in layers[1:]:
            _pull(layer, by_id, nbrs_up, gap)
        for layer in reversed(layers[:-1]):
            _pull(layer, by_id, nbrs_down, gap)
    for layer in layers:
        _pull(layer, by_id, {n: nbrs_up[n] + nbrs_down[n] for n in layer}, gap)
    top = min((by_id[n].y - by_id[n].height / 2 for layer in layers for n in layer), default=0.0)
    for node in by_id.values():
        node.y += margin - top
    return max((node.y + node.height / 2 for node in by_id.values()), default=0.0) + margin


def _route(chain: list[str], a: str, b: str, by_id: dict[str, LayoutNode],
           columns: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Straight across columns, curved only in the gaps between them."""
    points: list[tuple[float, float]] = []
    for nid in chain:
        node = by_id[nid]
        left, right = columns[node.layer]
        if nid != a:
            points += [(left, node.y)] + ([(node.x - node.width / 2, node.y)] if nid == b else [])
        if nid != b:
            points += ([(node.x + node.width / 2, node.y)] if nid == a else []) + [(right, node.y)]
    return _distinct(points)


def _distinct(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out = [points[0]]
    for p in points[1:]:
        if abs(p[0] - out[-1][0]) > 1e-9 or abs(p[1] - out[-1][1]) > 1e-9:
            out.append(p)
    return out


def _topological(nodes, succ, pred) -> list[str]:
    indegree = {n.id: len(pred[n.id]) for n in nodes}
    ready = [n.id for n in nodes if indegree[n.id] == 0]
    out = []
    while ready:
        nid = ready.pop(0)
        out.append(nid)
        for s in succ[nid]:
            indegree[s] -= 1
            if indegree[s] == 0:
                ready.append(s)
    if len(out) != len(nodes):
        raise ValueError("the dataflow graph has a cycle")
    return out


def _crossings(upper: list[str], lower: list[str], nbrs_down: dict[str, list[str]]) -> int:
    pos = {n: i for i, n in enumerate(lower)}
    pairs = [(i, pos[v]) for i, u in enumerate(upper) for v in nbrs_down[u] if v in pos]
    return sum(1 for k, (a, b) in enumerate(pairs) for c, d in pairs[k + 1:] if (a - c) * (b - d) < 0)


def _total_crossings(layers, nbrs_down) -> int:
    return sum(_crossings(a, b, nbrs_down) for a, b in zip(layers, layers[1:]))


def _reduce_crossings(layers: list[list[str]], up, down) -> None:
    best = [list(layer) for layer in layers]
    best_count = _total_crossings(layers, down)
    for sweep in range(12):
        if sweep % 2 == 0:
            for i in range(1, len(layers)):
                _by_barycentre(layers[i], layers[i - 1], up)
        else:
            for i in range(len(layers) - 2, -1, -1):
                _by_barycentre(layers[i], layers[i + 1], down)
        count = _total_crossings(layers, down)
        if count < best_count:
            best, best_count = [list(layer) for layer in layers], count
    layers[:] = best


def _by_barycentre(layer: list[str], fixed: list[str], nbrs) -> None:
    pos = {n: i for i, n in enumerate(fixed)}
    keys = {}
    for i, n in enumerate(layer):
        ps = [pos[m] for m in nbrs[n] if m in pos]
        keys[n] = sum(ps) / len(ps) if ps else float(i)
    layer.sort(key=lambda n: keys[n])  # stable: ties keep their order


def _stack(layer: list[str], by_id, gap: float) -> None:
    y = 0.0
    for n in layer:
        node = by_id[n]
        node.y = y + node.height / 2
        y += node.height + gap


def _pull(layer: list[str], by_id, nbrs, gap: float) -> None:
    """Each node as near the mean y of its neighbours as order and spacing allow (least squares)."""
    if not layer:
        return
    targets = []
    for n in layer:
        ys = [by_id[m].y for m in nbrs.get(n, [])]
        targets.append(sum(ys) / len(ys) if ys else by_id[n].y)
    for n, y in zip(layer, spread(targets, [by_id[n].height for n in layer], gap)):
        by_id[n].y = y


def spread(centres: list[float], widths: list[float], gap: float) -> list[float]:
    """Centres, in this order, moved as little as possible (least squares) so that neighbours
    keep ``gap`` between their extents."""
    offsets = [0.0]
    for a, b in zip(widths, widths[1:]):
        offsets.append(offsets[-1] + (a + b) / 2 + gap)
    return [z + off for z, off in zip(isotonic([c - off for c, off in zip(centres, offsets)]), offsets)]


def isotonic(values: list[float]) -> list[float]:
    """Pool adjacent violators: the non-decreasing sequence nearest to ``values``."""
    blocks: list[list[float]] = []  # [mean, count]
    for v in values:
        blocks.append([v, 1.0])
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            m2, c2 = blocks.pop()
            m1, c1 = blocks.pop()
            blocks.append([(m1 * c1 + m2 * c2) / (c1 + c2), c1 + c2])
    out = []
    for mean, count in blocks:
        out.extend([mean] * int(count))
    return out
