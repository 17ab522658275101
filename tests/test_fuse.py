"""Stage: the lowering of function bodies into steps (compiler/fuse.py), on the checked model of
the paper's spec and of the test specs: shared values once, each value at its own location, every
None test on a name, every generated expression on one spec line."""
from __future__ import annotations

import pytest
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.compiler import model
from easpec.compiler.driver import compile_paths
from easpec.compiler.fuse import Step, function_steps, fuse, fused_steps, step_table
from easpec.compiler.source import Span


def _agents(path):
    result = compile_paths([path])
    assert result.ok
    [checked] = result.checked
    return checked.agents


def _agent(path):
    [agent] = _agents(path)
    return agent


@pytest.fixture(scope="module")
def a1():
    return {el.slot: el for el in _agent(ROOT / "spec" / "a1.spec").elements}


def _nodes(ir: model.IR):
    yield ir
    for c in model.children(ir):
        yield from _nodes(c)


def _calls(step: Step, operation: str) -> list[model.Op]:
    exprs = [t.value for t in step.temps] + [w.value for w in step.writes]
    return [n for e in exprs for n in _nodes(e) if isinstance(n, model.Op) and n.function == operation]


def _temp(step: Step, operation: str):
    return next(t for t in step.temps if isinstance(t.value, model.Op) and t.value.function == operation)


def _lines(text: str) -> list[int]:
    """The lines of spec/a1.spec that contain ``text``."""
    return [n for n, line in enumerate((ROOT / "spec" / "a1.spec").read_text().splitlines(), 1) if text in line]


@pytest.fixture(scope="module")
def repeated():
    """tests/specs/repeated.spec: e_{1,1} with its inverse kinematics written in each function."""
    return {el.slot: el for el in _agent(ROOT / "tests" / "specs" / "repeated.spec").elements}


def _repeated_lines(text: str) -> list[int]:
    return [n for n, line in enumerate((ROOT / "tests/specs/repeated.spec").read_text().splitlines(), 1) if text in line]


def test_the_shared_inverse_kinematics_is_one_value_of_the_fused_step(repeated):
    e = repeated["e_1_1"]
    [step] = fused_steps(e)
    assert step.functions == ("f_e_c", "f_e_E", "f_e_e")
    assert len(_calls(step, "op_inverse_kinematics")) == 1
    # ^0_E T_p once, the pose ^c_y e_{1,1} of the joints commanded
    assert len(_calls(step, "op_forward_kinematics")) == 2
    for alone in function_steps(e):
        assert len(_calls(alone, "op_inverse_kinematics")) == 1


def test_a_value_said_once_is_computed_once_and_by_each_reader_alone(a1):
    """spec/a1.spec's e_{1,1} writes its inverse kinematics once (^{e,e}f_{1,1}, the joints it
    remembers); ^{e,E}f_{1,1} and ^{e,c}f_{1,1} read them as ^e e_{1,1}^{i+1}.\\Theta_p: the fused
    step computes them once, each reader's own step computes them too, its ?? uncounted."""
    e = a1["e_1_1"]
    [step] = fused_steps(e)
    assert step.functions == ("f_e_e", "f_e_E", "f_e_c")
    assert len(_calls(step, "op_inverse_kinematics")) == 1
    assert len(_calls(step, "op_forward_kinematics")) == 3  # ^0_E T_p, ^c_y e_{1,1}, ^c_y e_{1,1,2}
    [guard] = _lines("admissible_joints(^e e_{1,1}^i.model,")
    for alone in function_steps(e):
        assert len(_calls(alone, "op_inverse_kinematics")) == 1
        values = [t.value for t in alone.temps] + [w.value for w in alone.writes]
        coalesces = [n for v in values for n in _nodes(v) if isinstance(n, model.Coalesce)]
        assert [c.counted for c in coalesces] == [alone.name == "f_e_e"] and coalesces[0].span.line == guard


def _a1_line(text: str) -> int:
    """The line of spec/a1.spec where ``text`` first occurs (the spec changes; its text stays)."""
    lines = (ROOT / "spec" / "a1.spec").read_text(encoding="utf-8").splitlines()
    return next(n for n, line in enumerate(lines, 1) if text in line)


def test_a_shared_value_has_the_location_of_its_own_node_not_of_a_write(a1):
    """The shared call is located where it is written (in ^{e,e}f_{1,1}): the inverse
    kinematics on its continuation line, the joint guard on the line it starts."""
    [step] = fused_steps(a1["e_1_1"])
    guard = _lines("admissible_joints(^e e_{1,1}^i.model,")
    assert len(guard) == 1 and _lines("inverse_kinematics(^e e_{1,1}^i.model, ^0_E T_{d'}")[0] == guard[0] + 1
    assert _temp(step, "op_inverse_kinematics").span.line == guard[0] + 1  # written on the continuation line
    assert _temp(step, "op_admissible_joints").span.line == guard[0]
    [c_y], [c_y_2], [e_y], [theta_p] = (_lines(t) for t in (
        "^c_y e_{1,1}^{i+1} =", "^c_y e_{1,1,2}^{i+1} =", "^E_y e_{1,1}^{i+1} =", "^e e_{1,1}^{i+1}.\\Theta_p ="))
    assert {w.slot: w.span.line for w in step.writes} == {"c_y": c_y, "c_y_2": c_y_2, "E_y": e_y, "Theta_p": theta_p}


def test_each_fallback_of_the_spec_is_kept_in_the_fused_step(repeated):
    """The three ``??`` of e_{1,1} compute the same value: the fused step computes it once, and
    that one ``??`` stands for all three sites (each counted when it falls back); each function's
    own step keeps its own."""
    [step] = fused_steps(repeated["e_1_1"])
    exprs = [t.value for t in step.temps] + [w.value for w in step.writes]
    [shared] = [n for e in exprs for n in _nodes(e) if isinstance(n, model.Coalesce)]
    sites = _repeated_lines("admissible_joints(^e e_{1,1}^i.model,")
    assert len(sites) == 3 and sorted([shared.span.line, *(s.line for s in shared.also)]) == sites
    for alone in function_steps(repeated["e_1_1"]):
        nodes = [n for t in alone.temps for n in _nodes(t.value)] + [n for w in alone.writes for n in _nodes(w.value)]
        assert all(not n.also for n in nodes if isinstance(n, model.Coalesce))


def test_a_fallback_under_a_lazy_operand_keeps_its_own_site():
    """A ``??`` that the step might not evaluate (here the operand of a lifted call) is not merged
    with one it always evaluates: merged, it would count a fallback that did not happen."""
    from easpec.compiler.fuse import _share_coalesces
    from easpec.compiler.source import Span

    def at(line):
        return Span("s.spec", line, 1, line, 2)

    x, d = model.Ref("input", "a", span=at(1)), model.Ref("memory", "b", span=at(1))
    always, lazy = model.Coalesce(x, d, span=at(2)), model.Coalesce(x, d, span=at(3))
    guarded = model.Op("op_f", (model.Ref("input", "c", span=at(3)), lazy), (0,), span=at(3))
    assert _share_coalesces([always, guarded], {}) == {}
    again = model.Coalesce(x, d, span=at(4))
    merged = _share_coalesces([always, guarded, again], {})
    assert set(merged) == {always, again} and merged[always].also == (at(4),)


def test_a_predictive_servo_computes_its_desired_increment_once(a1):
    """^{c,c}f of a predictive servo remembers the increment ^{c,e}f sends (^e_y c_{1,1}^{i+1}):
    the fused step computes the estimate now, the workspace limit and the tracking increment
    once, and the ``?? 0`` of the estimate's age is one site, counted once."""
    steps = {s.name: s for s in fused_steps(a1["c_1"])}
    for behaviour in ("pb_eol_sac_predictive", "pb_eol_eih_predictive"):
        step = steps[f"step_{behaviour}"]
        assert len(_calls(step, "op_limit_to_workspace")) == 1 and len(_calls(step, "op_tracking_increment")) == 1
        exprs = [t.value for t in step.temps] + [w.value for w in step.writes]
        assert not [n for e in exprs for n in _nodes(e) if isinstance(n, model.Coalesce) and (n.also or not n.counted)]


def test_a_step_of_one_function_is_that_function(a1):
    r = a1["r_1_1"]
    assert fused_steps(r) == ()
    assert step_table(r) == (("", "f_r_c"),)
    assert step_table(a1["c_1"]) == (("position", "step_position"), ("pb_eol_sac", "step_pb_eol_sac"),
                                     ("pb_eol_sac_predictive", "step_pb_eol_sac_predictive"),
                                     ("pb_eol_eih_predictive", "step_pb_eol_eih_predictive"),
                                     ("pb_eol_eih", "step_pb_eol_eih"), ("pb_eol_eih_ff", "step_pb_eol_eih_ff"))
    assert step_table(a1["E_1"]) == ()


SPECS = [ROOT / "spec" / "a1.spec", ROOT / "spec" / "a2.spec", *sorted((ROOT / "tests" / "specs").glob("*.spec"))]


@pytest.mark.parametrize("path", SPECS, ids=[p.name for p in SPECS])
def test_every_expression_of_a_step_is_on_one_spec_line_and_tests_only_names_for_none(path):
    for el in [el for agent in _agents(path) for el in agent.elements]:
        for step in function_steps(el) + fused_steps(el):
            for expr in [t.value for t in step.temps] + [w.value for w in step.writes]:
                for node in _nodes(expr):
                    if not isinstance(node, (model.Ref, model.Lit, model.PeriodSeconds)):  # computations
                        assert node.span.line == expr.span.line, (step.name, node)
                    checked = [node.args[i] for i in node.lifted] if isinstance(node, model.Op) else \
                        [node.obj] if isinstance(node, model.Field) and node.lifted else \
                        [node.value] if isinstance(node, model.Coalesce) else []
                    # a name, a literal, or (in a branch of a conditional) a name bound where it is tested
                    assert all(isinstance(c, (model.Ref, model.Lit, model.Bind)) for c in checked), (step.name, node)


# ---- for all expressions: the lowered step computes what the statements compute ----
def _span(line: int) -> Span:
    return Span("t.spec", line, 1, line, 2)


def _count(*args):
    """An operation of any arguments, none among them: a number that depends on all of them."""
    return sum((a if a is not None else 7) * (k + 2) for k, a in enumerate(args)) % 97


def _nothing(*args):
    return None


_OPS = {"op_count": _count, "op_nothing": _nothing}
#: the language's operators, lifted over both operands as the checker lifts them
_OPERATORS = {"rt.add": lambda a, b: a + b, "rt.sub": lambda a, b: a - b, "rt.mul": lambda a, b: a * b}


def _leaves(literals):
    line = st.integers(1, 3).map(_span)
    return st.one_of(
        st.builds(lambda slot, span: model.Ref("input", slot, span=span), st.sampled_from("abc"), line),
        st.builds(lambda text, span: model.Lit(text, span=span), st.sampled_from(literals), line))


def _lifted(n: int, mask: int) -> tuple[int, ...]:
    return tuple(i for i in range(n) if mask >> i & 1)


def _nodes_of(optional: bool):
    """Calls, operators and (where values may be none) ``??``. With ``optional`` false no value is
    ever none, so an operator needs no lifting: which operands it lifts is drawn at random, and
    operators nest in one another as the checker's unlifted arithmetic does."""
    def node(children):
        line = st.integers(1, 3).map(_span)
        ops = sorted(_OPS) if optional else ["op_count"]
        call = st.builds(lambda f, args, mask, span: model.Op(f, tuple(args), _lifted(len(args), mask), span=span),
                         st.sampled_from(ops), st.lists(children, min_size=1, max_size=3), st.integers(0, 7), line)
        masks = st.just(3) if optional else st.integers(0, 3)
        operator = st.builds(lambda f, a, b, mask, span: model.Op(f, (a, b), _lifted(2, mask), span=span),
                             st.sampled_from(sorted(_OPERATORS)), children, children, masks, line)
        negation = st.builds(lambda a, mask, span: model.Op("rt.neg", (a,), _lifted(1, mask), span=span),
                             children, st.just(1) if optional else st.integers(0, 1), line)
        coalesce = st.builds(lambda v, d, span: model.Coalesce(v, d, span=span), children, children, line)
        return st.one_of(call, operator, negation, *([coalesce] if optional else []))
    return node


#: expressions over optional values (inputs and literals that may be none, operations that give none)
EXPRESSIONS = st.recursive(_leaves(["1", "-2", "None"]), _nodes_of(True), max_leaves=12)
#: expressions over values that are never none: unlifted operators nest
TOTAL_EXPRESSIONS = st.recursive(_leaves(["1", "-2"]), _nodes_of(False), max_leaves=12)


def _evaluate(ir: model.IR, x: dict, env: dict):
    """The language's meaning of an expression: a lifted argument that is none makes the call none."""
    if isinstance(ir, model.Ref):
        return x[ir.slot] if ir.space == "input" else env[ir.slot]
    if isinstance(ir, model.Lit):
        return eval(ir.python)
    if isinstance(ir, model.Coalesce):
        value = _evaluate(ir.value, x, env)
        return _evaluate(ir.default, x, env) if value is None else value
    assert isinstance(ir, model.Op)
    args = [_evaluate(a, x, env) for a in ir.args]
    if any(args[i] is None for i in ir.lifted):
        return None
    if ir.function == "rt.neg":
        return -args[0]
    return {**_OPS, **_OPERATORS}[ir.function](*args)


def _function(slot: str, values: list[model.IR]) -> model.FunctionDef:
    """A function naming its first value (a local) and writing each value, the first through its name."""
    statements = [model.StatementDef("local", "v_first", values[0], None, "first", values[0].span)]
    for k, value in enumerate(values):
        used = model.Ref("local", "v_first", span=value.span) if k == 0 else value
        statements.append(model.StatementDef("output", f"{slot}_{k}", used, None, f"y{k}", value.span))
    return model.FunctionDef(None, slot, "e", "c", tuple(statements), (), (), _span(1))


def _run_step(step, x: dict) -> dict:
    from easpec.compiler.codegen import emit_expr
    from easpec.runtime.agent import StepContext
    from easpec.runtime.values import Record
    lines = ["def step(x, m, ctx):", "    out = {}"]
    lines += [f"    {t.slot} = {emit_expr(t.value)}" for t in step.temps]
    lines += [f"    out[{w.slot!r}] = {emit_expr(w.value)}" for w in step.writes]
    lines.append("    return out")
    namespace = dict(_OPS)
    exec("\n".join(lines), namespace)
    return namespace["step"](Record(x), Record({}), StepContext(0.002))


@settings(max_examples=300, deadline=None)
@given(first=st.lists(EXPRESSIONS, min_size=1, max_size=3), second=st.lists(EXPRESSIONS, min_size=1, max_size=3),
       inputs=st.fixed_dictionaries({k: st.sampled_from([None, 2, 3]) for k in "abc"}))
def test_a_step_computes_what_its_functions_compute(first, second, inputs):
    _check_steps(first, second, inputs)


@settings(max_examples=200, deadline=None)
@given(first=st.lists(TOTAL_EXPRESSIONS, min_size=1, max_size=3),
       second=st.lists(TOTAL_EXPRESSIONS, min_size=1, max_size=3),
       inputs=st.fixed_dictionaries({k: st.sampled_from([2, 3, 5]) for k in "abc"}))
def test_a_step_of_nested_arithmetic_computes_what_its_functions_compute(first, second, inputs):
    _check_steps(first, second, inputs)


def _check_steps(first, second, inputs):
    functions = (_function("f", first), _function("g", second))
    expected = {}
    for fn in functions:
        env: dict = {}
        for s in fn.statements:
            value = _evaluate(s.value, inputs, env)
            if s.kind == "local":
                env[s.slot] = value
            else:
                expected[s.slot] = value
    assert _run_step(fuse("step", functions), inputs) == expected
    merged = {}
    for fn in functions:
        merged.update(_run_step(fuse(fn.slot, (fn,)), inputs))
    assert merged == expected


def test_ir_hash_kept_but_not_pickled():
    """An IR node's hash is computed once (fusion keys dicts by whole expressions); the kept
    value is left out of a pickle, where another process's string hashes would differ."""
    import pickle

    at = Span("f.spec", 1, 1, 1, 2)
    ir = model.Op("rt.add", (model.Ref("input", "x", span=at), model.Lit("1", span=at)), span=at)
    h = hash(ir)
    assert ir.__dict__["_hash"] == h == hash(ir)
    copy = pickle.loads(pickle.dumps(ir))
    assert "_hash" not in copy.__dict__ and copy == ir and hash(copy) == h
    other = model.Op("rt.add", (model.Ref("input", "y", span=at), model.Lit("1", span=at)), span=at)
    assert other != ir and {ir: 1}.get(other) is None
