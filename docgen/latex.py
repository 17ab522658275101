"""``AGENT.tex``: the agent's document in LaTeX (article class; amsmath, amssymb, array, longtable and
graphicx, all of them in every TeX distribution).

Tables are longtables whose columns wrap (``p`` columns, ragged right) at widths measured here with
mathtext, so that every table fits the text width: a formula in a cell is cut into pieces at its
outermost commas, and each column is at least as wide as its widest unbreakable piece. Figures are
the PDFs spec-doc writes next to the .tex, scaled to fit the page; a figure of several pages (a
dataflow diagram cut between its statements) is included page by page.
"""
from __future__ import annotations

import functools
import math
from pathlib import Path

import matplotlib
from matplotlib import ft2font

from . import content as ct
from . import document as doc
from . import notation as nt
from .pdf import FIGURE_HEIGHT, TEXT_WIDTH
from .reading import printable
from .svg import measure

_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
            "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}

#: The article class at 10 pt: column separation in points (its text width, and the most of its
#: text height a figure takes: :mod:`easpec.docgen.pdf`, which cuts figures into pages that fit).
TABCOLSEP = 6.0
#: mathtext's Computer Modern is close to TeX's, not equal: tables are set this much narrower, and a
#: column is this much wider than what it holds that no line can break.
SLACK, MARGIN = 0.96, 1.04
PACKAGES = ("amsmath", "amssymb", "array", "longtable", "graphicx")

#: Page sizes (width, height in points) of each figure's PDF, by the figure's file name (.svg).
FigureSizes = dict[str, list[tuple[float, float]]]


def escape_text(text: str) -> str:
    return "".join(_SPECIAL.get(c, c) for c in text)


def _inline_part(p: ct.Inline) -> str:
    if isinstance(p, ct.Linked):
        p = p.math
    return f"${p.tex}$" if isinstance(p, ct.Math) else escape_text(p)


def _inline(parts) -> str:
    return "".join(_inline_part(p) for p in parts)


# ---- tables --------------------------------------------------------------------------------------
def math_chunks(tex: str) -> list[str]:
    """A formula cut after each comma and at each ``\\ `` outside braces: pieces that a line may
    break between (each still a formula: brackets need not balance in TeX)."""
    out, depth, start, k = [], 0, 0, 0
    while k < len(tex):
        c = tex[k]
        if c == "\\":
            if tex[k + 1:k + 2] == " " and depth == 0:  # the space itself goes: the cell puts one between
                out.append(tex[start:k])
                start = k + 2
            k += 2
            continue
        depth += {"{": 1, "}": -1}.get(c, 0)
        if c == "," and depth == 0:
            out.append(tex[start:k + 1])
            start = k + 1
        k += 1
    out.append(tex[start:])
    return [p.strip() for p in out if p.strip()]


@functools.lru_cache(maxsize=None)
def _roman() -> ft2font.FT2Font:
    """Computer Modern Roman (cmr10, as matplotlib ships it), at 100 pt."""
    font = ft2font.FT2Font(str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "cmr10.ttf"))
    font.set_size(100, 72)
    return font


@functools.lru_cache(maxsize=4096)
def _text_width(text: str) -> float:
    """A word of roman text at 10 pt, from the font's advances (no formula to parse)."""
    font = _roman()
    font.set_text(text, 0.0)
    return font.get_width_height()[0] / 64 / 10


#: A piece of a cell: its LaTeX, its width, and whether a space (a place to break) comes before it.
Unit = tuple[str, float, bool]


def cell_units(cell: tuple[ct.Inline, ...]) -> list[Unit]:
    """What a cell is made of: words of text and pieces of formulas, none of which a line breaks
    inside."""
    out: list[Unit] = []
    glue = False
    for p in cell:
        if isinstance(p, ct.Linked):
            p = p.math
        if isinstance(p, ct.Math):
            for n, c in enumerate(math_chunks(p.tex)):
                out.append((f"${c}$", measure(c, 10.0).width, glue or n > 0))
                glue = False
            continue
        words = p.split()
        for n, w in enumerate(words):
            out.append((escape_text(w), _text_width(w), (glue or p[:1].isspace()) if n == 0 else True))
        glue = (glue or p[:1].isspace()) if not words else p[-1:].isspace()
    return out


def _runs(units: list[Unit]) -> list[float]:
    """Widths of what a line cannot break inside: units with no space between them."""
    runs: list[float] = []
    for _, w, space in units:
        if space or not runs:
            runs.append(w)
        else:
            runs[-1] += w
    return runs


def column_widths(table: ct.Table) -> list[float]:
    """Each column's width in points: as wide as its longest cell when all fit, else the room left
    by the narrowest widths shared out in proportion to what each column would take more."""
    n = len(table.header)
    space = _text_width("a a") - 2 * _text_width("a")
    least, natural = [0.0] * n, [0.0] * n
    for row in ((tuple((h,) for h in table.header)),) + table.rows:
        for k, cell in enumerate(row):
            runs = _runs(cell_units(cell))
            least[k] = max([least[k]] + [MARGIN * w + 1.0 for w in runs])
            natural[k] = max(natural[k], sum(runs) + space * max(len(runs) - 1, 0))
    room = SLACK * TEXT_WIDTH - 2 * TABCOLSEP * n
    if sum(natural) <= room:  # a little more than measured, so that TeX's wider glyphs do not wrap a line
        more = min(room - sum(natural), 0.08 * sum(natural))
        return [w + more * w / sum(natural) for w in natural] if sum(natural) > 0 else natural
    extra, wanted = room - sum(least), [b - a for a, b in zip(least, natural)]
    if extra <= 0 or sum(wanted) <= 0:
        return least
    return [a + extra * w / sum(wanted) for a, w in zip(least, wanted)]


def column_spec(widths: list[float]) -> str:
    """Wrapping columns, ragged right, as fractions of the line width."""
    return "".join(r">{\raggedright\arraybackslash}p{" + f"{w / TEXT_WIDTH:.3f}" + r"\linewidth}"
                   for w in widths)


def _cell(cell: tuple[ct.Inline, ...]) -> str:
    return "".join((" " if space and k else "") + text for k, (text, _, space) in enumerate(cell_units(cell)))


def _table(b: ct.Table) -> list[str]:
    head = " & ".join(escape_text(h) for h in b.header) + r" \\"
    lines = ["", r"\begin{longtable}{" + column_spec(column_widths(b)) + "}", r"\hline", head, r"\hline",
             r"\endhead"]
    lines += ["  " + " & ".join(_cell(cell) for cell in row) + r" \\" for row in b.rows]
    return lines + [r"\hline", r"\end{longtable}"]


# ---- figures -------------------------------------------------------------------------------------
def figure_scale(width: float, height: float) -> float:
    """The fraction of the line width a figure's page takes: its own size, or less to fit the page."""
    return min(width, TEXT_WIDTH, width * FIGURE_HEIGHT / height) / TEXT_WIDTH


def pdf_name(svg: str) -> str:
    return svg.removesuffix(".svg") + ".pdf"


def _figure(b: ct.Figure, figures: FigureSizes | None) -> list[str]:
    sizes = (figures or {}).get(b.file) or [(TEXT_WIDTH, FIGURE_HEIGHT)]
    lines = ["", r"\begin{center}"]
    for page, (w, h) in enumerate(sizes, 1):
        # rounded down: a figure is never set larger than its own size (0.4855 as 0.486 would be)
        options = f"width={math.floor(figure_scale(w, h) * 1000) / 1000:.3f}" + r"\linewidth" + \
            (f",page={page}" if len(sizes) > 1 else "")
        lines.append(r"\includegraphics[" + options + "]{" + pdf_name(b.file) + "}" + r"\par")
    caption = r"\small Figure: \texttt{" + escape_text(pdf_name(b.file)) + "}. " + _inline(b.caption)
    return lines + [r"\medskip", r"{" + caption + "}", r"\end{center}"]


def _equations(b: ct.Equations) -> list[str]:
    rows = []
    for row in b.rows:
        text = f"  {row.lhs} &{row.rel} {row.lines[0]}"
        for cont in row.lines[1:]:
            text += " \\\\\n  &\\quad " + cont
        rows.append(text)
    return ["", r"\begin{align*}", " \\\\\n".join(rows), r"\end{align*}"]


def _block(b: ct.Block, figures: FigureSizes | None = None) -> list[str]:
    if isinstance(b, ct.Heading):
        label = r"\label{" + b.anchor + "}" if b.anchor else ""
        return ["", ("\\section{" if b.level == 1 else "\\subsection{") + _inline(b.parts) + "}" + label]
    if isinstance(b, ct.Para):
        return ["", _inline(b.parts)]
    if isinstance(b, ct.Figure):
        return _figure(b, figures)
    if isinstance(b, ct.Items):
        return ["", r"\begin{itemize}"] + [r"  \item " + _inline(i) for i in b.items] + [r"\end{itemize}"]
    if isinstance(b, ct.Table):
        return _table(b)
    if isinstance(b, ct.Equations):
        return _equations(b)
    raise TypeError(type(b).__name__)


def agent_tex(spec: doc.Spec, agent: doc.Agent, figures: FigureSizes | None = None) -> str:
    """The document; ``figures`` gives the page sizes of the PDFs it includes (by default each is
    set one line wide)."""
    blocks = ct.agent_blocks(spec, agent)
    lines = [
        f"% Generated by spec-doc from {printable(spec.file)}: edit the spec, not this file.",
        r"\documentclass[10pt]{article}",
        *(r"\usepackage{" + p + "}" for p in PACKAGES),
        r"\allowdisplaybreaks",
        r"\title{Agent $" + nt.symbol_tex(agent.sym) + "$}",
        r"\author{}",
        r"\date{}",
        r"\begin{document}",
        r"\maketitle",
    ]
    for b in blocks:
        lines.extend(_block(b, figures))
    lines += ["", r"\end{document}", ""]
    return "\n".join(lines)
