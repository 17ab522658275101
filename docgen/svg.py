"""SVG without a TeX installation: formulas set by matplotlib's mathtext (Computer Modern) and
written as outlines of their glyphs (each glyph defined once per document), so a page shows
them the same everywhere and offline.

Sizes are in points at 72 dpi, so one SVG user unit is one point.
"""
from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from xml.sax.saxutils import escape, quoteattr

from matplotlib.font_manager import FontProperties
from matplotlib.path import Path
from matplotlib.textpath import text_to_path

MATH_FONT = "cm"


@dataclass(frozen=True)
class Box:
    """Extent of set math: ``width``; ``height`` above and ``depth`` below the baseline."""

    width: float
    height: float
    depth: float

    @property
    def total(self) -> float:
        return self.height + self.depth


#: Formulas are set at this size and scaled: matplotlib's text-to-path works at 100 too, so setting
#: the glyphs reuses the parse that measured them.
_SET_SIZE = 100.0


def _prop(size: float) -> FontProperties:
    return FontProperties(size=size, math_fontfamily=MATH_FONT)


def fmt(v: float) -> str:
    text = f"{v:.2f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


_COMMANDS = {Path.MOVETO: "M", Path.LINETO: "L", Path.CURVE3: "Q", Path.CURVE4: "C"}


def _path_data(verts, codes) -> str:
    out = []
    for points, code in Path(verts, codes).iter_segments(curves=True, simplify=False):
        if code == Path.CLOSEPOLY:
            out.append("Z")
        elif code in _COMMANDS:
            out.append(_COMMANDS[code] + " ".join(fmt(v) for v in points))
    return "".join(out)


#: Outline of every glyph set so far (font units at _SET_SIZE, y up), by id; written once per document.
_GLYPHS: dict[str, str] = {}
#: The same outlines as matplotlib paths, for the PDF figures (:mod:`easpec.docgen.pdf`).
GLYPH_PATHS: dict[str, Path] = {}


def _glyph_id(key: str) -> str:
    """From the font and glyph (e.g. ``cmmi10-63``): the same in every run and document."""
    return "g-" + re.sub(r"[^A-Za-z0-9-]", "-", key)


@dataclass(frozen=True)
class SetMath:
    box: Box  # at _SET_SIZE
    glyphs: tuple[tuple[str, float, float, float], ...]  # glyph id, x, y, scale
    rules: tuple[str, ...]  # fraction bars and the like, as path data
    rule_paths: tuple[Path, ...] = ()  # the same, as matplotlib paths


@functools.lru_cache(maxsize=8192)
def set_math(tex: str) -> SetMath:
    """``tex`` set once by mathtext. Raises ValueError when mathtext cannot parse it."""
    prop = _prop(_SET_SIZE)
    width, height, depth, _, _ = text_to_path.mathtext_parser.parse(f"${tex}$", 72, prop)
    info, new_glyphs, rects = text_to_path.get_glyphs_mathtext(prop, f"${tex}$")
    for key, (verts, codes) in new_glyphs.items():
        _GLYPHS.setdefault(_glyph_id(key), _path_data(verts, codes))
        GLYPH_PATHS.setdefault(_glyph_id(key), Path(verts, codes))
    glyphs = tuple((_glyph_id(key), float(x), float(y), float(scale)) for key, x, y, scale in info)
    rules = tuple(_path_data(verts, codes) for verts, codes in rects)
    return SetMath(Box(float(width), float(height - depth), float(depth)), glyphs, rules,
                   tuple(Path(verts, codes) for verts, codes in rects))


def measure(tex: str, size: float = 10.0) -> Box:
    box = set_math(tex).box
    k = size / _SET_SIZE
    return Box(box.width * k, box.height * k, box.depth * k)


def math_group(tex: str, x: float, baseline: float, size: float = 10.0, fill: str = "#000",
               used: set[str] | None = None) -> str:
    """A formula whose baseline starts at (x, baseline), as uses of glyph outlines (``used``
    collects their ids for :func:`glyph_defs`); ``data-tex`` keeps its source."""
    m = set_math(tex)
    k = size / _SET_SIZE
    parts = [f'<g transform="translate({fmt(x)},{fmt(baseline)}) scale({fmt(k)},{fmt(-k)})" fill="{fill}" '
             f'data-tex={quoteattr(tex)}>']
    for gid, gx, gy, scale in m.glyphs:
        scaled = f" scale({fmt(scale)})" if scale != 1.0 else ""
        parts.append(f'<use href="#{gid}" transform="translate({fmt(gx)},{fmt(gy)}){scaled}"/>')
        if used is not None:
            used.add(gid)
    parts.extend(f'<path d="{d}"/>' for d in m.rules)
    return "".join(parts) + "</g>"


def glyph_defs(used: set[str]) -> str:
    return "".join(f'<path id="{gid}" d="{_GLYPHS[gid]}"/>' for gid in sorted(used))


class Canvas:
    """An SVG document built element by element. ``ops`` keeps what was drawn (rectangles, formulas,
    curves) for the PDF of the same figure; ``breaks`` are heights where a PDF of it may start a page."""

    def __init__(self, width: float, height: float, title: str) -> None:
        self.width, self.height = width, height
        self.ops: list[tuple] = []
        self.breaks: list[float] = []
        self.parts: list[str] = [
            '<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" markerHeight="7" '
            'orient="auto-start-reverse"><path d="M0 0L10 5L0 10z" fill="#333"/></marker></defs>',
            f'<rect x="0" y="0" width="{fmt(width)}" height="{fmt(height)}" fill="#fff"/>',
        ]
        self.title = title
        self.glyphs: set[str] = set()

    def open_group(self, cls: str, title: str, **data: str) -> None:
        attrs = "".join(f" data-{k}={quoteattr(v)}" for k, v in data.items())
        self.parts.append(f'<g class={quoteattr(cls)}{attrs}><title>{escape(title)}</title>')

    def close_group(self) -> None:
        self.parts.append("</g>")

    def rect(self, x: float, y: float, w: float, h: float, fill: str = "#fff", stroke: str = "#333",
             rx: float = 0.0, dash: str = "", width: float = 1.0) -> None:
        extra = f' stroke-dasharray="{dash}"' if dash else ""
        self.ops.append(("rect", x, y, w, h, fill, stroke, rx, dash, width))
        self.parts.append(f'<rect x="{fmt(x)}" y="{fmt(y)}" width="{fmt(w)}" height="{fmt(h)}" rx="{fmt(rx)}" '
                          f'fill="{fill}" stroke="{stroke}" stroke-width="{fmt(width)}"{extra}/>')

    def math(self, tex: str, cx: float, cy: float, size: float = 10.0, fill: str = "#000") -> None:
        """A formula centred on (cx, cy)."""
        box = measure(tex, size)
        self.ops.append(("math", tex, cx - box.width / 2, cy - box.total / 2 + box.height, size, fill))
        self.parts.append(math_group(tex, cx - box.width / 2, cy - box.total / 2 + box.height, size, fill,
                                     self.glyphs))

    def curve(self, points: list[tuple[float, float]], horizontal: bool = True, arrow: bool = True,
              stroke: str = "#333", dash: str = "") -> None:
        """A smooth line through ``points``: cubic pieces leaving and entering each point
        horizontally (or vertically), so it stays in the gaps between the columns (rows) it joins."""
        d = f"M{fmt(points[0][0])} {fmt(points[0][1])}"
        for (x0, y0), (x1, y1) in zip(points, points[1:]):
            if horizontal:
                mx = (x0 + x1) / 2
                d += f"C{fmt(mx)} {fmt(y0)} {fmt(mx)} {fmt(y1)} {fmt(x1)} {fmt(y1)}"
            else:
                my = (y0 + y1) / 2
                d += f"C{fmt(x0)} {fmt(my)} {fmt(x1)} {fmt(my)} {fmt(x1)} {fmt(y1)}"
        self.ops.append(("curve", tuple(points), horizontal, arrow, stroke, dash))
        marker = ' marker-end="url(#arrow)"' if arrow else ""
        extra = f' stroke-dasharray="{dash}"' if dash else ""
        self.parts.append(f'<path d="{d}" fill="none" stroke="{stroke}" stroke-width="1"{extra}{marker}/>')

    def cubics(self, start: tuple[float, float], pieces: list[tuple[tuple[float, float], ...]], arrow: bool = True,
               stroke: str = "#333", dash: str = "") -> None:
        """A line of cubic Bezier pieces from ``start``, each (control, control, end)."""
        self.ops.append(("cubics", (start, *(p for piece in pieces for p in piece)), arrow, stroke, dash))
        d = "M" + " ".join(fmt(v) for v in start) + "".join(
            "C" + " ".join(fmt(v) for p in piece for v in p) for piece in pieces)
        marker = ' marker-end="url(#arrow)"' if arrow else ""
        extra = f' stroke-dasharray="{dash}"' if dash else ""
        self.parts.append(f'<path d="{d}" fill="none" stroke="{stroke}" stroke-width="1"{extra}{marker}/>')

    def to_string(self) -> str:
        w, h = fmt(self.width), fmt(self.height)
        return (f'<?xml version="1.0" encoding="UTF-8"?>\n<svg xmlns="http://www.w3.org/2000/svg" width="{w}pt" '
                f'height="{h}pt" viewBox="0 0 {w} {h}">\n<title>{escape(self.title)}</title>\n'
                f"<defs>{glyph_defs(self.glyphs)}</defs>\n" + "\n".join(self.parts) + "\n</svg>\n")
