"""spec-doc: the LaTeX document, the structure and dataflow figures, DOT and the HTML page.

What each figure must show is taken from the checked model (the compiler's own view of the spec),
not from docgen's reading of it, so a block or buffer that docgen drops fails here.
"""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

import pytest
from conftest import ROOT, check_golden
from hypothesis import given
from hypothesis import strategies as st
from matplotlib.mathtext import MathTextParser

from easpec.compiler import model, syntax
from easpec.compiler.diagnostics import DiagnosticSink
from easpec.compiler.driver import compile_paths
from easpec.compiler.parser import parse_source
from easpec.compiler.source import SourceFile
from easpec.docgen import cli
from easpec.docgen.layout import spread
from easpec.docgen.notation import signature_tex, symbol_tex
from easpec.docgen.reading import read

SVG = "{http://www.w3.org/2000/svg}"
SPEC = ROOT / "spec" / "a1.spec"


@pytest.fixture(scope="module")
def docs(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("doc")
    import os
    cwd = os.getcwd()
    os.chdir(ROOT)  # file names print as spec/a1.spec, as in the golden
    try:
        assert cli.main(["spec/", "-o", str(out), "-q"]) == 0
    finally:
        os.chdir(cwd)
    return out


@pytest.fixture(scope="module")
def checked() -> tuple[model.CheckedSpec, ...]:
    result = compile_paths([SPEC, SPEC.parent / "a2.spec"], generate=False)  # both agents of spec/, as spec-doc spec/
    assert result.ok
    return result.checked


def _definitions(checked: tuple[model.CheckedSpec, ...]):
    """(element, function) of every function definition: an element declared `like` another shares it."""
    for agent in (a for cs in checked for a in cs.agents):
        for el in agent.elements:
            if el.definition == el.slot:
                for f in el.functions:
                    yield el, f


def _stem(symbol) -> str:
    return "_".join([symbol.main, *symbol.left_sup, *symbol.right_sub]).replace("'", "prime")


# ---- the files -------------------------------------------------------------------------------------
def test_spec_doc_writes_every_document(docs, checked):
    functions = list(_definitions(checked))
    # Figs. 5-11: e_{1,1} three, r_{1,1} one, c_1 eight (with pb_eol_eih_ff); the predictive servos:
    # r_{1,3} one, c_1 four; a_2: e_{2,1} three, c_2 three
    assert len(functions) == 23
    figures = {"a_1-structure", "a_2-structure", "a_1-c_1-track_ball"}  # and the task of a_1 as a state machine
    figures |= {_stem(f.symbol) for _, f in functions}
    expected = {"a_1.tex", "a_2.tex", "index.html"} | {f"{stem}.{ext}" for stem in figures for ext in ("svg", "pdf", "dot")}
    assert {p.name for p in docs.iterdir()} == expected


def test_tex_matches_golden(docs, update_golden):
    check_golden(ROOT / "tests" / "golden" / "docgen" / "a_1.tex", (docs / "a_1.tex").read_text(encoding="utf-8"),
                 update_golden)


def _tex_formulas(tex: str) -> list[str]:
    """Every formula of the .tex: inline $...$ and each line of each align* (without & and \\\\)."""
    out = re.findall(r"(?<!\\)\$(.+?)(?<!\\)\$", tex)
    for block in re.findall(r"\\begin\{align\*\}\n(.*?)\n\\end\{align\*\}", tex, re.S):
        for line in block.split("\\\\\n"):
            out.append(line.replace("&", "").strip())
    return out


def test_every_formula_renders_with_mathtext(docs):
    tex = (docs / "a_1.tex").read_text(encoding="utf-8")
    formulas = _tex_formulas(tex)
    assert len(formulas) > 300
    assert r"{}^{c}c_{1}^{i+1} = {}^{c,c}f_{1,2}({}^{c}c_{1}^{i}, {}^{e}_{x}c_{1,1,2}^{i}, {}^{r}_{x}c_{1,1}^{i})" in formulas
    parser = MathTextParser("agg")  # rasterises: a formula that parses but cannot be drawn fails too
    for f in formulas:
        parser.parse(f"${f}$", dpi=72)


def test_tex_is_a_plain_article(docs):
    """Packages of every TeX distribution only (amsmath and the LaTeX tools: array, longtable, graphicx)."""
    tex = (docs / "a_1.tex").read_text(encoding="utf-8")
    assert set(re.findall(r"\\usepackage\{(\w+)\}", tex)) <= {"amsmath", "amssymb", "array", "longtable", "graphicx"}
    assert tex.count(r"\begin{") == tex.count(r"\end{")
    assert r"\documentclass[10pt]{article}" in tex


# ---- dataflow diagrams: everything of the function, nothing overlapping -------------------------------
_PRIMITIVE_TITLES = {"rt.compose": "*", "rt.mul": "*", "rt.transform_point": "*", "rt.rotate": "*", "rt.inverse": "^{-1}",
                     "rt.add": "+", "rt.sub": "-", "rt.div": "/", "rt.neg": "-", "rt.is_none": "==",
                     "rt.not": "not", "rt.and": "and", "rt.or": "or", "rt.lt": "<", "rt.le": "<=", "rt.gt": ">",
                     "rt.ge": ">=", "rt.eq": "==", "rt.ne": "!="}


def _blocks(ir, cs: tuple[model.CheckedSpec, ...], out: Counter) -> None:
    """The blocks a diagram must have for an IR expression: one per operation, operator, ?? and field."""
    names = {o.slot: o.name for c in cs for o in c.operations}
    if isinstance(ir, model.Op) and ir.function == "ctx.now":  # `now`, like `period`: a value, no block
        children = ()
    elif isinstance(ir, model.Op) and ir.function.startswith("ctx."):  # new(x), age(x), origin(x), at(x, t)
        out[ir.function[4:]] += 1
        children = ir.args
    elif isinstance(ir, model.Op):
        out[names.get(ir.function) or _PRIMITIVE_TITLES[ir.function]] += 1
        children = ir.args
    elif isinstance(ir, model.Coalesce):
        out["??"] += 1
        children = (ir.value, ir.default)
    elif isinstance(ir, model.Field):
        out["." + ir.name] += 1
        children = (ir.obj,)
    elif isinstance(ir, model.ListLit):
        out["[...]"] += 1
        children = ir.items
    else:
        children = ()
    for c in children:
        _blocks(c, cs, out)


def _own_reads(ir, space: str, out: set[str]) -> set[str]:
    """The slots of ``space`` an expression reads itself: not those of a value read from the
    function that writes it (model.Written), which its figure shows as one node."""
    if isinstance(ir, model.Ref) and ir.space == space:
        out.add(ir.slot)
    if not isinstance(ir, model.Written):
        for c in model.children(ir):
            _own_reads(c, space, out)
    return out


def _written(ir, out: set[str]) -> set[str]:
    if isinstance(ir, model.Written):
        out.add(repr(ir.value))
    for c in model.children(ir):
        _written(c, out)
    return out


def _memory_reads(ir, out: set[str]) -> None:
    if isinstance(ir, model.Written):
        return
    if isinstance(ir, model.Ref) and ir.space == "memory":
        out.add(ir.slot)
    for c in getattr(ir, "args", ()) + getattr(ir, "items", ()):
        _memory_reads(c, out)
    for name in ("obj", "value", "default"):
        if hasattr(ir, name) and not isinstance(getattr(ir, name), str):
            _memory_reads(getattr(ir, name), out)


def _nodes(svg: Path, group: str = "node") -> list[tuple[str, str, tuple[float, float, float, float]]]:
    """(kind, title, box) of every group of class ``group`` (node, element, buffer) of a figure."""
    out = []
    for g in ET.parse(svg).getroot().iter(f"{SVG}g"):
        cls = g.get("class", "").split()
        if cls and cls[0] == group:
            r = g.find(f"{SVG}rect")
            box = tuple(float(r.get(k)) for k in ("x", "y", "width", "height"))
            out.append((g.get("data-kind") or g.get("data-direction"), g.find(f"{SVG}title").text, box))
    return out


def _overlapping(boxes):
    for i, (x, y, w, h) in enumerate(boxes):
        for x2, y2, w2, h2 in boxes[i + 1:]:
            if x < x2 + w2 and x2 < x + w and y < y2 + h2 and y2 < y + h:
                return (x, y, w, h), (x2, y2, w2, h2)
    return None


#: the values the operations written in spec/a1.spec name in their bodies (drawn where they are called)
_OPERATION_VALUES = {named.target.sym.text for item in parse_source(SourceFile("spec/a1.spec", SPEC.read_text()),
                                                                    DiagnosticSink()).items
                     if isinstance(item, syntax.AgentDecl) for el in item.elements for op in el.members
                     if isinstance(op, syntax.OperationDecl) for named in op.body}


def test_each_function_diagram_shows_its_buffers_memory_and_blocks(docs, checked):
    for el, f in _definitions(checked):
        nodes = _nodes(docs / f"{_stem(f.symbol)}.svg")
        titles = {kind: [t for k, t in ((k, t) for k, t, _ in nodes) if k == kind] for kind in
                  ("input", "memory", "operation", "output", "memory-out", "value", "next")}
        inputs = {b.slot: b.symbol.text() for b in el.inputs}
        banded = any(g.get("data-band") is not None for g in ET.parse(docs / f"{_stem(f.symbol)}.svg").getroot().iter())
        once = (lambda ts: sorted(set(ts))) if banded else sorted  # a banded figure shows a source in each band
        own = set().union(*(_own_reads(s.value, "input", set()) for s in f.statements))
        assert once(titles["input"]) == sorted(inputs[s] for s in own), f.symbol
        assert len(set(titles["next"])) == len(set().union(*(_written(s.value, set()) for s in f.statements)))
        memory = {m.slot: m.name for m in el.memory}
        reads: set[str] = set()
        for s in f.statements:
            _memory_reads(s.value, reads)
        assert once(t.rsplit(".", 1)[-1] for t in titles["memory"]) == sorted(memory[s] for s in reads)
        expected: Counter = Counter()
        for s in f.statements:
            if not s.implied:  # (a value an operation's body names: drawn in the call's expansion)
                _blocks(s.value, checked, expected)
        assert Counter(titles["operation"]) == expected, f.symbol
        outputs = {b.slot: b.symbol.text() for b in el.outputs}
        assert sorted(titles["output"]) == sorted(outputs[s] for k, s in f.writes if k == "output")
        assert sorted(t.rsplit(".", 1)[-1] for t in titles["memory-out"]) == \
            sorted(memory[s] for k, s in f.writes if k == "memory")
        named = [s.symbol for s in f.statements if s.kind == "local" and not s.implied]  # and the operations' values
        assert sorted(t for t in titles["value"] if t not in _OPERATION_VALUES) == sorted(named), f.symbol
        assert _overlapping([box for _, _, box in nodes]) is None, f.symbol


def test_fig_11_has_the_paper_s_inputs_and_blocks(docs):
    nodes = _nodes(docs / "f_c_e_1_3.svg")
    titles = {t for _, t, _ in nodes}
    assert {"^r_x c_{1,2}", "^e_x c_{1,1}", "^c c_1.^E_C T", "^c c_1.^E_O T_d", "^e_y c_{1,1}",
            "realisable_increment", "limit_to_workspace", "aligned", "^E_O P_c", "^E_O P_p", "^E T_{d,p}",
            "^e_x c_{1,1,2}", "^c c_1.^E T_{d',p}"} <= titles


def test_structure_figure_shows_every_element_buffer_and_link(docs, checked):
    root = ET.parse(docs / "a_1-structure.svg").getroot()
    agent = checked[0].agents[0]
    elements = _nodes(docs / "a_1-structure.svg", "element")
    assert sorted((k, t) for k, t, _ in elements) == sorted((e.kind, e.symbol.text()) for e in agent.elements)
    buffers = _nodes(docs / "a_1-structure.svg", "buffer")
    assert sorted((k, t) for k, t, _ in buffers) == sorted((b.direction, b.symbol.text()) for e in agent.elements
                                                           for b in e.inputs + e.outputs)
    links = [g for g in root.iter(f"{SVG}g") if g.get("class") == "link"]
    assert len(links) == len(agent.links)
    assert _overlapping([box for _, _, box in elements]) is None
    assert _overlapping([box for _, _, box in buffers]) is None
    # the paper's layout: real elements at the bottom, virtual above them, the control subsystem on top
    rows = [[box for k, _, box in elements if k.startswith(prefix)] for prefix in ("control", "virtual", "real")]
    for upper, lower in zip(rows, rows[1:]):
        assert max(y + h for _, y, _, h in upper) < min(y for _, y, _, _ in lower)


def test_dot_files_name_every_node(docs):
    for dot in docs.glob("*.dot"):
        text = dot.read_text(encoding="utf-8")
        assert text.startswith("digraph ") and text.rstrip().endswith("}")
        assert text.count("{") == text.count("}")
        svg = dot.with_suffix(".svg")
        for group in ("node", "buffer"):
            for _, title, _ in _nodes(svg, group):
                assert f'label="{title.replace(chr(92), chr(92) * 2)}"' in text, (dot.name, title)


def test_index_html_is_offline_and_complete(docs):
    html = (docs / "index.html").read_text(encoding="utf-8")
    assert not re.search(r"(src|href)=\"(https?:)?//", html)
    for src in re.findall(r'<img src="([^"]+)"', html):
        assert (docs / src).exists(), src
    used = set(re.findall(r'<use href="#(m\d+)"', html))
    defined = set(re.findall(r'<g id="(m\d+)"', html))
    assert used and used <= defined
    assert len(re.findall(r"<img src=", html)) == 26  # two structure figures, 23 functions and the task


# ---- the command ---------------------------------------------------------------------------------------
def test_bad_spec_gets_located_diagnostics_and_no_documents(tmp_path, capsys, monkeypatch):
    bad = tmp_path / "bad.spec"
    bad.write_text(SPEC.read_text(encoding="utf-8").replace("^e_x c_{1,1,2}^i^{-1} * ^0_E T_d",
                                                            "^e_x c_{1,1,2}^i * ^0_E T_d"), encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "doc"
    assert cli.main(["bad.spec", "-o", str(out)]) == 1
    captured = capsys.readouterr()
    assert re.search(r"^bad\.spec:\d+:\d+: error: .*\[frame\]$", captured.out, re.M), captured.out
    assert "hint:" in captured.out
    assert not out.exists()


def test_missing_path_is_a_usage_error(tmp_path, capsys):
    assert cli.main([str(tmp_path / "nothing"), "-o", str(tmp_path / "doc")]) == 2
    assert "no such file or folder" in capsys.readouterr().err


def test_unwritable_output_is_an_error_not_a_traceback(tmp_path, capsys):
    (tmp_path / "file").write_text("", encoding="utf-8")
    assert cli.main([str(SPEC), "-o", str(tmp_path / "file" / "doc")]) == 1
    assert "spec-doc: error: cannot write to" in capsys.readouterr().err


def test_help_says_what_is_written(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for word in ("spec-doc", "-o DIR", "AGENT.tex", "AGENT-structure.svg", "FUNCTION.svg", ".dot", "index.html",
                 "exit status"):
        assert word in text


# ---- notation and layout ----------------------------------------------------------------------------
def test_signatures_are_the_paper_s_equations():
    spec = read([SPEC]).specs[0]
    c1 = spec.agents[0].element("c_1")
    by_name = {f.sym.spec: f for f in c1.functions}
    assert signature_tex(by_name["^{c,c}f_{1,2}"], c1) == (
        r"{}^{c}c_{1}^{i+1}", r"{}^{c,c}f_{1,2}({}^{c}c_{1}^{i}, {}^{e}_{x}c_{1,1,2}^{i}, {}^{r}_{x}c_{1,1}^{i})")
    assert signature_tex(by_name["^{c,c}f_{1,3}"], c1) == (
        r"{}^{c}c_{1}^{i+1}",
        r"{}^{c,c}f_{1,3}({}^{c}c_{1}^{i}, {}^{e}_{x}c_{1,1}^{i}, {}^{e}_{x}c_{1,1,2}^{i}, {}^{r}_{x}c_{1,2}^{i})")
    assert signature_tex(by_name["^{c,e}f_{1,3}"], c1) == (
        r"{}^{e}_{y}c_{1,1}^{i+1}",
        r"{}^{c,e}f_{1,3}({}^{c}c_{1}^{i}, {}^{e}_{x}c_{1,1}^{i}, {}^{e}_{x}c_{1,1,2}^{i}, {}^{r}_{x}c_{1,2}^{i})")
    fig7 = spec.agents[0].element("e_{1,1}").functions[0]
    assert symbol_tex(fig7.statements[1].target) == r"{}^{0}_{E}T_{d'}"
    # a value of i+1 read from its writer: the arguments are what the writer reads
    e11 = spec.agents[0].element("e_{1,1}")
    assert signature_tex(e11.functions[1], e11) == (
        r"{}^{E}_{y}e_{1,1}^{i+1}", r"{}^{e,E}f_{1,1}({}^{e}e_{1,1}^{i}, {}^{c}_{x}e_{1,1}^{i})")


@given(st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(0, 50)), min_size=1, max_size=30), st.floats(0, 20))
def test_spread_keeps_order_and_gaps(items, gap):
    centres, widths = [c for c, _ in items], [w for _, w in items]
    placed = spread(centres, widths, gap)
    for (a, wa), (b, wb) in zip(zip(placed, widths), zip(placed[1:], widths[1:])):
        assert b - a >= (wa + wb) / 2 + gap - 1e-6


def test_compiler_does_not_import_docgen():
    for path in (ROOT / "compiler").rglob("*.py"):
        assert "docgen" not in path.read_text(encoding="utf-8"), path
    # docgen reaches the compiler through its adapter (and the CLI's file collection) only
    for path in (ROOT / "docgen").glob("*.py"):
        if path.name not in ("reading.py", "cli.py"):
            assert "easpec.compiler" not in path.read_text(encoding="utf-8"), path


@pytest.mark.parametrize("name", ["a_1-structure.svg", "f_c_e_1_3.svg"])
def test_readme_figures_are_up_to_date(docs, name, update_golden):
    """docs/figures/ shows what spec-doc writes for spec/ (Fig. 3 and Fig. 11 in the README)."""
    check_golden(ROOT / "docs" / "figures" / name, (docs / name).read_text(encoding="utf-8"), update_golden)


@pytest.mark.parametrize("spec", sorted([*(ROOT / "tests" / "specs").glob("*.spec"), *(ROOT / "examples").glob("*/*.spec")]),
                         ids=lambda p: p.name)
def test_other_specs_get_documents_too(spec, tmp_path):
    out = tmp_path / "doc"
    assert cli.main([str(spec), "-o", str(out), "-q"]) == 0
    for svg in out.glob("*.svg"):
        for group in ("node", "element", "buffer"):
            assert _overlapping([box for _, _, box in _nodes(svg, group)]) is None, (svg.name, group)
    parser = MathTextParser("path")
    for f in _tex_formulas((out / "a_1.tex").read_text(encoding="utf-8")):
        parser.parse(f"${f}$", dpi=72)


@st.composite
def _dags(draw):
    n = draw(st.integers(1, 14))
    sizes = draw(st.lists(st.tuples(st.floats(0, 80), st.floats(1, 40)), min_size=n, max_size=n))
    edges = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=3 * n))
    roles = draw(st.lists(st.sampled_from(["inner", "source", "sink", "floating"]), min_size=n, max_size=n))
    edges = sorted({(a, b) for a, b in edges if a < b and roles[b] not in ("source", "floating")
                    and roles[a] != "sink"})
    return sizes, roles, edges


@given(_dags())
def test_layered_layout_never_overlaps_nodes(dag):
    from easpec.docgen.layout import LayoutNode, layered
    sizes, roles, edges = dag
    nodes = [LayoutNode(str(i), w, h, role) for i, ((w, h), role) in enumerate(zip(sizes, roles))]
    lay = layered(nodes, [(str(a), str(b)) for a, b in edges])
    boxes = [(n.x - n.width / 2, n.y - n.height / 2, n.width, n.height) for n in lay.nodes.values()]
    assert _overlapping([b for b in boxes if b[2] > 0]) is None
    for a, b, points in lay.edges:  # edges run left to right, from a node's right side to the next's left
        assert lay.nodes[a].layer < lay.nodes[b].layer
        assert points[0][0] <= points[-1][0]
        others = [(n.x - n.width / 2, n.y - n.height / 2, n.width, n.height) for n in lay.nodes.values()
                  if n.id not in (a, b) and n.width > 0]
        for (x0, y0), (x1, y1) in zip(points, points[1:]):  # the curve as the SVG draws it
            for t in (i / 16 for i in range(17)):
                y = (1 - t) ** 3 * y0 + 3 * (1 - t) ** 2 * t * y0 + 3 * (1 - t) * t ** 2 * y1 + t ** 3 * y1
                x = (1 - t) ** 3 * x0 + 3 * (1 - t) ** 2 * t * (x0 + x1) / 2 + 3 * (1 - t) * t ** 2 * (x0 + x1) / 2 \
                    + t ** 3 * x1
                assert not any(bx + 0.5 < x < bx + bw - 0.5 and by + 0.5 < y < by + bh - 0.5
                               for bx, by, bw, bh in others), (a, b, x, y)
    assert all(0 <= x0 <= x1 <= lay.width and 0 <= y0 and y0 + h <= lay.height + 1e-6
               for x0, y0, w, h in boxes for x1 in [x0 + w])


def test_tasks_and_conditions_are_in_the_document(docs):
    """The paper's task track_ball: every transition of it, its conditions as formulas."""
    tex = (docs / "a_1.tex").read_text(encoding="utf-8")
    assert r"\section{Task $\mathrm{track\_ball}$ of $c_{1}$}" in tex
    for source, target in (("position", "pb_eol_sac"), ("pb_eol_sac", "pb_eol_eih"), ("pb_eol_eih", "pb_eol_sac")):
        assert (rf"\mathrm{{{source.replace('_', chr(92) + '_')}}} \rightarrow "
                rf"\mathrm{{{target.replace('_', chr(92) + '_')}}}") in tex
    assert r"error: $({}^{r}_{x}c_{1,2} = \varnothing \wedge" in tex


# ---- documents that read well: tables that fit, agents linked, tasks, figures in the PDF, DOT, HTML ----
TEXT_WIDTH = 345.0  # pt: the text width of the 10 pt article class
_MATH = MathTextParser("path")


def _width(tex: str) -> float:
    """The width of a formula at 10 pt as mathtext sets it (Computer Modern, as TeX sets it; set at
    100 pt, which mathtext measures in whole points)."""
    from matplotlib.font_manager import FontProperties
    return _MATH.parse(f"${tex}$", 72, FontProperties(size=100, math_fontfamily="cm")).width / 10


def _longtables(tex: str) -> list[tuple[str, list[str]]]:
    """(column spec, rows) of every longtable of a .tex."""
    out = []
    for spec, body in re.findall(r"\\begin\{longtable\}\{(.*?)\}\n(.*?)\\end\{longtable\}", tex, re.S):
        rows = [r.strip().removesuffix(r"\\").strip() for r in body.split("\n")
                if r.strip().endswith(r"\\") and "&" in r]
        out.append((spec, rows))
    return out


def _runs(cell: str) -> list[str]:
    """What a line cannot break inside: the cell split at spaces outside $...$."""
    return [r for r in re.split(r" +(?![^$]*\$(?:[^$]*\$[^$]*\$)*[^$]*$)", cell.strip()) if r]


def _run_width(run: str) -> float:
    """Formulas as mathtext sets them, text as upright math (letters and digits as themselves)."""
    width = 0.0
    for k, piece in enumerate(re.split(r"(?<!\\)\$", run)):
        if not piece:
            continue
        if k % 2:
            width += _width(piece)
        else:
            text = re.sub(r"\\[a-z]+\{\}|\\(.)", r"\1", piece)
            width += _width(r"\mathrm{" + re.sub(r"[^A-Za-z0-9.,;:()]", "x", text) + "}")
    return width


def test_every_table_fits_the_text_width_with_wrapping_columns(docs):
    """c_1's buffer table (its transmission buffer's record type) overflowed by 217 pt as l columns:
    now every column wraps (p), the columns with their separation fit the text width, and nothing a
    line cannot break is wider than its column."""
    tables = [t for name in ("a_1.tex", "a_2.tex") for t in _longtables((docs / name).read_text(encoding="utf-8"))]
    assert len(tables) > 10
    assert r"\begin{tabular}" not in (docs / "a_1.tex").read_text(encoding="utf-8")
    widest = 0.0
    for spec, rows in tables:
        columns = re.findall(r"(\w)\{([\d.]+)\\linewidth\}", spec)
        assert columns and all(kind == "p" for kind, _ in columns), spec
        assert spec.count("p{") == len(columns)  # no l, c or r column beside them
        widths = [float(w) * TEXT_WIDTH for _, w in columns]
        assert sum(widths) + 12.0 * len(widths) <= TEXT_WIDTH, spec  # \tabcolsep 6 pt each side
        for row in rows:
            cells = re.split(r"(?<!\\)&", row)
            assert len(cells) == len(widths), row
            for cell, w in zip(cells, widths):
                for run in _runs(cell):
                    widest = max(widest, _run_width(run))
                    assert _run_width(run) <= w + 0.5, (run, w)
    c1 = next(rows for _, rows in tables if any(r"{}^{T}_{x}c_{1,2}" in r for r in rows))
    assert any(r"\mathrm{record}" in r for r in c1) and widest > 100


def test_the_transmission_buffers_of_a_1_and_a_2_are_connected_when_both_are_read(docs):
    """spec-doc spec/ reads both agents: ^T_y c_{2,1} of a_2 feeds ^T_x c_{1,2} of a_1 (the link
    runtime/system.py's compose makes, cross-checked here), in the LaTeX, the HTML, both structure
    figures and their DOT."""
    from easpec.harness.loader import load_agent_module
    system = load_agent_module(ROOT / "spec").AGENT
    owner = {e.slot: (a.name, e) for a in system.members for e in a.elements}
    composed = {(owner[ln.producer][1].symbol, owner[ln.producer][1].buffers[ln.producer_buffer],
                 owner[ln.consumer][1].symbol, owner[ln.consumer][1].buffers[ln.consumer_buffer])
                for ln in system.links if owner[ln.producer][0] != owner[ln.consumer][0]}
    assert composed == {("c_2", "^T_y c_{2,1}", "c_1", "^T_x c_{1,2}")}
    for name in ("a_1.tex", "a_2.tex", "index.html"):
        assert "not connected" not in (docs / name).read_text(encoding="utf-8"), name
    a1 = (docs / "a_1.tex").read_text(encoding="utf-8")
    assert r"${}^{T}_{x}c_{1,2}$ & input from ${}^{T}_{y}c_{2,1}$ of $c_{2}$ in $a_{2}$ &" in a1
    assert r"${}^{T}_{y}c_{2,1}$ & output to ${}^{T}_{x}c_{1,2}$ of $c_{1}$ in $a_{1}$ &" in \
        (docs / "a_2.tex").read_text(encoding="utf-8")
    for agent, (producer, output, consumer, input_) in (("a_1", ("a_2", "^T_y c_{2,1}", "c_1", "^T_x c_{1,2}")),
                                                        ("a_2", ("c_2", "^T_y c_{2,1}", "a_1", "^T_x c_{1,2}"))):
        svg = docs / f"{agent}-structure.svg"
        root = ET.parse(svg).getroot()
        links = [g for g in root.iter(f"{SVG}g") if g.get("class") == "transmission"]
        assert len(links) == 1, agent
        peer_buffers = _nodes(svg, "peer-buffer")
        assert [t for _, t, _ in peer_buffers] == [output if agent == "a_1" else input_]
        ours = next(box for _, t, box in _nodes(svg, "buffer") if t in (output, input_))
        theirs = peer_buffers[0][2]
        ends = [tuple(map(float, p[1:].split())) for p in re.findall(r"[MC][^MC]*", links[0].find(f"{SVG}path").get("d"))]
        start, end = ends[0], ends[-1][-2:]
        # the line runs from the producer's buffer to the consumer's, from the lower edge of the peer's
        # buffer (the peer is drawn above) to the upper edge of ours, or back
        lower_edge_of_theirs, upper_edge_of_ours = theirs[1] + theirs[3], ours[1]
        if agent == "a_1":  # a_2 produces
            assert (abs(start[1] - lower_edge_of_theirs), abs(end[1] - upper_edge_of_ours)) < (0.01, 0.01)
        else:
            assert (abs(start[1] - upper_edge_of_ours), abs(end[1] - lower_edge_of_theirs)) < (0.01, 0.01)
        assert abs(start[0] - (theirs if agent == "a_1" else ours)[0] - (theirs if agent == "a_1" else ours)[2] / 2) < 0.01
        dot = (docs / f"{agent}-structure.dot").read_text(encoding="utf-8")
        if agent == "a_1":
            assert f'"{producer}: {output}" -> "{input_}";' in dot
        else:
            assert f'"{consumer}: {input_}" -> "{output}" [dir=back];' in dot


def test_a_transmission_to_an_agent_not_read_says_so():
    """spec/a1.spec alone: its transmission buffer leads to a_2, which is not among the specs read."""
    from easpec.docgen import content, latex, structure
    spec = read([SPEC]).specs[0]
    agent = spec.agents[0]
    assert [t.connected for t in agent.transmissions] == [False]
    tex = latex.agent_tex(spec, agent)
    assert r"${}^{T}_{x}c_{1,2}$ & input from ${}^{T}_{y}c_{2,1}$ of $c_{2}$ in $a_{2}$ (not among the specs read)" \
        in tex
    assert "not connected" not in tex
    assert not content.formulas(content.agent_blocks(spec, agent)) == []
    svg = structure.to_svg(agent)
    assert 'class="transmission"' not in svg and 'class="peer-agent"' not in svg


def test_the_task_is_drawn_as_a_state_machine(docs, checked):
    """track_ball: every state once (the initial one marked), every transition an arc from its source
    to its target labelled with its condition as a formula; in the LaTeX (PDF) and the HTML (SVG)."""
    from easpec.docgen import notation as nt
    task = next(t for a in checked[0].agents for e in a.elements for t in e.tasks)
    svg = docs / "a_1-c_1-track_ball.svg"
    root = ET.parse(svg).getroot()
    states = _nodes(svg, "state")
    assert sorted(t for _, t, _ in states) == sorted(task.states)
    groups = {g.find(f"{SVG}title").text: g for g in root.iter(f"{SVG}g") if g.get("class") == "state"}
    assert [n for n, g in groups.items() if g.get("data-initial") == "true"] == [task.initial]
    assert _overlapping([box for _, _, box in states]) is None
    transitions = [g for g in root.iter(f"{SVG}g") if g.get("class") == "transition"]
    assert [(g.get("data-source"), g.get("data-target")) for g in transitions] == \
        [(t.source, t.target) for t in task.transitions]
    spec = read([SPEC]).specs[0]
    c1 = spec.agents[0].element("c_1")
    doc_task = c1.tasks[0]
    labels = []
    for g, tr in zip(transitions, doc_task.transitions):
        tex = " ".join(m.get("data-tex") for m in g.iter(f"{SVG}g") if m.get("data-tex"))
        condition = tr.when if tr.when is not None else dict(next(b for b in c1.behaviours
                                                                  if b.name == tr.source).conditions)[tr.on]
        assert nt.escape_name(tr.on) in tex if tr.on else r"\mathrm{when}" in tex
        first = nt.pieces(condition)[0][0]  # the label is the condition, broken into lines
        assert first.strip() in tex, (first, tex)
        labels.append(tuple(float(g.find(f"{SVG}rect").get(k)) for k in ("x", "y", "width", "height")))
    assert _overlapping(labels + [box for _, _, box in states]) is None
    tex = (docs / "a_1.tex").read_text(encoding="utf-8")
    assert re.search(r"\\includegraphics\[[^]]*\]\{a_1-c_1-track_ball\.pdf\}", tex)
    assert '<img src="a_1-c_1-track_ball.svg"' in (docs / "index.html").read_text(encoding="utf-8")
    dot = (docs / "a_1-c_1-track_ball.dot").read_text(encoding="utf-8")
    for tr in task.transitions:
        assert f'"{tr.source}" -> "{tr.target}"' in dot


def test_final_states_and_loops_are_drawn():
    """A task with a final state (double border) and a transition back to its own state."""
    from easpec.docgen import document as doc
    from easpec.docgen import statemachine
    spec = read([SPEC]).specs[0]
    agent = spec.agents[0]
    c1 = agent.element("c_1")
    task = doc.Task("t", "position", (doc.Transition("position", "position", None, doc.Keyword("true")),
                                      doc.Transition("position", "pb_eol_sac", "terminal", None)), ("pb_eol_sac",))
    root = ET.fromstring(statemachine.to_svg(agent, c1, task))
    states = {g.find(f"{SVG}title").text: g for g in root.iter(f"{SVG}g") if g.get("class") == "state"}
    assert set(states) == {"position", "pb_eol_sac"}
    assert states["pb_eol_sac"].get("data-final") == "true" and len(states["pb_eol_sac"].findall(f"{SVG}rect")) == 2
    assert len(states["position"].findall(f"{SVG}rect")) == 1
    assert len([g for g in root.iter(f"{SVG}g") if g.get("class") == "transition"]) == 2
    assert "peripheries=2" in statemachine.to_dot(agent, c1, task)


def _cubic_points(d: str, steps: int = 12) -> list[tuple[float, float]]:
    """Points along an SVG path of M and C commands, as it is drawn."""
    numbers = [float(v) for v in re.findall(r"-?[\d.]+", d)]
    start, pieces = numbers[:2], numbers[2:]
    out = []
    for k in range(0, len(pieces), 6):
        (x0, y0), (x1, y1, x2, y2, x3, y3) = start, pieces[k:k + 6]
        for i in range(steps + 1):
            t = i / steps
            a, b, c, e = (1 - t) ** 3, 3 * (1 - t) ** 2 * t, 3 * (1 - t) * t ** 2, t ** 3
            out.append((a * x0 + b * x1 + c * x2 + e * x3, a * y0 + b * y1 + c * y2 + e * y3))
        start = [x3, y3]
    return out


def test_state_machine_lines_cross_no_state_and_no_label():
    """Many transitions over and under a row of four states, forward, back, over two gaps and a
    loop: no line runs through a state or another transition's label, no two labels overlap."""
    from easpec.docgen import document as doc
    from easpec.docgen import statemachine
    spec = read([SPEC]).specs[0]
    agent = spec.agents[0]
    c1 = agent.element("c_1")
    guard, T = c1.tasks[0].transitions[1].when, doc.Transition
    task = doc.Task("many", "position", (
        T("position", "pb_eol_sac", "terminal", None), T("pb_eol_sac", "pb_eol_eih", None, guard),
        T("pb_eol_eih", "pb_eol_sac", "error", None), T("position", "pb_eol_eih", None, guard),
        T("pb_eol_eih", "position", None, guard), T("pb_eol_sac", "pb_eol_sac", None, guard),
        T("pb_eol_eih", "pb_eol_eih_ff", None, guard)), ("pb_eol_eih_ff",))
    root = ET.fromstring(statemachine.to_svg(agent, c1, task))
    states = {g.find(f"{SVG}title").text: tuple(float(g.find(f"{SVG}rect").get(k)) for k in ("x", "y", "width", "height"))
              for g in root.iter(f"{SVG}g") if g.get("class") == "state"}
    arcs = []
    for g in (g for g in root.iter(f"{SVG}g") if g.get("class") == "transition"):
        label = tuple(float(g.find(f"{SVG}rect").get(k)) for k in ("x", "y", "width", "height"))
        arcs.append((g.get("data-source"), g.get("data-target"), _cubic_points(g.find(f"{SVG}path").get("d")), label))
    assert len(arcs) == 7 and _overlapping([label for *_, label in arcs] + list(states.values())) is None

    def inside(p, box, margin=0.5):
        return box[0] + margin < p[0] < box[0] + box[2] - margin and box[1] + margin < p[1] < box[1] + box[3] - margin
    for n, (source, target, points, _) in enumerate(arcs):
        for p in points:
            assert not any(inside(p, box) for name, box in states.items()), (source, target, p)
            assert not any(inside(p, label) for k, (*_, label) in enumerate(arcs) if k != n), (source, target, p)


def _pdf_pages(data: bytes) -> list[tuple[float, float]]:
    """Width and height of each page of a PDF, from its MediaBoxes."""
    assert data.startswith(b"%PDF-")
    boxes = re.findall(rb"/MediaBox\s*\[\s*([\d.]+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s*\]", data)
    return [(float(x1) - float(x0), float(y1) - float(y0)) for x0, y0, x1, y1 in boxes]


def test_the_latex_includes_its_figures_as_pdf_written_next_to_it(docs):
    """Every figure of the document is a PDF in the same folder, included with \\includegraphics at
    no more than the line width and a page's height; a figure of several pages page by page."""
    for name in ("a_1.tex", "a_2.tex"):
        tex = (docs / name).read_text(encoding="utf-8")
        included = re.findall(r"\\includegraphics\[([^]]*)\]\{([^}]+)\}", tex)
        figures = {f for _, f in included}
        assert len(figures) == (19 if name == "a_1.tex" else 7)  # structure, task, 17 functions; a_2: structure, 3 + 3
        for options, file in included:
            data = (docs / file).read_bytes()
            pages = _pdf_pages(data)
            page = int(re.search(r"page=(\d+)", options).group(1)) if "page=" in options else 1
            assert 1 <= page <= len(pages), (file, options)
            w, h = pages[page - 1]
            scale = float(re.search(r"width=([\d.]+)\\linewidth", options).group(1)) * TEXT_WIDTH / w
            assert scale <= 1.0 + 1e-3 and h * scale <= 0.8 * 550 + 1, (file, options, w, h)
        for file in figures:  # every page of a multi-page figure is included
            pages = len(_pdf_pages((docs / file).read_bytes()))
            assert sorted(int(p) for p in re.findall(r"page=(\d+)\]\{" + re.escape(file), tex)) == \
                (list(range(1, pages + 1)) if pages > 1 else []), file
    assert "Figure: \\texttt{a\\_1-structure.svg}" not in (docs / "a_1.tex").read_text(encoding="utf-8")


def test_pdf_figures_are_the_same_bytes_each_time():
    from easpec.docgen import pdf, structure
    agent = read([SPEC]).specs[0].agents[0]
    assert pdf.to_pdf(structure.draw(agent)) == pdf.to_pdf(structure.draw(agent))
    assert b"CreationDate" not in pdf.to_pdf(structure.draw(agent))


def _dot_attrs(text: str, name: str) -> list[str]:
    return re.findall(name + r'="((?:[^"\\]|\\.)*)"', text)


def test_dot_texlbl_is_latex_with_single_backslashes(docs):
    """dot2tex takes texlbl as it stands: \\\\cdot would print a line break and "cdot"."""
    texlbls = [t for dot in sorted(docs.glob("*.dot")) for t in _dot_attrs(dot.read_text(encoding="utf-8"), "texlbl")]
    assert len(texlbls) > 500
    assert any(r"\cdot" in t for t in texlbls) and any(r"\mathrm{aligned}" in t for t in texlbls)
    for t in texlbls:
        assert "\\\\" not in t, t
        assert t.startswith("$") and t.endswith("$")
        _MATH.parse(t, dpi=72)  # LaTeX that mathtext sets too
    # labels are spec text, which Graphviz reads with \l and \n as line breaks: doubled there
    labels = _dot_attrs((docs / "f_c_e_1_3.dot").read_text(encoding="utf-8"), "label")
    assert any("\\\\" in t for t in labels)


def _dot_structure(text: str):
    """Nodes with their attributes, edges (tail, head, attributes) and rank=same groups of our DOT."""
    nodes = dict(re.findall(r'^\s*("(?:[^"\\]|\\.)*") \[(.*)\];$', text, re.M))
    edges = re.findall(r'("(?:[^"\\]|\\.)*") -> ("(?:[^"\\]|\\.)*")(?: \[(.*?)\])?;', text)
    ranks = [re.findall(r'"(?:[^"\\]|\\.)*"', g) for g in re.findall(r"\{ rank=same; (.*?) \}", text)]
    return nodes, edges, ranks


def test_structure_dot_ranks_elements_by_kind(docs, checked):
    """The structure figure as Graphviz lays it out: control subsystem above the virtual elements
    above the real ones (a rank=same subgraph each), their buffers between them; every edge runs
    downwards (dir=back where data flows up), so dot needs to reverse none and no rank collapses."""
    for agent in (a for cs in checked for a in cs.agents):
        text = (docs / f"{agent.symbol.text()}-structure.dot").read_text(encoding="utf-8")
        nodes, edges, ranks = _dot_structure(text)
        assert "rankdir=TB" in text
        by_kind = {kind: {f'"element {e.symbol.text()}"' for e in agent.elements if e.kind.startswith(kind)}
                   for kind in ("control", "virtual", "real")}
        for members in by_kind.values():  # each kind of element is one rank, of elements of that kind only
            assert any(members <= set(r) and {m for m in r if m.startswith('"element ')} == members for r in ranks)
        group = {m: k for k, r in enumerate(ranks) for m in r}
        level: dict[str, int] = {}  # the rank dot gives each group: the longest path over the edges
        for _ in range(len(nodes)):
            for tail, head, _ in edges:
                if tail in group and head in group:
                    level[group[head]] = max(level.get(group[head], 0), level.get(group[tail], 0) + 1)
        for tail, head, _ in edges:  # all downwards: a cycle would have grown the levels without end
            assert level.get(group[head], 0) > level.get(group[tail], 0), (tail, head)
        rank_of = {kind: {level.get(group[m], 0) for m in members} for kind, members in by_kind.items() if members}
        assert max(rank_of["control"]) < min(rank_of["virtual"])
        assert max(rank_of["virtual"]) < min(rank_of["real"])
        for e in agent.elements:  # every buffer a node, inside its element's cluster
            for b in e.inputs + e.outputs:
                assert f'"{b.symbol.text().replace(chr(92), chr(92) * 2)}"' in nodes


def test_html_has_an_anchor_for_every_function_behaviour_and_task(docs, checked):
    html = (docs / "index.html").read_text(encoding="utf-8")
    ids = re.findall(r' id="([^"]+)"', html)
    assert len(ids) == len(set(ids))
    for _, f in _definitions(checked):
        assert _stem(f.symbol) in ids, f.symbol
    for agent in (a for cs in checked for a in cs.agents):
        for el in agent.elements:
            for b in el.behaviours:
                assert f"behaviour-{agent.symbol.text()}-{_stem(el.symbol)}-{b.name}" in ids
            for t in el.tasks:
                assert f"task-{agent.symbol.text()}-{_stem(el.symbol)}-{t.name}" in ids
    links = re.findall(r'<a href="#([^"]+)"', html)
    assert links and set(links) <= set(ids)
    assert "#f_c_e_1_3" in {f"#{x}" for x in links}  # pb_eol_eih's functions link to their sections


def test_html_math_is_at_text_size(docs):
    """Inline formulas are sized in em: the size of the text around them (body, heading, caption)."""
    html = (docs / "index.html").read_text(encoding="utf-8")
    svgs = re.findall(r'<svg class="math"[^>]*>', html)
    assert len(svgs) > 900
    for tag in svgs:
        for attr in ("width", "height"):
            assert re.search(attr + r'="[\d.]+em"', tag), tag
        assert re.search(r'vertical-align:-[\d.]+em', tag), tag
    # 12 pt mathtext = 1 em: a lowercase symbol is about an x-height tall
    x = re.search(r'<svg class="math" role="img" aria-label="a" width="([\d.]+)em" height="([\d.]+)em"', html)
    assert x and 0.5 < float(x.group(2)) < 1.0


def test_the_predictive_servos_figures_are_banded_with_named_values_as_nodes(docs, checked):
    """^{c,c}f_{1,6} (the EIH filter and radius estimate: 81 wires) is drawn one band per statement:
    no wire between bands, a named value read by a statement is a node of its band, and each input
    of a block with three or more names the operation's parameter it feeds."""
    params = {o.name: [p for p, _ in o.params] for cs in checked for o in cs.operations}
    slots = {o.slot: o.name for cs in checked for o in cs.operations}
    banded = []
    for _, f in _definitions(checked):
        svg = docs / f"{_stem(f.symbol)}.svg"
        root = ET.parse(svg).getroot()
        groups = [g for g in root.iter(f"{SVG}g") if g.get("class", "").startswith("node ")]
        if not any(g.get("data-band") for g in groups):
            continue
        banded.append(f.symbol.text())
        bands = {int(g.get("data-band")) for g in groups}
        assert bands == set(range(len(f.statements)))
        ids = {g.get("data-band"): [] for g in groups}
        for g in groups:
            ids[g.get("data-band")].append((g.get("data-kind"), g.find(f"{SVG}title").text))
        named = {s.slot: s.symbol for s in f.statements if s.kind == "local"}
        for n, s in enumerate(f.statements):  # what it computes, and the named values it reads as nodes
            kinds = ids[str(n)]
            assert sum(k in ("value", "output", "memory-out") for k, _ in kinds) == 1
            assert sorted(t for k, t in kinds if k == "value-ref") == sorted({named[v] for v in _locals_read(s.value)})
        ports = [g for g in root.iter(f"{SVG}g") if g.get("class") == "port"]
        by_block: dict[str, Counter] = {}
        for g in ports:
            by_block.setdefault(g.get("data-block"), Counter())[g.get("data-parameter")] += 1
        calls = Counter(o for s in f.statements for o in _calls(s.value, slots) if len(params[o]) >= 3)
        assert set(by_block) == set(calls)
        for op, count in calls.items():
            assert by_block[op] == Counter({p: count for p in params[op]}), op
        # the DOT: no node feeds more than 3 wires (the wired figure had a field feeding 7)
        _, edges, _ = _dot_structure((docs / f"{_stem(f.symbol)}.dot").read_text(encoding="utf-8"))
        assert max(Counter(t for t, _, _ in edges).values()) <= 3
        pages = _pdf_pages((docs / f"{_stem(f.symbol)}.pdf").read_bytes())
        assert len(pages) > 1 and all(h <= 0.8 * 550 * max(1.0, w / TEXT_WIDTH) + 150 for w, h in pages)
    assert sorted(banded) == ["^{c,c}f_{1,6}"]  # (^{c,c}f_{1,5}: 58 wires since its filter is one call)


def _locals_read(ir):
    if isinstance(ir, model.Ref) and ir.space == "local":
        yield ir.slot
    for c in getattr(ir, "args", ()) + getattr(ir, "items", ()):
        yield from _locals_read(c)
    for name in ("obj", "value", "default"):
        if hasattr(ir, name) and not isinstance(getattr(ir, name), str):
            yield from _locals_read(getattr(ir, name))


def _calls(ir, slots):
    """The operations an IR expression calls, by name (not those of a value read from the function
    that writes it: its figure shows that value as one node)."""
    if isinstance(ir, model.Written):
        return
    if isinstance(ir, model.Op) and ir.function in slots:
        yield slots[ir.function]
    for c in getattr(ir, "args", ()) + getattr(ir, "items", ()):
        yield from _calls(c, slots)
    for name in ("obj", "value", "default"):
        if hasattr(ir, name) and not isinstance(getattr(ir, name), str):
            yield from _calls(getattr(ir, name), slots)


def test_docgen_functions_stay_small():
    """No function of docgen above radon's complexity 30 (as tests/test_complexity.py for the glue)."""
    from radon.complexity import cc_visit
    from radon.visitors import Function
    blocks = [(path.name, b) for path in sorted((ROOT / "docgen").glob("*.py")) if path.name != "pygments_lexer.py"
              for b in cc_visit(path.read_text(encoding="utf-8")) if isinstance(b, Function)]
    assert len(blocks) > 100
    over = [f"{name}:{b.lineno} {b.fullname} ({b.complexity})" for name, b in blocks if b.complexity > 30]
    assert not over, over


def test_docs_documents_md_counts_what_spec_doc_writes(docs, checked):
    """docs/documents.md's numbers are those of the documents (no "ten figures" where there are 17)."""
    from easpec.docgen import dataflow
    text = re.sub(r"\s+", " ", (ROOT / "docs" / "documents.md").read_text(encoding="utf-8"))
    a1 = [f for el, f in _definitions(checked[:1])]
    assert f"{len(a1)} for $a_1$" in text
    assert f"more than {dataflow.BANDED_EDGES} wires" in text
    spec = read([SPEC]).specs[0]
    c1 = spec.agents[0].element("c_1")
    wires = [len(dataflow.build(f, c1).edges) for f in c1.functions if f.sym.spec in ("^{c,c}f_{1,5}", "^{c,c}f_{1,6}")]
    assert wires[0] <= dataflow.BANDED_EDGES < wires[1]
    assert f"{wires[1]} wires) is drawn one band per statement" in text and f"{wires[0]} wires, is drawn wired" in text
    for name in re.findall(r"`([\w-]+\.(?:svg|tex))`", text):  # the files it names are written
        assert (docs / name).exists(), name


def test_a_conditional_is_written_as_the_spec_says_it(tmp_path):
    """``if c then a else b`` in the document: bold keywords, bracketed inside another operator,
    and a formula mathtext renders."""
    from easpec.docgen.notation import expr_tex

    spec = tmp_path / "conditional.spec"
    spec.write_text("""agent a_1 {
  control subsystem c_1 {
    period 2 ms
    memory ^c c_1 { n : int = 0  s : real = 1 }
    function ^{c,c}f_{1,1} {
      ^c c_1^{i+1}.s = 2 * (if ^c c_1^i.n > 0 then ^c c_1^i.s / ^c c_1^i.n else ^c c_1^i.s)
    }
    behaviour b { ^{c,c}f_{1,1} }
  }
}
""")
    [statement] = read([spec]).specs[0].agents[0].element("c_1").functions[0].statements
    tex = expr_tex(statement.value)
    assert tex == (r"2 \cdot (\mathbf{if}\ {}^{c}c_{1}^{i}.n > 0\ \mathbf{then}\ {}^{c}c_{1}^{i}.s / {}^{c}c_{1}^{i}.n"
                   r"\ \mathbf{else}\ {}^{c}c_{1}^{i}.s)")
    MathTextParser("agg").parse(f"${tex}$")


def test_the_operations_written_in_c_1_are_written_out_once_and_called_as_written(docs):
    """Their definitions in c_1's section; the functions' equations call them as the spec does,
    while their figures draw the calls expanded (test_fig_11_has_the_paper_s_inputs_and_blocks)."""
    tex = (docs / "a_1.tex").read_text(encoding="utf-8")
    definition = r"\mathrm{increment}({}^{E}T_{d,p}, \lambda) &= \mathrm{realisable\_increment}("
    assert tex.count(definition) == 1
    assert tex.count(r"\mathrm{realisable\_increment}(") == 1  # said once: the functions call increment
    assert tex.count(r"{}^{e}_{y}c_{1,1}^{i+1} &= \mathrm{predictive\_increment}()") == 2
    assert tex.index("Operations written in $c_{1}$") < tex.index(definition)
