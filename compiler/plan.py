"""The plan of an agent from its checked model: the facts :func:`easpec.runtime.plan.build_plan`
needs, taken from the model, and the plan it builds, which the generated module carries as data
(``PLAN``) and the timing analysis reads. A pass on the checked model (no simulator import)."""
from __future__ import annotations

from easpec.runtime.agent import FunctionInfo, Link
from easpec.runtime.plan import AgentPlan, Clock, ElementFacts, TaskPlan, build_plan

from . import model
from . import spec_types as ty
from .fuse import step_table


def function_info(fn: model.FunctionDef) -> FunctionInfo:
    """What the scheduler and the plan know of a transition function: what it reads and writes,
    the values it names, what each output's origin is the oldest of, whose times it reads."""
    return FunctionInfo(
        fn.symbol.text(),
        outputs=tuple(slot for kind, slot in fn.writes if kind == "output"),
        memory=tuple(slot for kind, slot in fn.writes if kind == "memory"),
        reads=fn.reads,
        values=tuple(st.symbol for st in fn.statements if st.kind == "local"),
        origins=model.output_dependencies(fn.statements),
        times=model.time_reads(fn.statements),
        output_lines={st.slot: st.span.location() for st in fn.statements if st.kind == "output"},
        memory_lines={st.slot: st.span.location() for st in fn.statements if st.kind == "memory"})


def element_facts(el: model.ElementDef) -> ElementFacts:
    return ElementFacts(
        el.slot, el.kind.value, Clock(el.period_us, el.phase_us),
        tuple(b.slot for b in el.inputs if not isinstance(b.type, ty.OptionalT)),
        {fn.slot: function_info(fn) for fn in el.functions},
        {b.name: b.functions for b in el.behaviours},
        dict(step_table(el)),
        tuple(TaskPlan.of(t) for t in el.tasks))


def plan_of_agent(agent: model.AgentDef) -> AgentPlan:
    """The agent's plan, as the runtime will run it."""
    links = tuple(Link(ln.producer, ln.producer_buffer, ln.consumer, ln.consumer_buffer) for ln in agent.links)
    return build_plan(agent.symbol.text(), [element_facts(e) for e in agent.elements], links)
