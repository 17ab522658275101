"""``index.html``: every agent's document with its figures, readable offline.

Formulas are SVG outlines set by mathtext (no MathJax, no fonts, no network); each distinct formula
is defined once and used wherever it appears. A formula is sized in ``em`` (set at SIZE points, one
em being SIZE), so that it takes the size of the text around it: body text, a heading, a caption.
Every function, behaviour and task has an id to link to; a behaviour's functions link to theirs.
"""
from __future__ import annotations

from html import escape

from . import content as ct
from . import document as doc
from . import notation as nt
from .svg import fmt, glyph_defs, math_group, measure

SIZE = 12.0
PAD = 1.5

STYLE = """
body { font-family: Georgia, 'Times New Roman', serif; max-width: 70em; margin: 2em auto; padding: 0 1em;
       color: #111; line-height: 1.45; }
h1, h2, h3 { font-weight: normal; }
h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.6em 0 1em; }
th, td { text-align: left; padding: 0.15em 0.9em 0.15em 0; border-bottom: 1px solid #e4e4e4; vertical-align: middle; }
th { font-weight: normal; color: #555; border-bottom: 1px solid #999; }
.eqs { margin: 0.6em 0 1em 1.5em; }
.eqs div.cont { padding-left: 3em; }
figure { margin: 1em 0 1.5em; overflow-x: auto; }
figure img { max-width: 100%; }
figcaption { color: #333; font-size: 0.95em; }
nav a { margin-right: 1em; }
svg.math { overflow: visible; }
"""


def _em(points: float) -> str:
    """A length of a formula set at SIZE points, in em of the text it sits in."""
    return f"{points / SIZE:.3f}".rstrip("0").rstrip(".") + "em"


class _Formulas:
    """Each distinct formula once, in a hidden SVG, made of glyphs defined once; shown through ``<use>``."""

    def __init__(self) -> None:
        self.ids: dict[str, str] = {}

    def inline(self, tex: str) -> str:
        box = measure(tex, SIZE)
        fid = self.ids.setdefault(tex, f"m{len(self.ids)}")
        w, h = box.width + 2 * PAD, box.total + 2 * PAD
        return (f'<svg class="math" role="img" aria-label="{escape(tex)}" width="{_em(w)}" height="{_em(h)}" '
                f'viewBox="0 0 {fmt(w)} {fmt(h)}" style="vertical-align:-{_em(box.depth + PAD)}">'
                f'<use href="#{fid}" x="{fmt(PAD)}" y="{fmt(PAD + box.height)}"/></svg>')

    def definitions(self) -> str:
        glyphs: set[str] = set()
        formulas = "".join(f'<g id="{fid}">{math_group(tex, 0.0, 0.0, SIZE, used=glyphs)}</g>'
                           for tex, fid in self.ids.items())
        return (f'<svg xmlns="http://www.w3.org/2000/svg" style="display:none"><defs>{glyph_defs(glyphs)}'
                f"{formulas}</defs></svg>")


def _part(p: ct.Inline, math: _Formulas) -> str:
    if isinstance(p, ct.Linked):
        return f'<a href="#{escape(p.anchor)}">{math.inline(p.math.tex)}</a>'
    return math.inline(p.tex) if isinstance(p, ct.Math) else escape(p)


def _inline(parts, math: _Formulas) -> str:
    return "".join(_part(p, math) for p in parts)


def _id(anchor: str) -> str:
    return f' id="{escape(anchor)}"' if anchor else ""


def _block(b: ct.Block, math: _Formulas) -> str:
    if isinstance(b, ct.Heading):
        tag = "h3" if b.level == 1 else "h4"
        return f"<{tag}{_id(b.anchor)}>{_inline(b.parts, math)}</{tag}>"
    if isinstance(b, ct.Para):
        return f"<p>{_inline(b.parts, math)}</p>"
    if isinstance(b, ct.Figure):
        return (f'<figure><img src="{escape(b.file)}" alt="{escape(b.file)}">'
                f"<figcaption>{_inline(b.caption, math)}</figcaption></figure>")
    if isinstance(b, ct.Items):
        anchors = b.anchors or ("",) * len(b.items)
        return "<ul>" + "".join(f"<li{_id(a)}>{_inline(i, math)}</li>" for i, a in zip(b.items, anchors)) + "</ul>"
    if isinstance(b, ct.Table):
        head = "".join(f"<th>{escape(h)}</th>" for h in b.header)
        rows = "".join("<tr>" + "".join(f"<td>{_inline(c, math)}</td>" for c in row) + "</tr>" for row in b.rows)
        return f"<table><tr>{head}</tr>{rows}</table>"
    if isinstance(b, ct.Equations):
        lines = []
        for row in b.rows:
            for n, f in enumerate(ct.row_formulas(row)):
                lines.append(f'<div{" class=cont" if n else ""}>{math.inline(f)}</div>')
        return '<div class="eqs">' + "".join(lines) + "</div>"
    raise TypeError(type(b).__name__)


def index_html(specs: list[doc.Spec]) -> str:
    math = _Formulas()
    body: list[str] = []
    agents = [(s, a) for s in specs for a in s.agents]
    body.append("<nav>" + "".join(f'<a href="#{ct.file_stem(a.sym)}">{math.inline(nt.symbol_tex(a.sym))}</a>'
                                  for _, a in agents) + "</nav>")
    for spec, agent in agents:
        stem = ct.file_stem(agent.sym)
        body.append(f'<h2 id="{stem}">Agent {math.inline(nt.symbol_tex(agent.sym))} '
                    f'<small>(<a href="{stem}.tex">{stem}.tex</a>)</small></h2>')
        body.extend(_block(b, math) for b in ct.agent_blocks(spec, agent))
    files = ", ".join(sorted({s.file for s in specs}))
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>Specification: {escape(files)}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n"
            f"<h1>Specification {escape(files)}</h1>\n<p>Generated by spec-doc from the checked spec. Formulas and "
            "figures are SVG and need no network.</p>\n"
            + "\n".join(body) + "\n" + math.definitions() + "\n</body>\n</html>\n")
