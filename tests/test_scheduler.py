"""Runtime semantics on generated code, against plain-Python test doubles of the devices:
snapshot at i, commit at i+1, transport only between steps, independent clocks, debug checks."""
from __future__ import annotations

import re
from collections.abc import Mapping

import a1_doubles
import numpy as np
import operations_for_tests
import pytest
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.generated import a_1 as A1
from easpec.harness.loader import load_agent_module
from easpec.runtime.scheduler import Scheduler, SpecRuntimeError

with operations_for_tests.allowed():  # the spec binds the tests' own operations
    RELAY = load_agent_module(ROOT / "tests" / "specs" / "relay.spec")


class Clock:
    """A device that reports (time of the reading, how many commands it received)."""

    def __init__(self, scheduler_ref) -> None:
        self.ref = scheduler_ref
        self.commands: list[tuple[int, np.ndarray]] = []

    def read(self) -> np.ndarray:
        return np.array([float(self.ref[0].time_us if self.ref else -1), float(len(self.commands))])

    def write(self, value) -> None:
        self.commands.append((self.ref[0].time_us, np.array(value)))


def make(periods=None, phases=None, debug=True):
    ref: list = []
    clock = Clock(ref)
    s = Scheduler(RELAY.AGENT, "relay", {"clock": clock}, debug=debug, phases_us=phases or {},
                  periods_us=periods or {})
    ref.append(s)
    return s, clock


@settings(max_examples=60, deadline=None)
@given(e_period=st.integers(1, 5), c_period=st.integers(1, 7), e_phase=st.integers(0, 4),
       c_phase=st.integers(0, 6), ticks=st.integers(5, 60))
def test_a_value_written_at_i_is_never_seen_before_i_plus_1(e_period, c_period, e_phase, c_phase, ticks):
    commits: list = []
    s, clock = make({"e_1_1": e_period * 1000, "c_1": c_period * 1000},
                    {"e_1_1": e_phase * 1000, "c_1": c_phase * 1000})
    s.on_commit = commits.append
    for _ in range(ticks):
        now = s.next_event_us()
        before = {slot: dict(st_.inputs) for slot, st_ in s.elements.items()}
        mem_before = {slot: dict(st_.memory) for slot, st_ in s.elements.items()}
        ran = s.tick()
        for slot in ran:
            # memory counts steps: the value at step i is i, whatever else ran at the same instant
            if "n" in mem_before[slot]:
                assert s.elements[slot].memory["n"] == mem_before[slot]["n"] + 1
            # every input a function read was produced strictly before this instant
            for value in before[slot].values():
                if value is not None and value[0] >= 0:
                    assert value[0] < now or value[0] == 0 and now == 0
    # what e_{1,1} relays to c_1 was read by the device strictly before e_{1,1} ran
    for rec in commits:
        if rec.element == "e_1_1" and "c_y" in rec.outputs:
            assert rec.outputs["c_y"][0] <= rec.time_us


def test_outputs_of_one_instant_are_committed_together():
    """c_1 and e_{1,1} both due at t: c_1 sees e_{1,1}'s output of the previous step, not this one."""
    s, _ = make({"e_1_1": 1000, "c_1": 1000}, {"e_1_1": 0, "c_1": 0})
    s.tick()  # t = 0: e relays the primed reading (t=0); c has nothing yet
    assert s.elements["c_1"].outputs["e_y_1"] is None
    s.tick()  # t = 1 ms
    first = s.elements["e_1_1"].outputs["c_y"].copy()
    s.tick()  # t = 2 ms: c_1 writes what e_{1,1} wrote at 1 ms, not at 2 ms
    assert np.array_equal(s.elements["c_1"].outputs["e_y_1"], first)
    assert s.elements["e_1_1"].outputs["c_y"][0] > first[0]


def test_each_element_runs_on_its_own_clock():
    s, _ = make()
    s.run_until(12_000)
    assert s.elements["E_1"].step == 13  # every 1 ms, 0..12
    assert s.elements["e_1_1"].step == 7  # every 2 ms
    # every 3 ms from its instant 0, the first tick with a value in its (non-optional) input: 3 ms
    assert s.elements["c_1"].step == 4


def test_inputs_and_memory_are_read_only_in_functions():
    s, _ = make()
    s.run_until(4000)
    value = s.elements["c_1"].inputs["e_x_1"]
    with pytest.raises(ValueError):
        value[0] = 42.0


def test_debug_mode_checks_buffer_writes_against_declared_types():
    s, clock = make(debug=True)
    clock.read = lambda: np.zeros(3)  # the device now breaks the declared vector[2]
    with pytest.raises(SpecRuntimeError, match=r"expected vector\[2\]"):
        s.run_until(10_000)


@pytest.mark.parametrize("debug", [True, False], ids=["per-function", "fused step"])
def test_runtime_errors_point_at_the_spec_line(debug, monkeypatch):
    def broken_operation(reading):
        raise ValueError("sensor model diverged")

    monkeypatch.setattr(RELAY, "op_stamp", broken_operation)
    s, clock = make(debug=debug)
    line = next(i for i, t in enumerate((ROOT / "tests/specs/relay.spec").read_text().splitlines(), 1)
                if "^{e,c}f_{1,1}" in t)
    where = "^{e,c}f_{1,1}" if debug else "the step of ^{e,c}f_{1,1}, ^{e,E}f_{1,1}, ^{e,e}f_{1,1}"
    with pytest.raises(SpecRuntimeError, match=re.escape(f"tests/specs/relay.spec:{line}: in {where} of e_{{1,1}} at step 0: ValueError: sensor model diverged")):
        s.run_until(10_000)


def test_fused_steps_compute_what_the_functions_compute():
    """Sharing values between the functions of one step changes no result."""
    runs = []
    for debug in (True, False):
        commits = []
        s, _ = make(debug=debug)
        s.on_commit = commits.append
        s.run_until(30_000)
        runs.append([(r.element, r.time_us, {k: np.asarray(v).tolist() for k, v in r.outputs.items()},
                      dict(r.memory)) for r in commits])
    assert runs[0] == runs[1]


@pytest.mark.parametrize("behaviour", ["position", "pb_eol_sac", "pb_eol_eih"])
def test_a1s_fused_steps_compute_the_shared_inverse_kinematics_once_with_the_same_results(behaviour,
                                                                                      monkeypatch):
    """On the paper's agent: ^{e,c}f_{1,1} (for the pose it reports commanded), ^{e,E}f_{1,1} and
    ^{e,e}f_{1,1} all solve the inverse kinematics; the fused step of e_{1,1} solves it once per
    step, and every committed value is the same."""
    runs = []
    for debug in (True, False):
        calls: list[int] = []
        real = A1.op_inverse_kinematics

        def counted(*args, real=real, calls=calls):
            calls.append(1)
            return real(*args)

        commits = []
        with monkeypatch.context() as patch:
            patch.setattr(A1, "op_inverse_kinematics", counted)
            s = Scheduler(A1.AGENT, behaviour, a1_doubles.devices(), debug=debug, on_commit=commits.append)
            s.run_until(100_000)
        steps_with_increment = sum(1 for r in commits if r.element == "c_1" and r.outputs["e_y_1"] is not None)
        runs.append(([(r.element, r.time_us, _plain(r.outputs), _plain(r.memory)) for r in commits], len(calls)))
        assert steps_with_increment > 10  # the IK had a pose to solve for
    (per_function, solved_thrice), (fused, solved_once) = runs
    assert per_function == fused
    assert solved_thrice == 3 * solved_once > 0


def _plain(value):
    """A committed value as plain lists and dicts, comparable with ==."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value


def test_unknown_behaviour_is_a_clear_error():
    with pytest.raises(ValueError, match="choose one of: relay"):
        Scheduler(RELAY.AGENT, "dance", {"clock": Clock([])})


def test_missing_device_is_a_clear_error():
    with pytest.raises(KeyError, match="device 'clock'"):
        Scheduler(RELAY.AGENT, "relay", {})
