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

from easpec.compiler import model
from easpec.compiler.driver import compile_paths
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
    expected = {"a_1.tex", "a_1-structure.svg", "a_1-structure.dot", "a_2.tex", "a_2-structure.svg",
                "a_2-structure.dot", "index.html"}
    expected |= {f"{_stem(f.symbol)}.{ext}" for _, f in functions for ext in ("svg", "dot")}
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
    tex = (docs / "a_1.tex").read_text(encoding="utf-8")
    assert set(re.findall(r"\\usepackage\{(\w+)\}", tex)) <= {"amsmath", "amssymb"}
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


def _memory_reads(ir, out: set[str]) -> None:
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


def test_each_function_diagram_shows_its_buffers_memory_and_blocks(docs, checked):
    for el, f in _definitions(checked):
        nodes = _nodes(docs / f"{_stem(f.symbol)}.svg")
        titles = {kind: [t for k, t in ((k, t) for k, t, _ in nodes) if k == kind] for kind in
                  ("input", "memory", "operation", "output", "memory-out", "value")}
        inputs = {b.slot: b.symbol.text() for b in el.inputs}
        assert sorted(titles["input"]) == sorted(inputs[s] for s in f.reads), f.symbol
        memory = {m.slot: m.name for m in el.memory}
        reads: set[str] = set()
        for s in f.statements:
            _memory_reads(s.value, reads)
        assert sorted(t.rsplit(".", 1)[-1] for t in titles["memory"]) == sorted(memory[s] for s in reads)
        expected: Counter = Counter()
        for s in f.statements:
            _blocks(s.value, checked, expected)
        assert Counter(titles["operation"]) == expected, f.symbol
        outputs = {b.slot: b.symbol.text() for b in el.outputs}
        assert sorted(titles["output"]) == sorted(outputs[s] for k, s in f.writes if k == "output")
        assert sorted(t.rsplit(".", 1)[-1] for t in titles["memory-out"]) == \
            sorted(memory[s] for k, s in f.writes if k == "memory")
        assert len(titles["value"]) == sum(1 for s in f.statements if s.kind == "local")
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
    assert len(re.findall(r"<img src=", html)) == 25  # two structure figures and 23 functions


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
    fig6 = spec.agents[0].element("e_{1,1}").functions[1]
    assert symbol_tex(fig6.statements[2].target) == r"\Theta_{d'}"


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
