"""A task as the state machine it is: its behaviours as states in a row (in the order the task
reaches them from its initial state), the initial one marked by an arrow from a dot, final ones with
a double border, and each transition an arc labelled with its condition as a formula: the source
behaviour's condition it waits on (``terminal: ...``) or the guard written on it (``when ...``).
Transitions to a later state run above the row, those back to an earlier one below it: up from the
half of the source that faces the target, along the row, down into the target, each higher than the
labels under it and the longer ones outside the shorter, so that no line crosses another or a label. Written as SVG (and PDF, through the
same canvas) and as Graphviz DOT.
"""
from __future__ import annotations

from dataclasses import dataclass

from . import document as doc
from . import dot
from . import notation as nt
from .svg import Canvas, measure

STATE_SIZE, LABEL_SIZE, TITLE_SIZE = 11.0, 9.0, 12.0
PAD_X, PAD_Y, STATE_GAP, LABEL_GAP, ARC_RISE, MARGIN = 12.0, 8.0, 56.0, 8.0, 18.0, 16.0
LABEL_WIDTH = 230.0  # a condition's formula is broken into lines no wider than this
INITIAL_DOT, INITIAL_RUN = 4.0, 26.0


def states(task: doc.Task) -> list[str]:
    """The task's behaviours, the initial first, then as its transitions reach them (breadth first)."""
    order = [task.initial]
    for name in order:
        for tr in task.transitions:
            if tr.source == name and tr.target not in order:
                order.append(tr.target)
    for tr in task.transitions:
        for name in (tr.source, tr.target):
            if name not in order:
                order.append(name)
    order += [f for f in task.finals if f not in order]
    return order


def conditions(tr: doc.Transition, element: doc.Element) -> list[tuple[str, doc.Expr | None]]:
    r"""What a transition waits on, as (head, formula): ``\mathrm{terminal}:`` and the source
    behaviour's condition of that name, ``\mathrm{when}`` and the guard written on it."""
    out: list[tuple[str, doc.Expr | None]] = []
    if tr.on is not None:
        source = next((b for b in element.behaviours if b.name == tr.source), None)
        value = next((v for name, v in (source.conditions if source is not None else ()) if name == tr.on), None)
        out.append((nt.escape_name(tr.on) + ":", value))
    if tr.when is not None:
        out.append((r"\mathrm{when}", tr.when))
    return out


def label_lines(tr: doc.Transition, element: doc.Element) -> list[str]:
    """The label of a transition's arc, as lines of math."""
    return [line for head, value in conditions(tr, element) for line in _formula_lines(head, value)]


def label_tex(tr: doc.Transition, element: doc.Element) -> str:
    """The label as one formula (for DOT's texlbl)."""
    return r"\quad ".join(head + (r"\ " + nt.expr_tex(value) if value is not None else "")
                           for head, value in conditions(tr, element))


def _formula_lines(head: str, value: doc.Expr | None) -> list[str]:
    if value is None:
        return [head]
    def width(tex: str) -> float:
        return measure(tex, LABEL_SIZE).width
    body = nt.break_lines(nt.pieces(value), width, LABEL_WIDTH, width(head + r"\ "))
    return [head + r"\ " + body[0]] + [r"\quad " + line for line in body[1:]]


@dataclass
class _State:
    name: str
    tex: str
    width: float
    height: float
    x: float = 0.0  # centre
    final: bool = False
    loop: float = 0.0  # half the span of a loop over it, as wide as the loop's label


@dataclass
class _Arc:
    transition: doc.Transition
    lines: list[str]
    width: float  # of its label
    height: float
    above: bool
    x0: float = 0.0  # where it leaves its source and enters its target, on the row's edge
    x1: float = 0.0
    rise: float = 0.0  # from the row's edge to the arc's run along it; its label lies beyond

    @property
    def left(self) -> float:
        return min(self.x0, self.x1)

    @property
    def right(self) -> float:
        return max(self.x0, self.x1)


def _states(task: doc.Task) -> list[_State]:
    out = []
    for name in states(task):
        tex = nt.escape_name(name)
        box = measure(tex, STATE_SIZE)
        out.append(_State(name, tex, box.width + 2 * PAD_X, box.total + 2 * PAD_Y, final=name in task.finals))
    return out


def _arcs(task: doc.Task, element: doc.Element, index: dict[str, int]) -> list[_Arc]:
    out = []
    for tr in task.transitions:
        lines = label_lines(tr, element)
        boxes = [measure(t, LABEL_SIZE) for t in lines]
        width = max((b.width for b in boxes), default=0.0) + 6
        height = sum(b.total + 3 for b in boxes) + 3
        out.append(_Arc(tr, lines, width, height, index[tr.target] >= index[tr.source]))
    return out


def _place(row: list[_State], arcs: list[_Arc], index: dict[str, int]) -> None:
    """States left to right, each gap wider than the labels of the arcs over it alone; then the
    arcs' ends and heights."""
    for a in arcs:  # a state with a loop is wide enough for the loop's label between its ends
        if a.transition.source == a.transition.target:
            state = row[index[a.transition.source]]
            state.loop = max(state.loop, a.width / 2 + 3)
            state.width = max(state.width, 2 * state.loop + 40)
    x = 0.0
    for k, s in enumerate(row):
        s.x = x + s.width / 2
        over = [a.width for a in arcs if sorted((index[a.transition.source], index[a.transition.target])) == [k, k + 1]]
        x += s.width + max([STATE_GAP] + [w + 8 for w in over])
    _legs(row, arcs, index)
    for above in (True, False):  # the shortest spans nearest the row; each arc clears the labels under it
        side = sorted((a for a in arcs if a.above == above), key=lambda a: a.right - a.left)
        for n, a in enumerate(side):
            reach = (min(a.left, _centre(a) - a.width / 2), max(a.right, _centre(a) + a.width / 2))
            under = [b for b in side[:n] if _centre(b) - b.width / 2 < reach[1] and reach[0] < _centre(b) + b.width / 2]
            a.rise = max([ARC_RISE] + [b.rise + 3 + b.height + LABEL_GAP for b in under])


def _legs(row: list[_State], arcs: list[_Arc], index: dict[str, int]) -> None:
    """Where each arc meets its states: on the half of a state that faces the other end (a loop in
    the middle), the arcs of one half side by side, the longer nearer the middle, so that they nest."""
    ends: dict[tuple[int, bool, int], list[tuple[_Arc, int]]] = {}
    for a in arcs:
        s, d = index[a.transition.source], index[a.transition.target]
        if s == d:  # a loop over the state
            a.x0, a.x1 = row[s].x - row[s].loop, row[s].x + row[s].loop
            continue
        half = 1 if d > s else -1
        ends.setdefault((s, a.above, half), []).append((a, 0))
        ends.setdefault((d, a.above, -half), []).append((a, 1))
    for (k, _, half), legs in ends.items():
        state = row[k]
        legs.sort(key=lambda leg: -abs(index[leg[0].transition.target] - index[leg[0].transition.source]))
        inner, outer = max(state.width / 6, state.loop + 8), state.width / 2 - 6
        for i, (a, end) in enumerate(legs):
            offset = (inner + outer) / 2 if len(legs) == 1 else inner + (outer - inner) * i / (len(legs) - 1)
            if end == 0:
                a.x0 = state.x + half * offset
            else:
                a.x1 = state.x + half * offset


def _centre(a: _Arc) -> float:
    return (a.left + a.right) / 2


def draw(agent: doc.Agent, element: doc.Element, task: doc.Task) -> Canvas:
    row = _states(task)
    index = {s.name: k for k, s in enumerate(row)}
    arcs = _arcs(task, element, index)
    _place(row, arcs, index)
    height = max(s.height for s in row)
    title = r"\mathrm{task}\ " + nt.escape_name(task.name) + r"\ \mathrm{of}\ " + nt.symbol_tex(element.sym)
    head = measure(title, TITLE_SIZE)
    up = max([0.0] + [a.rise + 3 + a.height for a in arcs if a.above])
    down = max([0.0] + [a.rise + 3 + a.height for a in arcs if not a.above])
    left = min([row[0].x - row[0].width / 2 - INITIAL_RUN - INITIAL_DOT]
               + [(a.left + a.right) / 2 - a.width / 2 for a in arcs])
    right = max([row[-1].x + row[-1].width / 2] + [(a.left + a.right) / 2 + a.width / 2 for a in arcs])
    dx = MARGIN - left
    mid = MARGIN + head.total + 12 + up + height / 2
    canvas = Canvas(max(right - left, head.width) + 2 * MARGIN, mid + height / 2 + down + MARGIN,
                    f"task {task.name} of {element.sym.spec} in {agent.sym.spec}")
    canvas.math(title, canvas.width / 2, MARGIN + head.total / 2, TITLE_SIZE)
    for a in arcs:
        _draw_arc(canvas, a, dx, mid, height)
    first = row[0]
    x0 = first.x + dx - first.width / 2
    canvas.open_group("initial", task.initial)
    canvas.rect(x0 - INITIAL_RUN - INITIAL_DOT, mid - INITIAL_DOT, 2 * INITIAL_DOT, 2 * INITIAL_DOT,
                fill="#333", rx=INITIAL_DOT)
    canvas.curve([(x0 - INITIAL_RUN + INITIAL_DOT, mid), (x0, mid)])
    canvas.close_group()
    for s in row:
        _draw_state(canvas, s, s.x + dx, mid, task)
    return canvas


def _draw_state(canvas: Canvas, s: _State, cx: float, mid: float, task: doc.Task) -> None:
    canvas.open_group("state", s.name, state=s.name, initial=str(s.name == task.initial).lower(),
                      final=str(s.final).lower())
    canvas.rect(cx - s.width / 2, mid - s.height / 2, s.width, s.height, fill="#eef2fb", rx=10)
    if s.final:
        canvas.rect(cx - s.width / 2 + 3, mid - s.height / 2 + 3, s.width - 6, s.height - 6, fill="none", rx=8)
    canvas.math(s.tex, cx, mid, STATE_SIZE)
    canvas.close_group()


def _run(x0: float, x1: float, edge: float, rise: float, sign: float) -> list[tuple[tuple[float, float], ...]]:
    """Up from the row's edge at x0, along it at ``rise``, down at x1: cubic pieces (corners rounded)."""
    r = min(8.0, rise / 2, abs(x1 - x0) / 2)
    dx = 1.0 if x1 >= x0 else -1.0
    k = 0.5523 * r  # a quarter circle's control distance
    y, top = edge + sign * (rise - r), edge + sign * rise

    def line(p: tuple[float, float], q: tuple[float, float]) -> tuple[tuple[float, float], ...]:
        return ((p[0] + (q[0] - p[0]) / 3, p[1] + (q[1] - p[1]) / 3),
                (p[0] + 2 * (q[0] - p[0]) / 3, p[1] + 2 * (q[1] - p[1]) / 3), q)

    return [line((x0, edge), (x0, y)),
            ((x0, y + sign * k), (x0 + dx * (r - k), top), (x0 + dx * r, top)),
            line((x0 + dx * r, top), (x1 - dx * r, top)),
            ((x1 - dx * (r - k), top), (x1, y + sign * k), (x1, y)),
            line((x1, y), (x1, edge))]


def _draw_arc(canvas: Canvas, a: _Arc, dx: float, mid: float, height: float) -> None:
    tr = a.transition
    sign = -1.0 if a.above else 1.0
    edge = mid + sign * height / 2
    x0, x1 = a.x0 + dx, a.x1 + dx
    condition = tr.on if tr.on is not None else "when"
    canvas.open_group("transition", f"{tr.source} -> {tr.target}", source=tr.source, target=tr.target,
                      condition=condition)
    canvas.cubics((x0, edge), _run(x0, x1, edge, a.rise, sign))
    cx, cy = (x0 + x1) / 2, edge + sign * (a.rise + 3 + a.height / 2)  # the label beyond the arc's run
    canvas.rect(cx - a.width / 2, cy - a.height / 2, a.width, a.height, fill="#fff", stroke="none")
    y = cy - a.height / 2 + 3
    for line in a.lines:  # left-aligned, continuations indented
        box = measure(line, LABEL_SIZE)
        canvas.math(line, cx - a.width / 2 + 3 + box.width / 2, y + box.total / 2, LABEL_SIZE)
        y += box.total + 3
    canvas.close_group()


def to_svg(agent: doc.Agent, element: doc.Element, task: doc.Task) -> str:
    return draw(agent, element, task).to_string()


_q = dot.quote


def to_dot(agent: doc.Agent, element: doc.Element, task: doc.Task) -> str:
    """Graphviz DOT: the states left to right, the initial one from a point, finals doubled."""
    lines = [f"digraph {_q(task.name)} {{", "  rankdir=LR;",
             f"  label={_q(f'task {task.name} of {element.sym.spec}')}; labelloc=t;",
             "  node [shape=box, style=rounded, fontsize=10];", '  "__initial" [shape=point, label=""];']
    for name in states(task):
        extra = ", peripheries=2" if name in task.finals else ""
        lines.append(f"  {_q(name)} [label={_q(name)}, texlbl={dot.tex(nt.escape_name(name))}{extra}];")
    lines.append(f"  \"__initial\" -> {_q(task.initial)};")
    for tr in task.transitions:
        words = ([f"on {tr.on}"] if tr.on is not None else []) + (["when (guard)"] if tr.when is not None else [])
        lines.append(f"  {_q(tr.source)} -> {_q(tr.target)} [label={_q(' '.join(words))}, "
                     f"texlbl={dot.tex(label_tex(tr, element))}];")
    lines.append("}")
    return "\n".join(lines) + "\n"
