"""Properties of the frame algebra of positions and free vectors (issue 12, item 1).

Checker: for random frame labels, ``P[A <- B] - P[A <- C]`` is a ``V[A]``; a point moved by a
``V[A]`` stays in ``A`` under a frame its use names; ``T[A <- B] * V[B]`` is a ``V[A]`` along any
chain of transformations; random well-framed expressions check with no error, and the same
expression written to a vector of another frame, or with one operand's frame changed, is a
``[frame]`` error. Runtime: the generated code computes the algebra's identities
(``T (p - q) = T p - T q``, ``T (p + v k) = T p + (T v) k``, norms and dot products invariant
under rotation) for random poses and points.
"""
from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.compiler.check import check_spec
from easpec.compiler.diagnostics import DiagnosticSink
from easpec.compiler.driver import compile_sources
from easpec.compiler.parser import parse_source
from easpec.compiler.source import SourceFile
from easpec.runtime.agent import StepContext
from easpec.runtime.value_types import BufferTypeError, FreeVectorType
from easpec.runtime.values import Record
from easpec.testing import strategies as rst

FRAMES = ["0", "E_c", "E_d", "E_{d'}", "C", "O_c", "O_p", "W", "B_p"]
frames = st.sampled_from(FRAMES)

PRELUDE = """
library geometry = easpec.runtime.ops.geometry
operation pose(x: real, y: real, z: real, roll: real, pitch: real, yaw: real) -> T[?a <- ?b] = geometry.pose
operation dot(a: V[?f], b: V[?f]) -> real = geometry.dot
operation norm(v: V[?f]) -> real = geometry.norm
"""


def spec(fields: dict[str, str], body: list[str]) -> str:
    """A control subsystem whose memory holds ``fields`` (name -> type) and whose one function
    runs ``body``; a field is read as ``^c c_1^i.name``."""
    decls = []
    for name, t in fields.items():
        if t.startswith("T["):
            value = "pose(0, 0, 0, 0, 0, 0)"
        elif t.startswith("P["):
            value = t + "(1, 2, 3)"
        elif t.startswith("V["):
            value = t + "(0, 0, 1)"
        else:
            value = "1"
        decls.append(f"      {name} : {t} = {value}")
    return PRELUDE + """
agent a_1 {
  control subsystem c_1 {
    period 2 ms
    memory ^c c_1 {
""" + "\n".join(decls) + """
    }
    function ^{c,c}f_{1,1} {
""" + "\n".join("      " + line for line in body) + """
    }
    behaviour b { ^{c,c}f_{1,1} }
  }
}
"""


def errors(text: str) -> list:
    sink = DiagnosticSink()
    tree = parse_source(SourceFile("v.spec", text), sink)
    assert tree is not None, sink.items
    check_spec(tree, sink)
    return [d for d in sink.items if d.severity.value == "error"]


def m(name: str) -> str:
    return f"^c c_1^i.{name}"


def other(frame: str):
    """A frame that is not ``frame``, nor its previous or current (by the i -> i+1 rule a value in
    O_c at i may be stored in a field of O_p)."""
    def previous(f: str) -> str:
        return f[:-2] + "_p" if f.endswith("_c") else f

    return st.sampled_from([f for f in FRAMES if f != frame and previous(f) != frame and previous(frame) != f])


# ---- the checker ----
@settings(max_examples=60, deadline=None)
@given(frames, frames, frames, st.data())
def test_the_difference_of_two_points_is_a_vector_of_their_reference(a, b, c, data):
    fields = {"p": f"P[{a} <- {b}]", "q": f"P[{a} <- {c}]", "out": f"V[{a}]"}
    assert errors(spec(fields, [f"^c c_1^{{i+1}}.out = {m('p')} - {m('q')}"])) == []
    x = data.draw(other(a))
    fields["out"] = f"V[{x}]"
    errs = errors(spec(fields, [f"^c c_1^{{i+1}}.out = {m('p')} - {m('q')}"]))
    assert errs and all(e.code == "frame" for e in errs), errs


@settings(max_examples=60, deadline=None)
@given(frames, frames, frames, st.data())
def test_points_of_different_references_do_not_subtract(a, b, c, data):
    d = data.draw(other(a))
    fields = {"p": f"P[{a} <- {b}]", "q": f"P[{d} <- {c}]"}
    errs = errors(spec(fields, [f"v = {m('p')} - {m('q')}", f"^c c_1^{{i+1}}.p = {m('p')} + v"]))
    assert errs and all(e.code == "frame" for e in errs), errs
    assert "different frames" in errs[0].message


@settings(max_examples=60, deadline=None)
@given(frames, frames, frames, st.data())
def test_a_moved_point_keeps_its_reference_under_the_frame_its_use_names(a, b, named, data):
    fields = {"p": f"P[{a} <- {b}]", "v": f"V[{a}]", "k": "real", "out": f"P[{a} <- {named}]"}
    body = [f"^c c_1^{{i+1}}.out = {m('p')} + {m('v')} * {m('k')} - {m('v')} / 2"]
    assert errors(spec(fields, body)) == []
    x = data.draw(other(a))
    fields["v"] = f"V[{x}]"
    errs = errors(spec(fields, body))
    assert errs and all(e.code == "frame" for e in errs), errs


chains = st.lists(frames, min_size=2, max_size=6, unique=True)


@settings(max_examples=60, deadline=None)
@given(chains, st.data())
def test_rotations_carry_a_vector_along_a_chain_of_frames(chain, data):
    """``T[F0 <- F1] * ... * T[Fn-1 <- Fn] * V[Fn] : V[F0]``; one broken link is a [frame] error."""
    n = len(chain) - 1
    fields = {f"t{k}": f"T[{chain[k]} <- {chain[k + 1]}]" for k in range(n)}
    fields["v"] = f"V[{chain[-1]}]"
    fields["out"] = f"V[{chain[0]}]"
    product = " * ".join(m(f"t{k}") for k in range(n)) + " * " + m("v")
    body = [f"^c c_1^{{i+1}}.out = {product}"]
    assert errors(spec(fields, body)) == []
    k = data.draw(st.integers(0, n - 1))
    wrong = data.draw(st.sampled_from([f for f in FRAMES if f not in chain]))
    broken = dict(fields)
    if k == n - 1:
        broken["v"] = f"V[{wrong}]"
    else:
        broken[f"t{k}"] = f"T[{chain[k]} <- {wrong}]"
    errs = errors(spec(broken, body))
    assert errs and all(e.code == "frame" for e in errs), errs


@st.composite
def vector_expressions(draw, frame: str, depth: int = 3, counter=None) -> tuple[str, dict[str, str]]:
    """A random well-framed expression of type V[frame], and the memory fields it reads."""
    counter = counter if counter is not None else itertools.count()
    choices = ["field", "literal"] if depth == 0 else \
        ["field", "literal", "difference", "sum", "scaled", "divided", "rotated", "negated", "moved"]
    kind = draw(st.sampled_from(choices))
    fields: dict[str, str] = {}

    def field(t: str) -> str:
        name = f"f{next(counter)}"
        fields[name] = t
        return m(name)

    def sub(f: str) -> str:
        text, more = draw(vector_expressions(f, depth - 1, counter))
        fields.update(more)
        return text

    if kind == "field":
        return field(f"V[{frame}]"), fields
    if kind == "literal":
        return f"V[{frame}](0.5, -1, 2)", fields
    if kind == "difference":
        return f"({field(f'P[{frame} <- {draw(frames)}]')} - {field(f'P[{frame} <- {draw(frames)}]')})", fields
    if kind == "sum":
        return f"({sub(frame)} + {sub(frame)})", fields
    if kind == "scaled":
        return f"({sub(frame)} * 2.5)", fields
    if kind == "divided":
        return f"({sub(frame)} / 4)", fields
    if kind == "negated":
        return f"(-{sub(frame)})", fields
    if kind == "moved":  # (p + v) - p: a moved point minus a point of the same reference
        p = field(f"P[{frame} <- {draw(frames)}]")
        return f"(({p} + {sub(frame)}) - {field(f'P[{frame} <- {draw(frames)}]')})", fields
    inner = draw(frames)
    return f"({field(f'T[{frame} <- {inner}]')} * {sub(inner)})", fields


@settings(max_examples=80, deadline=None)
@given(frames, st.data())
def test_random_well_framed_expressions_check_and_misframed_ones_do_not(frame, data):
    text, fields = data.draw(vector_expressions(frame))
    fields["out"] = f"V[{frame}]"
    body = [f"^c c_1^{{i+1}}.out = {text}"]
    assert errors(spec(fields, body)) == [], text
    # written to a vector of another frame
    wrong = dict(fields, out=f"V[{data.draw(other(frame))}]")
    errs = errors(spec(wrong, body))
    assert errs and all(e.code == "frame" for e in errs), (text, errs)
    # one operand's frame changed: a frame variable never binds to two frames, so this is an error
    # unless the changed field's frame occurs nowhere else (then the expression is still well framed)
    names = sorted(k for k in fields if k != "out")
    if not names:
        return
    name = data.draw(st.sampled_from(names))
    t = fields[name]
    changed = dict(fields)
    if t.startswith("V["):
        changed[name] = f"V[{data.draw(other(t[2:-1]))}]"
        errs = errors(spec(changed, body))
        assert errs and all(e.code == "frame" for e in errs), (text, changed[name], errs)


# ---- the runtime, through the generated code ----
IDENTITIES = spec(
    {"t": "T[A <- B]", "u": "T[B <- C]", "p": "P[B <- X]", "q": "P[B <- Y]", "v": "V[B]", "w": "V[C]",
     "k": "real", "d1": "V[A]", "d2": "V[A]", "m1": "P[A <- Z]", "m2": "P[A <- Z]", "r1": "V[A]", "r2": "V[A]",
     "n1": "real", "n2": "real", "s1": "real", "s2": "real", "x": "real[B]"},
    ["^c c_1^{i+1}.d1 = ^c c_1^i.t * (^c c_1^i.p - ^c c_1^i.q)",
     "^c c_1^{i+1}.d2 = ^c c_1^i.t * ^c c_1^i.p - ^c c_1^i.t * ^c c_1^i.q",
     "^c c_1^{i+1}.m1 = ^c c_1^i.t * (^c c_1^i.p + ^c c_1^i.v * ^c c_1^i.k)",
     "^c c_1^{i+1}.m2 = ^c c_1^i.t * ^c c_1^i.p + (^c c_1^i.t * ^c c_1^i.v) * ^c c_1^i.k",
     "^c c_1^{i+1}.r1 = (^c c_1^i.t * ^c c_1^i.u) * ^c c_1^i.w",
     "^c c_1^{i+1}.r2 = ^c c_1^i.t * (^c c_1^i.u * ^c c_1^i.w)",
     "^c c_1^{i+1}.n1 = norm(^c c_1^i.t * ^c c_1^i.v)",
     "^c c_1^{i+1}.n2 = norm(^c c_1^i.v)",
     "^c c_1^{i+1}.s1 = dot(^c c_1^i.t * ^c c_1^i.v, ^c c_1^i.t * (^c c_1^i.p - ^c c_1^i.q))",
     "^c c_1^{i+1}.s2 = dot(^c c_1^i.v, ^c c_1^i.p - ^c c_1^i.q)",
     "^c c_1^{i+1}.x = (^c c_1^i.p - ^c c_1^i.q).x + (-^c c_1^i.v).z"])  # components: real[B]


def _step():
    result = compile_sources([SourceFile("identities.spec", IDENTITIES)])
    assert result.ok, result.diagnostics
    namespace: dict = {}
    exec(compile(result.modules["a_1.py"], "<identities>", "exec"), namespace)
    definition = namespace["AGENT"].element("c_1").definition
    slot = next(iter(definition.functions))
    return definition, getattr(definition, slot)


DEFINITION, STEP = _step()
points = rst.positions(2.0)


@settings(max_examples=100, deadline=None)
@given(rst.transforms(2.0), rst.transforms(2.0), points, points, points, points, st.floats(-3, 3))
def test_the_generated_code_computes_the_algebra(t, u, p, q, v, w, k):
    memory: dict = {name: None for name in DEFINITION.memory}
    memory.update(t=t, u=u, p=p, q=q, v=v, w=w, k=k)
    _, mem = STEP(Record({}), Record(memory), StepContext(0.002))
    for name in ("d1", "d2", "m1", "m2", "r1", "r2"):
        DEFINITION.memory[name].check(mem[name], name)  # float64 (3,): debug mode accepts them
    np.testing.assert_allclose(mem["d1"], mem["d2"], atol=1e-9)
    np.testing.assert_allclose(mem["m1"], mem["m2"], atol=1e-9)
    np.testing.assert_allclose(mem["r1"], mem["r2"], atol=1e-9)
    assert abs(mem["n1"] - mem["n2"]) < 1e-9
    assert abs(mem["s1"] - mem["s2"]) < 1e-8
    assert mem["x"] == (p - q)[0] - v[2]
    np.testing.assert_allclose(mem["d1"], t[:3, :3] @ (p - q), atol=1e-12)  # rotated, not translated


def test_debug_mode_checks_a_free_vector_like_a_position():
    t = FreeVectorType("0")
    t.check(np.zeros(3), "v")
    for bad in (np.zeros(4), np.zeros(3, dtype=np.float32), [0.0, 0.0, 0.0]):
        try:
            t.check(bad, "v")
        except BufferTypeError as exc:
            assert "free vector" in str(exc)
        else:
            raise AssertionError(f"{bad!r} passed as a V[0]")
