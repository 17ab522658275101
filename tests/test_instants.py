"""The compiled instants (runtime/instants.py) against the scheduler's interpreted tick: on every
behaviour and task of the paper's agent, on the system of both agents, on drawn clocks, with
inputs made stale and non-finite, the same commits (outputs, memory, behaviour, snapshot), the
same counts, switches and buffer times, value for value. And when the interpreted tick is the
one that runs, the scheduler says why."""
from __future__ import annotations

import math

import a1_doubles
import numpy as np
import pytest
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.generated import a_1 as A1
from easpec.harness.loader import load_agent_module
from easpec.runtime.element_state import StepRecord
from easpec.runtime.scheduler import Scheduler
from easpec.runtime.values import Record

SYSTEM = load_agent_module(ROOT / "spec")


def _same(a, b) -> bool:
    """Equal value for value: arrays of the same dtype and bits, records and dicts key by key."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")))
    if isinstance(a, (Record, dict)) or isinstance(b, (Record, dict)):
        return type(a) is type(b) and list(a.keys()) == list(b.keys()) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(u, v) for u, v in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def _record(rec: StepRecord) -> tuple:
    return (rec.element, rec.time_us, rec.step, rec.outputs, rec.memory, rec.behaviour, rec.inputs,
            rec.memory_before)


class _Poison:
    """An after-transport hook (as a fault is) that makes some inputs non-finite."""

    def __init__(self, element: str, buffer: str, every: int) -> None:
        self.element, self.buffer, self.every, self.n = element, buffer, every, 0

    def __call__(self, scheduler: Scheduler) -> None:
        self.n += 1
        value = scheduler.elements[self.element].inputs[self.buffer]
        if self.n % self.every == 0 and isinstance(value, np.ndarray) and value.dtype.kind == "f":
            scheduler.replace_input(self.element, self.buffer, np.full_like(value, np.nan))


def _run(agent, behaviour: str, devices, interpreted: bool, ticks: int, poison=None, **clocks):
    records: list[StepRecord] = []
    s = Scheduler(agent, behaviour, devices, on_commit=records.append, **clocks)
    if poison is not None:
        s.add_after_transport(_Poison(*poison))
    if interpreted:
        s.interpret("the test compares the two ways")
    for _ in range(ticks):
        if s.next_event_us() >= 1 << 61 or s.ended is not None:
            break
        s.tick()
    return s, records


def _state(s: Scheduler) -> dict:
    """What the runs leave behind, element by element, and what they counted."""
    out: dict = {"counts": (dict(s.fallbacks), s.stale_reads, dict(s.stale_by_input), dict(s.non_finite_by_input)),
                 "transitions": list(s.transitions), "time": s.time_us}
    for slot, v in s.elements.items():
        out[slot] = (dict(v.inputs), dict(v.outputs), dict(v.memory), v.step, v.next_tick_us,
                     {b: (v.input_time_us(b), v.input_origin_us(b)) for b in v.inputs},
                     {b: v.output_time_us(b) for b in v.outputs}, v.behaviour)
    return out


def _assert_same_runs(agent, behaviour: str, make_devices, ticks: int, poison=None, **clocks) -> int:
    compiled, recs_c = _run(agent, behaviour, make_devices(), False, ticks, poison, **clocks)
    interpreted, recs_i = _run(agent, behaviour, make_devices(), True, ticks, poison, **clocks)
    assert compiled.interpreted is None and interpreted.interpreted == "the test compares the two ways"
    assert len(recs_c) == len(recs_i)
    for a, b in zip(recs_c, recs_i):
        assert _same(_record(a), _record(b)), (a.element, a.time_us)
    state_c, state_i = _state(compiled), _state(interpreted)
    for key in state_c:
        assert _same(state_c[key], state_i[key]), key
    return len(recs_c)


@pytest.mark.parametrize("behaviour", A1.AGENT.behaviours + A1.AGENT.tasks)
def test_every_behaviour_and_task_of_the_paper_agent_runs_the_same_compiled(behaviour):
    committed = _assert_same_runs(A1.AGENT, behaviour, a1_doubles.devices, 400)
    assert committed > 400


def test_stale_and_non_finite_inputs_are_counted_the_same():
    """c_1 slower than e_{1,1}'s 10 ms age limit makes ^c_x stale; poisoned encoder readings are
    non-finite."""
    _assert_same_runs(A1.AGENT, "pb_eol_eih", a1_doubles.devices, 300, poison=("e_1_1", "E_x", 5),
                      periods_us={"c_1": 12000})
    s, _ = _run(A1.AGENT, "pb_eol_eih", a1_doubles.devices(), False, 300, ("e_1_1", "E_x", 5),
                periods_us={"c_1": 12000})
    assert s.stale_reads > 0 and s.non_finite_by_input[("e_1_1", "E_x")] > 0


class _Still:
    def read(self):
        return None

    def write(self, value) -> None:
        pass


@pytest.mark.parametrize("behaviour", ["pb_eol_eih", "pb_eol_eih_ff", "track_ball"])
def test_the_system_of_both_agents_runs_the_same_compiled(behaviour):
    def devices():
        found = a1_doubles.devices()
        return {e.device: found.get(e.device, _Still()) for e in SYSTEM.AGENT.elements if e.device}
    _assert_same_runs(SYSTEM.AGENT, behaviour, devices, 300)


@settings(max_examples=25, deadline=None)
@given(periods=st.fixed_dictionaries({s: st.sampled_from([1000, 2000, 3000, 5000, 40000])
                                      for s in ("E_1", "e_1_1", "c_1", "R_1_2", "r_1_2")}),
       phases=st.fixed_dictionaries({s: st.integers(0, 5) .map(lambda k: 500 * k)
                                     for s in ("E_1", "e_1_1", "c_1", "R_1_2", "r_1_2")}),
       behaviour=st.sampled_from(["pb_eol_eih", "pb_eol_eih_predictive", "track_ball"]))
def test_on_any_clocks_the_compiled_instants_commit_what_the_interpreted_ticks_commit(periods, phases, behaviour):
    _assert_same_runs(A1.AGENT, behaviour, a1_doubles.devices, 150, periods_us=periods, phases_us=phases)


def test_the_scheduler_says_why_it_interprets():
    devices = a1_doubles.devices()
    assert Scheduler(A1.AGENT, "pb_eol_eih", devices).interpreted is None
    assert "debug" in Scheduler(A1.AGENT, "pb_eol_eih", devices, debug=True).interpreted
    s = Scheduler(A1.AGENT, "pb_eol_eih", devices)
    s.add_run_condition(lambda scheduler, element: True)
    assert s.interpreted is None  # (run conditions are evaluated by the compiled instants too)
    s = Scheduler(A1.AGENT, "pb_eol_eih", devices)
    s.observe_named_values("c_1")
    assert "named values" in s.interpreted


def test_an_instant_reads_as_the_plan_orders_it():
    """Compute of every due element, then their commits, then the links out of them."""
    s = Scheduler(A1.AGENT, "pb_eol_eih", a1_doubles.devices())
    text = s.instant_source(("E_1", "e_1_1"))
    compute, commit, transport = (text.index(f"# ---- {part}") for part in ("compute", "commit", "transport"))
    assert compute < text.index("# e_{1,1} (virtual_effector)") < commit < transport
    assert "now - s1.input_times.get('E_x', now) > 10000" in text  # ^E_x's age limit, written out
    assert "s0.inputs['e_x_1'] = s1.outputs['E_y']" in text  # e_{1,1} -> E_1, written out
    compile(text, "<instant>", "exec")


def test_spec_run_says_when_its_instants_are_interpreted(tmp_path, in_root, capsys):
    """--debug checks every value a step writes: the run says it ran interpreted, and why."""
    import json

    from easpec.harness.cli import main

    for name, extra in (("plain", []), ("debug", ["--debug"])):
        out = tmp_path / name
        assert main(["spec/a1.spec", "-b", "pb_eol_eih", "--duration", "0.4", "--settle", "0.1", "--out", str(out),
                     "--no-plot", *extra]) == 0
        schedule = json.loads((out / "metrics.json").read_text())["schedule"]
        captured = capsys.readouterr()
        said = captured.out + captured.err
        if extra:
            assert schedule == {"compiled_instants": False, "interpreted_because": "debug mode checks every value"}
            assert "instants interpreted element by element, not compiled: debug mode" in said
        else:
            assert schedule == {"compiled_instants": True, "interpreted_because": None}
            assert "interpreted" not in said


def test_hooks_before_the_compute_see_the_same_ready_elements_compiled():
    """A hook before the compute (where the process cluster starts remote steps) is given, at each
    instant, the elements about to compute, in order, as the interpreted tick gives them."""
    seen: dict[bool, list] = {True: [], False: []}
    for interpreted in (False, True):
        s = Scheduler(A1.AGENT, "track_ball", a1_doubles.devices())
        s.add_before_compute(lambda sched, views, log=seen[interpreted]: log.append(
            (sched.time_us, tuple(v.slot for v in views))))
        if interpreted:
            s.interpret("the test compares the two ways")
        assert (s.interpreted is None) is not interpreted
        s.run_until(100_000)
    assert seen[False] == seen[True] and len(seen[False]) > 100


class _Hang:
    """A run condition holding an element back in a window of time (as the freeze fault does),
    counting the steps it held back."""

    def __init__(self, slot: str, start_us: int, end_us: int) -> None:
        self.slot, self.start_us, self.end_us, self.held = slot, start_us, end_us, 0

    def __call__(self, scheduler: Scheduler, element) -> bool:
        hung = element.slot == self.slot and self.start_us <= scheduler.time_us < self.end_us
        self.held += hung
        return not hung


@pytest.mark.parametrize("slot", ["c_1", "E_1", "r_1_2"])
def test_an_element_held_back_by_a_run_condition_is_held_back_the_same_compiled(slot):
    runs = []
    for interpreted in (False, True):
        records: list[StepRecord] = []
        s = Scheduler(A1.AGENT, "pb_eol_eih", a1_doubles.devices(), on_commit=records.append)
        hang = _Hang(slot, 20_000, 90_000)
        s.add_run_condition(hang)
        if interpreted:
            s.interpret("the test compares the two ways")
        s.run_until(200_000)
        runs.append((records, _state(s), hang.held))
    (rc, sc, hc), (ri, si, hi) = runs
    assert hc == hi > 0 and len(rc) == len(ri)
    for a, b in zip(rc, ri):
        assert _same(_record(a), _record(b)), (a.element, a.time_us)
    for key in sc:
        assert _same(sc[key], si[key]), key
