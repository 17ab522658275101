"""The figures as PDF, for the LaTeX document: a :class:`~easpec.docgen.svg.Canvas` drawn again by
matplotlib's PDF backend, its formulas as the very glyph outlines its SVG uses (set once by mathtext,
no fonts embedded, no TeX). A canvas with ``breaks`` becomes a PDF of several pages, cut there.

The bytes depend on the figure only (no dates, no producer), so a run writes the same files.
"""
from __future__ import annotations

import io

from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure
from matplotlib.patches import FancyBboxPatch, Patch, PathPatch, Polygon, Rectangle
from matplotlib.path import Path
from matplotlib.transforms import Affine2D

from .svg import GLYPH_PATHS, Canvas, measure, set_math

METADATA = {"Creator": None, "Producer": None, "CreationDate": None}
ARROW = 7.0  # the SVG's marker: 7 pt long, 7 pt wide
#: The LaTeX article's text width, and the most of its text height a figure takes, in points.
TEXT_WIDTH, FIGURE_HEIGHT = 345.0, 440.0


def page_breaks(cuts: list[float], width: float, height: float) -> list[float]:
    """Of the heights where a figure may be cut, those that make pages as tall as a page of the
    LaTeX document holds at the figure's width (fewest pages, each filled in turn)."""
    limit = FIGURE_HEIGHT * max(1.0, width / TEXT_WIDTH)
    out: list[float] = []
    top, last = 0.0, None
    for y in sorted(cuts) + [height]:
        if y - top > limit and last is not None:
            out.append(last)
            top = last
        last = y
    return out


def pages(canvas: Canvas) -> list[tuple[float, float]]:
    """(top, bottom) of each page of the canvas."""
    cuts = [0.0] + sorted(b for b in set(canvas.breaks) if 0.0 < b < canvas.height) + [canvas.height]
    return list(zip(cuts, cuts[1:]))


def page_sizes(canvas: Canvas) -> list[tuple[float, float]]:
    """Width and height in points of each page."""
    return [(canvas.width, bottom - top) for top, bottom in pages(canvas)]


def to_pdf(canvas: Canvas) -> bytes:
    buf = io.BytesIO()
    with PdfPages(buf, metadata=METADATA) as pdf:
        for top, bottom in pages(canvas):
            pdf.savefig(_page(canvas, top, bottom))
    return buf.getvalue()


def _page(canvas: Canvas, top: float, bottom: float) -> Figure:
    fig = Figure(figsize=(canvas.width / 72.0, (bottom - top) / 72.0), dpi=72)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(0.0, canvas.width)
    ax.set_ylim(bottom, top)  # y grows downwards, as in the SVG
    ax.set_axis_off()
    pending: list[Path] = []  # formulas in a row, drawn as one patch
    pending_fill = ""
    z = 0

    def flush() -> None:
        nonlocal pending, z
        if pending:
            z += 1
            ax.add_artist(PathPatch(Path.make_compound_path(*pending), facecolor=pending_fill, edgecolor="none",
                                   linewidth=0, zorder=z))
            pending = []

    for op in canvas.ops:
        lo, hi = _extent(op)
        if hi < top or lo > bottom:
            continue
        if op[0] == "math":
            if op[5] != pending_fill:
                flush()
                pending_fill = op[5]
            pending.extend(_formula(*op[1:5]))
            continue
        flush()
        z += 1
        for artist in _artists(op):
            artist.set_zorder(z)
            ax.add_artist(artist)  # (add_patch would also measure it: the limits are set)
    flush()
    return fig


def _extent(op: tuple) -> tuple[float, float]:
    if op[0] == "rect":
        return op[2], op[2] + op[4]
    if op[0] == "math":
        box = measure(op[1], op[4])
        return op[3] - box.height, op[3] + box.depth
    ys = [y for _, y in op[1]]
    return min(ys), max(ys)


def _formula(tex: str, x: float, baseline: float, size: float) -> list[Path]:
    m = set_math(tex)
    k = size / 100.0
    place = Affine2D().scale(k, -k).translate(x, baseline)
    out = [GLYPH_PATHS[gid].transformed(Affine2D().scale(scale).translate(gx, gy) + place)
           for gid, gx, gy, scale in m.glyphs]
    return out + [rule.transformed(place) for rule in m.rule_paths]


def _dashes(dash: str):
    return (0, tuple(float(v) for v in dash.split(","))) if dash else "solid"


def _artists(op: tuple) -> list[Patch]:
    if op[0] == "rect":
        _, x, y, w, h, fill, stroke, rx, dash, width = op
        common = dict(facecolor=fill, edgecolor=stroke, linewidth=width if stroke != "none" else 0,
                      linestyle=_dashes(dash))
        r = min(rx, w / 2, h / 2)
        if r > 0:
            return [FancyBboxPatch((x, y), w, h, boxstyle=f"round,pad=0,rounding_size={r}", **common)]
        return [Rectangle((x, y), w, h, **common)]
    if op[0] == "curve":
        _, points, horizontal, arrow, stroke, dash = op
        verts, codes = [points[0]], [Path.MOVETO]
        for (x0, y0), (x1, y1) in zip(points, points[1:]):
            if horizontal:
                mx = (x0 + x1) / 2
                verts += [(mx, y0), (mx, y1), (x1, y1)]
            else:
                my = (y0 + y1) / 2
                verts += [(x0, my), (x1, my), (x1, y1)]
            codes += [Path.CURVE4] * 3
    else:  # cubics: a start, then three points a piece
        _, points, arrow, stroke, dash = op
        verts, codes = list(points), [Path.MOVETO] + [Path.CURVE4] * (len(points) - 1)
    out: list[Patch] = [PathPatch(Path(verts, codes), facecolor="none", edgecolor=stroke, linewidth=1.0,
                     linestyle=_dashes(dash))]
    if arrow:
        out.append(_arrowhead(verts[-2], verts[-1], stroke))
    return out


def _arrowhead(before: tuple[float, float], tip: tuple[float, float], colour: str) -> Polygon:
    """A triangle whose tip is the end of the line, along its last tangent."""
    dx, dy = tip[0] - before[0], tip[1] - before[1]
    norm = (dx * dx + dy * dy) ** 0.5 or 1.0
    ux, uy = dx / norm, dy / norm
    bx, by = tip[0] - ARROW * ux, tip[1] - ARROW * uy
    half = ARROW / 2
    return Polygon([tip, (bx - half * uy, by + half * ux), (bx + half * uy, by - half * ux)], closed=True,
                   facecolor=colour, edgecolor="none")
