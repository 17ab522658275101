"""Time in the language (issue 12, item 2), on the real scheduler and tests/specs/capture.spec:
``new(x)`` holds exactly at the first step that sees a value, ``age(x)`` is what ``within``
compares, ``origin(x)`` is the time of the camera's reading behind a virtual receptor's estimate
(it travels with the value), and ``at(x, origin(y))`` gives the arm's reading when the frame was
captured, from a history that holds only values received by instant i."""
from __future__ import annotations

import numpy as np
import operations_for_tests
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.harness.loader import load_agent_module
from easpec.runtime.scheduler import Scheduler

with operations_for_tests.allowed():
    CAPTURE = load_agent_module(ROOT / "tests" / "specs" / "capture.spec")


class Stamp:
    """A device whose reading is (the time it was taken, s; how many there were)."""

    def __init__(self, ref: list) -> None:
        self.ref = ref
        self.readings: list[int] = []

    def read(self) -> np.ndarray:
        now = self.ref[0].time_us if self.ref else 0
        self.readings.append(now)
        return np.array([now * 1e-6, float(len(self.readings))])

    def write(self, value) -> None:
        pass


def run(camera_us: int, camera_phase_us: int, arm_us: int, c_phase_us: int, until_us: int = 400_000):
    ref: list = []
    camera, arm = Stamp(ref), Stamp(ref)
    steps: list = []
    s = Scheduler(CAPTURE.AGENT, "capture", {"camera": camera, "arm": arm}, debug=True,
                  periods_us={"R_{1,1}": camera_us, "r_{1,1}": camera_us, "E_1": arm_us, "e_{1,1}": arm_us},
                  phases_us={"R_{1,1}": camera_phase_us, "r_{1,1}": camera_phase_us, "c_1": c_phase_us},
                  on_commit=lambda r: steps.append(r) if r.element == "c_1" else None)
    ref.append(s)
    s.run_until(until_us)
    return s, camera, arm, steps


@settings(max_examples=25, deadline=None)
@given(camera_ms=st.sampled_from([20, 40, 50]), camera_phase_ms=st.integers(0, 9),
       arm_ms=st.sampled_from([1, 2, 4]), c_phase_us=st.sampled_from([0, 500, 1000, 1500]))
def test_origin_new_age_and_at_report_the_times_behind_the_values(camera_ms, camera_phase_ms, arm_ms, c_phase_us):
    s, camera, arm, steps = run(camera_ms * 1000, camera_phase_ms * 1000, arm_ms * 1000, c_phase_us)
    previous = None
    checked_at = 0
    for rec in steps:
        mem, now = rec.memory, rec.time_us
        seen = mem["seen"]  # the estimate at instant i: (time of the camera's reading, its number)
        # origin travels with the value: r_{1,1}'s estimate carries its frame's capture time
        assert mem["captured"] == seen[0]
        assert abs(mem["since"] - (now * 1e-6 - seen[0])) < 1e-9
        # the estimate is produced by r_{1,1} at its step, one camera period after the frame (same
        # clock), and is at least that old when c_1 reads it
        assert mem["age"] >= 0 and mem["since"] >= mem["age"] - 1e-9
        assert mem["since"] - mem["age"] <= camera_ms * 1e-3 + 1e-9
        # new: exactly when the estimate differs from the one the previous step saw
        assert mem["fresh"] == (previous is None or seen[1] != previous[1]), (now, seen, previous)
        previous = seen
        # at(^e_x c_{1,1}, origin): the arm's latest reading taken at or before the capture, and
        # one c_1 had received by instant i (history is filled between steps only)
        if mem["arm"] is not None:
            reading = mem["arm"][0]
            assert reading <= seen[0] + 1e-12
            taken = [t * 1e-6 for t in arm.readings if t * 1e-6 <= seen[0] + 1e-12]
            assert abs(reading - max(taken)) < 1e-12, (reading, max(taken))
            assert reading * 1e6 < now  # read before the step at instant i
            checked_at += 1
    assert checked_at > len(steps) // 2  # the 120 ms history reaches back to almost every frame


def test_at_is_none_beyond_the_history_and_before_the_first_value():
    """A frame older than the history (here 120 ms back) finds no arm reading: none, not a guess."""
    s, camera, arm, steps = run(200_000, 0, 2000, 1000, until_us=1_000_000)
    late = [r for r in steps if r.memory["since"] > 0.121]
    assert late and all(r.memory["arm"] is None for r in late)
    early = [r for r in steps if r.memory["since"] < 0.119]
    assert early and all(r.memory["arm"] is not None for r in early)


def test_age_is_what_within_compares_and_the_views_report_origins():
    """age(x) at a step is the scheduler's input_age_us (what `within` compares) at that step."""
    ref: list = []
    ages: list = []
    s = Scheduler(CAPTURE.AGENT, "capture", {"camera": Stamp(ref), "arm": Stamp(ref)}, debug=True,
                  on_commit=lambda r: ages.append((r.memory["age"], s.input_age_us("c_1", slot)))
                  if r.element == "c_1" else None)
    ref.append(s)
    slot = next(k for k, v in CAPTURE.AGENT.element("c_1").buffers.items() if v == "^r_x c_{1,1}")
    s.run_until(200_000)
    assert len(ages) > 90 and all(abs(a - b * 1e-6) < 1e-12 for a, b in ages)
    view = s.elements["c_1"]
    assert view.input_origin_us(slot) == view.inputs[slot][0] * 1e6
    assert view.input_origin_us(slot) < view.input_time_us(slot)


@settings(max_examples=15, deadline=None)
@given(camera_ms=st.sampled_from([20, 40, 50]), camera_phase_ms=st.integers(0, 9),
       arm_ms=st.sampled_from([1, 2, 4]), c_phase_us=st.sampled_from([0, 500, 1000, 1500]))
def test_a_step_given_the_recorded_times_computes_what_the_scheduler_computes(camera_ms, camera_phase_ms, arm_ms,
                                                                              c_phase_us):
    """What a step computed in another process is told (Scheduler.step_times, GivenInputTimes)
    answers new, age, origin and at exactly as the element state does: same outputs and memory."""
    from easpec.runtime.agent import FallbackCounter, GivenInputTimes, StepContext
    ref: list = []
    camera, arm = Stamp(ref), Stamp(ref)
    s = Scheduler(CAPTURE.AGENT, "capture", {"camera": camera, "arm": arm},
                  periods_us={"R_{1,1}": camera_ms * 1000, "r_{1,1}": camera_ms * 1000, "E_1": arm_ms * 1000,
                              "e_{1,1}": arm_ms * 1000},
                  phases_us={"R_{1,1}": camera_phase_ms * 1000, "r_{1,1}": camera_phase_ms * 1000, "c_1": c_phase_us})
    ref.append(s)
    compared = []

    def wrapper(view, slot, fn):
        if view.symbol != "c_1":
            return fn

        def both(x, m, ctx):
            got = fn(x, m, ctx)
            times = s.step_times(view.slot)
            given = fn(x, m, StepContext(ctx.period, FallbackCounter(), None, ctx.now_us, GivenInputTimes(times)))
            assert repr(given) == repr(got), (ctx.now_us, times)
            compared.append(len(times))
            return got
        return both
    s.wrap_steps(wrapper)
    s.run_until(300_000)
    assert len(compared) > 100 and all(n > 0 for n in compared)
