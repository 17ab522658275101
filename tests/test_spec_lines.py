"""Runtime errors name the spec line where the failing call is written: for every operation call
in a transition function of spec/a1.spec, the operation is made to fail in that function only, the
compiled agent runs under the Scheduler (against plain-Python devices), and the SpecRuntimeError must
name the call's own line. The location comes from the generated module's line table (SPEC_LINES)."""
from __future__ import annotations

import sys

import numpy as np
import pytest
from a1_doubles import devices
from conftest import ROOT

from easpec.compiler import model
from easpec.compiler.driver import compile_paths
from easpec.generated import a_1
from easpec.runtime.scheduler import Scheduler, SpecRuntimeError
from easpec.runtime.values import Record

#: what the conveyor agent a_2 would send a_1 (the carrier, at rest): a_1 runs alone here
CARRIER = Record(position=np.array([0.0, -0.1, 0.35]), velocity=np.zeros(3))


class InjectedFailure(RuntimeError):
    pass


def _calls(ir: model.IR) -> list[model.Op]:
    """The operation calls in ``ir``."""
    found = [ir] if isinstance(ir, model.Op) and ir.function.startswith("op_") else []
    for c in model.children(ir):
        found += _calls(c)
    return found


def _call_sites() -> list[tuple[str, str, str, str, int]]:
    """(behaviour, element slot, function slot, operation, spec line) of every call in a function."""
    result = compile_paths([ROOT / "spec" / "a1.spec"])
    [checked] = result.checked
    [agent] = checked.agents
    sites = []
    for el in agent.elements:
        if el.definition != el.slot:
            continue  # r_{1,2} runs r_{1,1}'s definition
        behaviours = {b.name: b.functions for b in el.behaviours}
        # a receptor's functions run in every behaviour that reads it: r_{1,3} only in the predictive SAC servo
        runs_in = "pb_eol_sac_predictive" if el.slot == "r_1_3" else "pb_eol_sac"
        for fn in el.functions:
            behaviour = next((b for b, fns in behaviours.items() if fn.slot in fns), runs_in)
            for st in fn.statements:
                for op in _calls(st.value):
                    sites.append((behaviour, el.slot, fn.slot, op.function, op.span.line))
    return sites


SITES = _call_sites()


def test_every_operation_call_of_a_function_is_found():
    """Every call site of a1's functions, each (function, operation, line) once: the test below
    can tell which call failed by the function it failed in and the line it is written on (a
    function may call one operation on several lines: ^{e,c}f_{1,1} calls forward_kinematics for
    the measured pose, the pose last commanded and the one just commanded)."""
    assert len(SITES) == len({(el, fn, op, line) for _, el, fn, op, line in SITES}) >= 20
    assert len({(el, fn, op) for _, el, fn, op, _ in SITES}) < len(SITES)  # so the line is needed
    assert {op for *_, op, _ in SITES} >= {"op_inverse_kinematics", "op_ball_position", "op_limit_to_workspace"}


def _run_until_error(behaviour: str, debug: bool) -> SpecRuntimeError | None:
    scheduler = Scheduler(a_1.AGENT, behaviour, devices(), debug=debug)
    for t in a_1.AGENT.transmissions:  # fed as a_2 would, so that the functions reading them call their operations
        if t.direction == "input":
            scheduler.add_after_transport(lambda s, t=t: s.replace_input(t.element, t.buffer, CARRIER, s.time_us))
    try:
        scheduler.run_until(400_000)
    except SpecRuntimeError as exc:
        return exc
    return None


def _failing_in(function: str, real, line: int | None = None):
    """``real``, failing when called from the generated ``function`` (and, given ``line``, only
    from generated code of that spec line, by the module's line table)."""
    where = None if line is None else f"spec/a1.spec:{line}"

    def fail_in_one_function(*args):
        caller = sys._getframe(1)
        if caller.f_code.co_name == function and (where is None or a_1.SPEC_LINES.get(caller.f_lineno) == where):
            raise InjectedFailure(f"injected into {real.__name__}")
        return real(*args)
    return fail_in_one_function


@pytest.mark.parametrize("behaviour, element, function, operation, line", SITES,
                         ids=[f"{fn}-{op[3:]}-{line}" for _, _, fn, op, line in SITES])
def test_a_failing_call_is_reported_at_its_own_spec_line(monkeypatch, behaviour, element, function,
                                                        operation, line):
    monkeypatch.setattr(a_1, operation, _failing_in(function, getattr(a_1, operation), line))
    exc = _run_until_error(behaviour, debug=True)
    assert exc is not None, f"{operation} was never called in {function}"
    assert isinstance(exc.__cause__, InjectedFailure)
    assert str(exc).startswith(f"spec/a1.spec:{line}: in "), str(exc)


@pytest.mark.parametrize("behaviour", ["position", "pb_eol_sac", "pb_eol_eih"])
def test_a_failing_call_in_a_fused_step_is_reported_at_a_line_where_it_is_written(monkeypatch, behaviour):
    """The fused steps compute a shared call once, at one of the lines where it is written."""
    for step, element in (("step", "e_1_1"), (f"step_{behaviour}", "c_1")):
        operations = {op for b, el, _, op, _ in SITES if el == element and (b == behaviour or el != "c_1")}
        for operation in sorted(operations):
            lines = {ln for b, el, _, op, ln in SITES if el == element and op == operation}
            with monkeypatch.context() as patch:
                patch.setattr(a_1, operation, _failing_in(step, getattr(a_1, operation)))
                exc = _run_until_error(behaviour, debug=False)
            assert exc is not None and isinstance(exc.__cause__, InjectedFailure), (step, operation)
            reported = int(str(exc).split(":")[1])
            assert reported in lines, (step, operation, str(exc))
