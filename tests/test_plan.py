"""The plan (runtime/plan.py): the one the compiler writes into a generated module is the one the
runtime builds from the module's definitions; what runs under a mode is what the global rule
(every producer a running consumer reads runs, from real effectors and control subsystems) gives,
for any agent; a system's plan is its members'; the clock arithmetic the process cluster asks
for is the brute-force count; and the scheduler runs the plan it is given."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import operations_for_tests
import pytest
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.compiler.driver import compile_paths
from easpec.compiler.plan import plan_of_agent
from easpec.harness.loader import load_agent_module
from easpec.runtime.agent import FunctionInfo, Link
from easpec.runtime.plan import (
    AgentPlan,
    Clock,
    ElementFacts,
    ModePlan,
    TaskPlan,
    build_plan,
    plan_of,
)
from easpec.runtime.scheduler import Scheduler
from easpec.runtime.system import compose

SPECS = [ROOT / "spec", *sorted((ROOT / "tests" / "specs").glob("*.spec"))]
LOADABLE = [p for p in SPECS if p.name not in ("broken.spec", "unreduced.spec")]


def _modules(path: Path):
    with operations_for_tests.allowed():
        loaded = load_agent_module(path)
    return getattr(loaded, "MODULES", (loaded,))


@pytest.mark.parametrize("path", LOADABLE, ids=lambda p: p.name)
def test_the_generated_plan_is_the_one_the_runtime_builds_from_the_definitions(path):
    for module in _modules(path):
        assert isinstance(module.PLAN, AgentPlan)
        assert module.AGENT.plan is module.PLAN
        assert plan_of(replace(module.AGENT, plan=None)) == module.PLAN, module.__name__


def test_the_compiler_s_plan_is_the_generated_module_s(in_root):
    from easpec.generated import a_1, a_2

    result = compile_paths([Path("spec/a1.spec"), Path("spec/a2.spec")], generate=False)
    plans = {a.symbol.text(): plan_of_agent(a) for cs in result.checked for a in cs.agents}
    assert plans == {"a_1": a_1.PLAN, "a_2": a_2.PLAN}


def test_the_paper_s_modes_say_what_runs():
    from easpec.generated import a_1

    runs = {m.name: set(m.runs) for m in a_1.PLAN.modes}
    assert runs["pb_eol_eih"] == {"E_1", "R_1_2", "e_1_1", "r_1_2", "c_1"}
    assert runs["pb_eol_sac"] == {"E_1", "R_1_1", "e_1_1", "r_1_1", "c_1"}
    assert runs["position"] == {"E_1", "e_1_1", "c_1"}
    # under the task, what any of its behaviours or guards reads runs
    assert runs["track_ball"] >= runs["pb_eol_eih"] | runs["pb_eol_sac"]
    c = a_1.PLAN.element("c_1")
    assert c.step("pb_eol_eih").fused == "step_pb_eol_eih"
    assert "r_x_2" in c.step("pb_eol_eih").reads and "r_x_1" not in c.step("pb_eol_eih").reads


def test_a_system_s_plan_is_its_members_with_the_links_between_them():
    system = load_agent_module(ROOT / "spec").AGENT
    a_1, a_2 = (m.plan for m in system.members)
    assert system.plan.elements == a_1.elements + a_2.elements
    assert system.plan.modes == a_1.modes + a_2.modes
    between = system.plan.links[len(a_1.links) + len(a_2.links):]
    assert [(ln.producer, ln.consumer) for ln in between] == [("c_2", "c_1")]
    run = system.plan.run({"c_1": "pb_eol_eih", "c_2": "convey"})
    assert run.idle == a_1.run({"c_1": "pb_eol_eih"}).idle | a_2.run({"c_2": "convey"}).idle
    shifted = compose(system.members, {"a_2": 500}).plan
    assert shifted.element("c_2").clock == Clock(2000, 1500)
    assert shifted.element("c_1").clock == a_1.element("c_1").clock


def test_a_run_plan_refuses_what_is_not_in_the_plan():
    from easpec.generated import a_1

    with pytest.raises(ValueError, match="no behaviour or task 'dance'"):
        a_1.PLAN.run({"c_1": "dance"})
    with pytest.raises(ValueError, match="no control subsystem with behaviours e_1_1"):
        a_1.PLAN.run({"c_1": "position", "e_1_1": "position"})
    with pytest.raises(KeyError, match="no step for behaviour 'dance'"):
        a_1.PLAN.element("c_1").step("dance")


# ---- what runs, for any agent: the decomposed rule against the global fixpoint ------------------
KINDS = ("real_effector", "real_receptor", "virtual_effector", "virtual_receptor", "control_subsystem")


@st.composite
def agents(draw):
    """Random agents: elements of any kind, links between their buffers, reads per behaviour."""
    n = draw(st.integers(2, 7))
    kinds = [draw(st.sampled_from(KINDS)) for _ in range(n)]
    slots = [f"x{i}" for i in range(n)]
    links = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1), st.integers(0, 2)),
                          max_size=14, unique=True))
    links = [Link(slots[p], "out", slots[c], f"in{b}_{p}") for p, c, b in links if p != c]
    facts, behaviours_of = [], {}
    for slot, kind in zip(slots, kinds):
        inputs = sorted({ln.consumer_buffer for ln in links if ln.consumer == slot})
        if kind in ("real_effector", "real_receptor"):
            facts.append(ElementFacts(slot, kind, Clock(2000), (), {}))
            continue
        count = draw(st.integers(1, 3)) if kind == "control_subsystem" else 1
        functions = {f"f{k}": FunctionInfo(f"f{k}", reads=tuple(draw(st.lists(st.sampled_from(inputs), unique=True))
                                                                  if inputs else ()))
                     for k in range(count)}
        behaviours = {}
        tasks: tuple = ()
        if kind == "control_subsystem" and draw(st.booleans()):
            behaviours = {f"b{k}": (f"f{k}",) for k in range(count)}
            if count > 1 and draw(st.booleans()):
                tasks = (TaskPlan("t", tuple(behaviours)[:2], tuple(draw(st.lists(st.sampled_from(inputs), unique=True))
                                                                          if inputs else ())),)
            behaviours_of[slot] = tuple(behaviours) + tuple(t.name for t in tasks)
        facts.append(ElementFacts(slot, kind, Clock(2000), (), functions, behaviours, {}, tasks))
    return facts, links, behaviours_of


def _fixpoint_idle(plan: AgentPlan, links, choices) -> set[str]:
    """The rule as the scheduler stated it before the plan: from real effectors and control
    subsystems, add every producer a needed consumer reads (a device reads everything), to the end."""
    needed = {e.slot for e in plan.elements if e.kind in ("real_effector", "control_subsystem")}
    reads = {e.slot: e.reads_under(choices.get(e.slot, "")) for e in plan.elements}
    changed = True
    while changed:
        changed = False
        for ln in links:
            if ln.consumer in needed and ln.producer not in needed and (
                    plan.element(ln.consumer).is_device or ln.consumer_buffer in reads[ln.consumer]):
                needed.add(ln.producer)
                changed = True
    return {e.slot for e in plan.elements} - needed


@settings(max_examples=300, deadline=None)
@given(agents(), st.data())
def test_what_runs_in_a_mode_is_what_the_global_rule_gives(agent, data):
    facts, links, behaviours_of = agent
    plan = build_plan("a", facts, links)
    choices = {c: data.draw(st.sampled_from(names)) for c, names in behaviours_of.items()}
    assert plan.run(choices).idle == _fixpoint_idle(plan, links, choices)
    assert {m.control for m in plan.modes} == (set(behaviours_of) or {None})


def test_one_mode_for_an_agent_without_behaviours():
    plan = build_plan("a", [ElementFacts("E", "real_effector", Clock(1000), (), {})], [])
    assert plan.modes == (ModePlan(None, "", ("E",)),)
    assert plan.run({}).idle == frozenset()


# ---- the clock ----------------------------------------------------------------------------------
@given(st.integers(1, 50), st.integers(0, 40), st.integers(0, 30), st.integers(0, 400))
def test_ticks_before_counts_the_ticks_a_consumer_s_step_comes_after(period, phase, k, at):
    clock = Clock(period, phase)
    nxt = phase + k * period
    brute = sum(1 for t in range(nxt, at) if (t - phase) % period == 0)
    assert clock.ticks_before(nxt, at) == brute
    last = clock.last_tick_before(at)
    if brute:
        assert last == nxt + (brute - 1) * period


def test_the_producer_tick_a_consumer_s_step_reads():
    from easpec.generated import a_1

    run = a_1.PLAN.run({"c_1": "pb_eol_eih"})
    [link] = [ln for ln in run.links_into[("e_1_1", "c_x")]]
    c_1 = a_1.PLAN.element("c_1").clock  # phase 1000 of a 2 ms period: e_{1,1} at 6000 reads c_1's tick at 5000
    assert run.producer_tick(link, c_1.first_tick_after(2000), 6000).time_us == 5000
    assert run.producer_tick(link, 3000, 6000).ahead == 1
    assert run.producer_tick(link, 6000, 6000) is None  # (its next tick is not before the step)
    [idle] = run.links_into[("r_1_1", "R_x_1")]
    assert run.producer_tick(idle, 0, 80_000) is None  # an idle producer never ticks


# ---- the scheduler runs the plan it is given ------------------------------------------------------
class _Silent:
    def read(self):
        return None

    def write(self, value) -> None:
        pass


def test_the_scheduler_runs_the_plan_of_the_module_and_its_clock_overrides():
    from easpec.generated import a_1

    devices = {e.device: _Silent() for e in a_1.AGENT.elements if e.device}
    s = Scheduler(a_1.AGENT, "pb_eol_eih", devices, periods_us={"c_1": 4000}, phases_us={"e_1_1": 500})
    assert s.plan.plan.element("c_1").clock == Clock(4000, a_1.PLAN.element("c_1").clock.phase_us)
    assert s.plan.plan.element("e_1_1").clock == Clock(2000, 500)
    assert s.idle == a_1.PLAN.run({"c_1": "pb_eol_eih"}).idle
    assert s.elements["c_1"].step_plan is a_1.PLAN.element("c_1").step("pb_eol_eih")
    task = Scheduler(a_1.AGENT, "track_ball", devices)
    assert task.elements["c_1"].step_plan is a_1.PLAN.element("c_1").step("position")
