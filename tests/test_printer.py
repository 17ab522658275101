"""Property: printing an AST and parsing the text again gives the same AST."""
from __future__ import annotations

from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st
from test_parser import parse_text

from easpec.compiler import syntax
from easpec.compiler.printer import print_spec
from easpec.compiler.symbols import Symbol

KEYWORDS = {"none", "true", "false", "period", "agent", "type", "library", "constant", "operation",
            "function", "memory", "input", "output", "behaviour", "init", "like", "device", "real",
            "virtual", "control", "subsystem", "effector", "receptor", "optional", "trajectory",
            "record", "opaque", "T", "P", "V", "unchecked"}

letters = st.sampled_from(list("abcdefgxyzEeOCRrTPm") + ["Θ", "λ", "gain", "hsv"])
index = st.sampled_from(["1", "2", "c", "d", "d'", "p", "0", "E", "O"])
frames = st.sampled_from(["0", "C", "E_c", "E_{d'}", "O_p", "?a"])


@st.composite
def symbols(draw) -> Symbol:
    main = draw(letters)
    left_sup = tuple(draw(st.lists(index, max_size=2)))
    left_sub = tuple(draw(st.lists(st.sampled_from(["x", "y", "E", "O", "C"]), max_size=1)))
    right_sub = tuple(draw(st.lists(index, max_size=3)))
    sym = Symbol(main, left_sup, left_sub, right_sub)
    if sym.text() in KEYWORDS:
        sym = Symbol("v" + main, left_sup, left_sub, right_sub)
    return sym


def sym_node(s: Symbol) -> syntax.Sym:
    return syntax.Sym(s.text(), s)


names = symbols().map(lambda s: syntax.Name(sym_node(s), None))
instants = st.builds(lambda s, i: syntax.Name(sym_node(s), i), symbols(), st.sampled_from(["i", "i+1"]))
numbers = st.one_of(st.integers(0, 10**6).map(str),
                    st.floats(0, 1e6, allow_nan=False).map(lambda f: repr(float(f))).filter(
                        lambda t: "e" not in t or "e-" in t or "e+" in t))
atoms = st.one_of(names, instants, numbers.map(syntax.Number),
                  st.text(alphabet="abc xyz_-", max_size=8).map(syntax.String),
                  st.sampled_from(["none", "true", "false", "period"]).map(syntax.Constant))


def compound(children):
    return st.one_of(
        st.builds(syntax.Binary, st.sampled_from(["*", "/", "+", "-", "??", "and", "or", "<", "<=", ">", ">=",
                                                  "==", "!="]), children, children),
        st.builds(syntax.Not, children),
        st.builds(syntax.IsNone, children, st.booleans()),
        st.builds(syntax.Conditional, children, children, children),
        st.builds(syntax.Neg, children),
        st.builds(syntax.Inverse, children),
        st.builds(syntax.Member, children, symbols().map(sym_node)),
        st.builds(syntax.Call, st.sampled_from(["f", "pose", "motors_to_joints"]).map(
            lambda n: sym_node(Symbol(n.split("_")[0], (), (), ("_".join(n.split("_")[1:]),) if "_" in n else ()))),
            st.lists(children, max_size=3).map(tuple)),
        st.builds(syntax.ListExpr, st.lists(children, min_size=1, max_size=3).map(tuple)),
        st.builds(lambda kind, ref, frm, args: syntax.FrameLiteral(
            sym_node(Symbol(kind, (), (), ())), syntax.FrameRef(ref), syntax.FrameRef(frm) if frm else None, args),
            st.sampled_from(["P", "V"]), frames, st.one_of(st.none(), frames),
            st.lists(children, max_size=3).map(tuple)),
    )


exprs = st.recursive(atoms, compound, max_leaves=12)
types = st.one_of(
    st.builds(lambda a, b: syntax.PositionType(syntax.FrameRef(a), syntax.FrameRef(b)), frames, frames),
    st.builds(lambda a: syntax.FreeVectorType(syntax.FrameRef(a)), frames),
    st.builds(lambda a, b: syntax.TransformType(syntax.FrameRef(a), syntax.FrameRef(b)), frames, frames))


def wrap(statements: tuple[syntax.Statement, ...]) -> syntax.Spec:
    fn = syntax.FunctionDecl(sym_node(Symbol("f", ("c", "e"), (), ("1", "1"))), statements)
    el = syntax.ElementDecl("control_subsystem", sym_node(Symbol("c", (), (), ("1",))), None,
                         (syntax.PeriodDecl("2", "ms"), fn))
    return syntax.Spec("t.spec", (syntax.AgentDecl(sym_node(Symbol("a", (), (), ("1",))), (el,)),))


statements = st.builds(
    lambda s, instant, field, annotation, value: syntax.Statement(
        syntax.Target(sym_node(s), instant, sym_node(field) if field else None), annotation, value),
    symbols(), st.sampled_from([None, "i+1"]), st.one_of(st.none(), symbols()), st.one_of(st.none(), types), exprs)


@settings(max_examples=300, deadline=None)
@given(st.lists(statements, min_size=1, max_size=4).map(tuple))
def test_print_then_parse_is_identity(body):
    spec = wrap(body)
    text = print_spec(spec)
    parsed, sink = parse_text(text)
    assert not sink.items, (text, sink.items)
    assert parsed == spec, text


def test_the_papers_spec_round_trips():
    text = (ROOT / "spec" / "a1.spec").read_text(encoding="utf-8")
    tree, sink = parse_text(text)
    printed = print_spec(tree)
    again, sink2 = parse_text(printed)
    assert not sink.items and not sink2.items
    assert again == tree
    assert print_spec(again) == printed
