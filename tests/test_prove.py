"""The guard prover (compiler/prove.py) never claims what is false: guards it calls exclusive have
no common solution, guards it says may overlap have the witness it gives (checked by evaluating
the guards in Python at the witness)."""
from __future__ import annotations

import operator
from types import SimpleNamespace

from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.compiler import model
from easpec.compiler import spec_types as ty
from easpec.compiler.diagnostics import DiagnosticSink
from easpec.compiler.prove import GuardProver
from easpec.compiler.source import Span

AT = Span("t.spec", 1, 1, 1, 2)
OPS = {"rt.lt": operator.lt, "rt.le": operator.le, "rt.gt": operator.gt, "rt.ge": operator.ge,
       "rt.eq": operator.eq, "rt.ne": operator.ne}


def prover() -> GuardProver:
    element = SimpleNamespace(period_us=2000, symbol=SimpleNamespace(text=lambda: "c_1"), inputs=(),
                              memory=(SimpleNamespace(slot="k", name="k", type=ty.INT),))
    return GuardProver(element, {})  # type: ignore[arg-type]


def compare(op: str, bound: int) -> model.IR:
    return model.Op(op, (model.Ref("memory", "k", span=AT), model.Lit(str(bound), span=AT)), span=AT)


def transition(target: str, guard: model.IR) -> model.TransitionDef:
    return model.TransitionDef("a", target, guard, "when ...", (), AT)


@settings(max_examples=60, deadline=None)
@given(op1=st.sampled_from(sorted(OPS)), b1=st.integers(-5, 5), op2=st.sampled_from(sorted(OPS)),
       b2=st.integers(-5, 5))
def test_exclusive_only_when_no_integer_satisfies_both(op1, b1, op2, b2):
    sink = DiagnosticSink()
    prover().check([transition("b", compare(op1, b1)), transition("c", compare(op2, b2))], sink)
    overlap = [d for d in sink.items if d.code == "guard-overlap"]
    both = [k for k in range(-20, 21) if OPS[op1](k, b1) and OPS[op2](k, b2)]
    never = {d.span.line for d in sink.items if d.code == "guard-never"}
    if never:  # a guard that never holds is reported as such, not compared
        return
    assert bool(overlap) == bool(both), (op1, b1, op2, b2, [d.message for d in sink.items])
    if overlap:
        witness = int(overlap[0].message.split("c_1.k = ")[1].split(")")[0].split(",")[0])
        assert OPS[op1](witness, b1) and OPS[op2](witness, b2)


def test_an_operation_it_cannot_see_into_is_never_proved_exclusive():
    sink = DiagnosticSink()
    held = model.Op("op_held_for", (model.Lit("True", span=AT), model.Lit("0.0", span=AT),
                                    model.PeriodSeconds(span=AT)), span=AT)
    other = model.Op("op_other", (model.Lit("True", span=AT),), span=AT)
    gt = model.Op("rt.gt", (held, model.Lit("0.1", span=AT)), span=AT)
    lt = model.Op("rt.lt", (other, model.Lit("0.1", span=AT)), span=AT)
    prover().check([transition("b", gt), transition("c", lt)], sink)
    assert [d.code for d in sink.items] == ["guard-overlap"]
    sink = DiagnosticSink()  # the same operation on the same arguments is the same value
    same = model.Op("rt.le", (held, model.Lit("0.1", span=AT)), span=AT)
    prover().check([transition("b", gt), transition("c", same)], sink)
    assert sink.items == []


def test_proofs_run_in_a_process_that_rendered_before_its_first_compile():
    """Mesa's renderer maps the system's libz3 (through LLVM); the wheel's libz3 loaded after it
    used to bind to it and abort the process at the first numeral printed (a task's witness)."""
    import subprocess
    import sys

    from conftest import ROOT

    script = (
        "import os\n"
        "os.environ['MUJOCO_GL'] = 'egl'\n"
        "import mujoco\n"
        "m = mujoco.MjModel.from_xml_string(\"<mujoco><worldbody><geom size='1'/></worldbody></mujoco>\")\n"
        "r = mujoco.Renderer(m, 32, 32); d = mujoco.MjData(m); r.update_scene(d); r.render()\n"
        "from pathlib import Path\n"
        "from easpec.compiler.driver import compile_paths\n"
        f"compile_paths([Path({str(ROOT / 'spec' / 'a1.spec')!r}), Path({str(ROOT / 'spec' / 'a2.spec')!r})])\n"
        "print('compiled')\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "compiled" in proc.stdout
