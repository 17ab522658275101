"""Property: compositions of transformations type-check exactly when their frames chain.

For random chains of frames F0 <- F1 <- ... <- Fn stored in memory (some stored inverted and
used with ^{-1}), ``T[F0 <- Fn] = product`` type-checks; breaking one link, or dropping one
needed inversion, is rejected with a [frame] error naming both frames.
"""
from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.compiler.check import check_spec
from easpec.compiler.diagnostics import DiagnosticSink
from easpec.compiler.parser import parse_source
from easpec.compiler.source import SourceFile

FRAMES = ["0", "E_c", "E_d", "E_{d'}", "C", "O_c", "O_d", "W", "B_p"]


def spec_for(chain: list[str], inverted: list[bool], broken: int | None = None, drop_inverse: int | None = None):
    fields, factors = [], []
    for k in range(len(chain) - 1):
        a, b = chain[k], chain[k + 1]
        if broken == k:
            a = next(f for f in FRAMES if f not in (a, chain[k - 1] if k else a, b))
        if inverted[k]:
            fields.append(f"t{k} : T[{b} <- {a}] = identity()")
            factors.append(f"^c c_1^i.t{k}" + ("" if drop_inverse == k else "^{-1}"))
        else:
            fields.append(f"t{k} : T[{a} <- {b}] = identity()")
            factors.append(f"^c c_1^i.t{k}")
    fields.append(f"out : T[{chain[0]} <- {chain[-1]}] = identity()")
    return f"""
library testing = operations_for_tests
operation identity() -> T[?a <- ?b] = testing.identity
agent a_1 {{
  control subsystem c_1 {{
    period 2 ms
    memory ^c c_1 {{ {' '.join(fields)} }}
    function ^{{c,c}}f_{{1,1}} {{ ^c c_1^{{i+1}}.out = {' * '.join(factors)} }}
    behaviour b {{ ^{{c,c}}f_{{1,1}} }}
  }}
}}
"""


def errors(text: str) -> list:
    sink = DiagnosticSink()
    tree = parse_source(SourceFile("f.spec", text), sink)
    assert tree is not None, sink.items
    check_spec(tree, sink)
    return [d for d in sink.items if d.severity.value == "error"]


chains = st.lists(st.sampled_from(FRAMES), min_size=2, max_size=7, unique=True)


@settings(max_examples=150, deadline=None)
@given(chains, st.data())
def test_well_framed_compositions_type_check(chain, data):
    inverted = data.draw(st.lists(st.booleans(), min_size=len(chain) - 1, max_size=len(chain) - 1))
    assert errors(spec_for(chain, inverted)) == []


@settings(max_examples=150, deadline=None)
@given(chains.filter(lambda c: len(c) >= 3), st.data())
def test_mis_framed_compositions_are_rejected(chain, data):
    n = len(chain) - 1
    inverted = data.draw(st.lists(st.booleans(), min_size=n, max_size=n))
    k = data.draw(st.integers(0, n - 1))
    if data.draw(st.booleans()) and inverted[k]:
        text = spec_for(chain, inverted, drop_inverse=k)
    else:
        text = spec_for(chain, inverted, broken=k)
    errs = errors(text)
    assert errs, text
    assert all(e.code == "frame" for e in errs), errs
    assert "differ" in errs[0].message or "<-" in errs[0].message


def test_frame_error_names_both_frames():
    errs = errors(spec_for(["0", "C", "O_c"], [False, False], broken=1))
    (e,) = errs
    assert e.code == "frame" and "C" in e.message and "inner frames" in e.message


def test_wrong_direction_gets_an_inversion_hint():
    text = spec_for(["0", "C"], [False]).replace("out : T[0 <- C]", "out : T[C <- 0]")
    (e,) = errors(text)
    assert e.code == "frame" and "wrong direction" in e.hint


# ---- components keep their frame (issue 24) ----
def component_spec(terms: list[tuple[str, str]], ops: list[str], scaled: str) -> str:
    """``V[scaled](1, 0, 0) * (t0 op t1 op ...)``: each term a component of a point in a frame, or a
    number (frame "")."""
    frames = sorted({f for f, _ in terms if f})
    fields = " ".join(f"p{k} : P[{f} <- X] = P[{f} <- X](0, 0, 1)" for k, f in enumerate(frames))
    written = [f"^c c_1^i.p{frames.index(f)}.{axis}" if f else axis for f, axis in terms]
    expr = written[0] + "".join(f" {op} {t}" for op, t in zip(ops, written[1:]))
    return f"""
agent a_1 {{
  control subsystem c_1 {{
    period 2 ms
    memory ^c c_1 {{ {fields} out : V[{scaled}] = V[{scaled}](0, 0, 0) }}
    function ^{{c,c}}f_{{1,1}} {{ ^c c_1^{{i+1}}.out = V[{scaled}](1, 0, 0) * ({expr}) }}
    behaviour b {{ ^{{c,c}}f_{{1,1}} }}
  }}
}}
"""


terms = st.lists(st.tuples(st.sampled_from(["0", "C", "C_H", ""]), st.sampled_from(["x", "y", "z"])),
                 min_size=1, max_size=5).filter(lambda ts: any(f for f, _ in ts))


@settings(max_examples=150, deadline=None)
@given(terms, st.data())
def test_components_scale_only_vectors_of_their_frame(ts, data):
    """An arithmetic of components and numbers type-checks as a scale of V[F] exactly when every
    component is of F; otherwise the errors are [frame] errors (components of two frames, where
    they meet, or a vector of another frame)."""
    ts = [(f, axis if f else "0.5") for f, axis in ts]
    ops = data.draw(st.lists(st.sampled_from(["+", "-", "*", "/"]), min_size=len(ts) - 1, max_size=len(ts) - 1))
    scaled = data.draw(st.sampled_from(["0", "C", "C_H"]))
    found = errors(component_spec(ts, ops, scaled))
    frames = {f for f, _ in ts if f}
    if frames == {scaled}:
        assert found == []
    else:
        assert found and {d.code for d in found} == {"frame"}, found
