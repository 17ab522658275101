"""Agents linked through transmission buffers, run as one system (runtime/system.py) on the real
Scheduler: the i -> i+1 rule and `within` limits hold across agents, each agent keeps its own
clocks, and the composition refuses what does not fit. Then the paper's system: a_1 with the
conveyor agent a_2 (spec/a2.spec) against the MuJoCo world."""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import PAPER_WORLD, ROOT

from easpec.harness.cli import main as spec_run
from easpec.harness.loader import load_agent_module
from easpec.runtime.agent import Transmission
from easpec.runtime.scheduler import Scheduler
from easpec.runtime.system import CompositionError, compose

AGENTS = load_agent_module(ROOT / "tests" / "specs" / "agents.spec")
A1, A2 = AGENTS.MODULES


def commits(system, until_us: int, **kw) -> tuple[Scheduler, list]:
    records: list = []
    s = Scheduler(system, "count", on_commit=records.append, debug=True, **kw)
    s.run_until(until_us)
    return s, records


def test_a_directory_of_agents_loads_as_one_system_linked_by_the_notation():
    system = AGENTS.AGENT
    assert [a.name for a in system.members] == ["a_1", "a_2"]
    assert set(system.links) >= {  # ^T_y c_{2,1} feeds ^T_x c_{1,2} and back
        *[ln for ln in system.links if (ln.producer, ln.consumer) in (("c_2", "c_1"), ("c_1", "c_2"))]}
    assert {(ln.producer, ln.producer_buffer, ln.consumer, ln.consumer_buffer) for ln in system.links} == {
        ("c_2", "T_y_1", "c_1", "T_x_2"), ("c_1", "T_y_2", "c_2", "T_x_1")}
    assert system.transmissions == ()  # nothing left open
    assert A1.AGENT.transmissions == (Transmission("c_1", "T_x_2", "input", "a_2", "c_2", "T_y_1"),
                                      Transmission("c_1", "T_y_2", "output", "a_2", "c_2", "T_x_1"))
    assert system.agent_of("c_2").name == "a_2" and system.agent_of("c_1") is system.members[0]


def _last_before(times: list[int], t: int) -> int | None:
    """Index of the last time strictly before t."""
    earlier = [k for k, x in enumerate(times) if x < t]
    return earlier[-1] if earlier else None


@pytest.mark.parametrize("offset_us", [0, 500])
def test_across_agents_a_value_of_step_i_is_seen_strictly_later_and_within_holds(offset_us):
    s, records = commits(compose([A1.AGENT, A2.AGENT], clock_offsets_us={"a_2": offset_us}), 60_000)
    c1 = [r for r in records if r.element == "c_1"]
    c2 = [r for r in records if r.element == "c_2"]
    # own clocks: c_1 every 2 ms from 0, c_2 every 3 ms from 1 ms (+ the agent's offset)
    assert [r.time_us for r in c1] == list(range(0, 60_001, 2000))
    assert [r.time_us for r in c2] == list(range(1000 + offset_us, 60_001, 3000))
    t2 = [r.time_us for r in c2]
    stale = 0
    for r in c1:
        k = _last_before(t2, r.time_us)  # the last c_2 step committed strictly before this step
        if k is None:
            expected = -1
        elif r.time_us - t2[k] > 2000:  # within 2 ms: an older count reads as none
            expected, stale = -1, stale + 1
        else:
            expected = k  # c_2's k-th step (from 0) sent its count n^i = k
        assert r.memory["got"] == expected, r
    assert stale > 0 and s.stale_by_input[("c_1", "T_x_2")] == stale
    t1 = [r.time_us for r in c1]
    for r in c2:  # and the other way, no age limit
        k = _last_before(t1, r.time_us)
        assert r.memory["got"] == (-1 if k is None else k)


def test_same_instant_commits_of_two_agents_do_not_see_each_other():
    _, records = commits(compose([A1.AGENT, A2.AGENT]), 20_000)
    at_4ms = {r.element: r for r in records if r.time_us == 4000}
    assert set(at_4ms) == {"c_1", "c_2"}  # both due at 4 ms
    assert at_4ms["c_2"].memory["got"] == 1  # c_1's count committed at 2 ms, not the one of 4 ms
    assert at_4ms["c_1"].memory["got"] == -1  # c_2's count of 1 ms is 3 ms old: over its 2 ms limit


def test_an_agent_alone_keeps_its_transmission_buffers_open_and_empty():
    system = compose([A1.AGENT])
    assert {t.buffer for t in system.transmissions} == {"T_x_2", "T_y_2"}
    _, records = commits(system, 10_000)
    assert all(r.memory["got"] == -1 for r in records)


def test_behaviours_are_chosen_per_agent():
    system = AGENTS.AGENT
    assert Scheduler(system, "count").behaviours == {"c_1": "count", "c_2": "count"}
    assert Scheduler(system, "count", behaviours={"a_2": "idle"}).behaviours == {"c_1": "count", "c_2": "idle"}
    assert Scheduler(system, "idle").behaviours == {"c_1": "count", "c_2": "idle"}  # c_1 has no idle: its first
    with pytest.raises(ValueError, match="a_3"):
        Scheduler(system, "count", behaviours={"a_3": "idle"})
    with pytest.raises(ValueError, match="c_1 has no behaviour or task 'idle'"):
        Scheduler(system, "count", behaviours={"c_1": "idle"})


def test_composition_refuses_what_does_not_fit():
    with pytest.raises(CompositionError, match="twice"):
        compose([A1.AGENT, A1.AGENT])
    clash = replace(A2.AGENT, elements=tuple(replace(e, slot="c_1") for e in A2.AGENT.elements))
    with pytest.raises(CompositionError, match="unique across the agents"):
        compose([A1.AGENT, clash])
    deaf = replace(A2.AGENT, transmissions=tuple(t for t in A2.AGENT.transmissions if t.direction == "input"))
    with pytest.raises(CompositionError, match="T_y_1"):
        compose([A1.AGENT, deaf])
    with pytest.raises(CompositionError, match="a_9"):
        compose([A1.AGENT, A2.AGENT], clock_offsets_us={"a_9": 1})


# ---- the paper's system: a_1 and the conveyor a_2 ----------------------------------------------
def _run(tmp_path, *args: str) -> dict:
    out = tmp_path / "out"
    assert spec_run([*args, "--out", str(out), "--no-plot", "-q"]) == 0
    return json.loads((out / "metrics.json").read_text()) | {"trace": dict(np.load(out / "trace.npz"))}


def test_spec_runs_both_agents_and_a_2_moves_the_conveyor_as_the_script_did(tmp_path, in_root):
    both = _run(tmp_path / "both", "spec/", "-b", "pb_eol_eih", "--duration", "2.5", "--settle", "0.5")
    alone = _run(tmp_path / "alone", "spec/a1.spec", "-b", "pb_eol_eih", "--duration", "2.5", "--settle", "0.5")
    assert both["machines"] == {} and alone["machines"] == {"conveyor": {"amplitude": 0.1, "frequency": 0.1}}
    t = both["trace"]["time"]
    law = 0.1 * (1 - np.cos(2 * math.pi * 0.1 * t))  # x(t), as a_2's memory says (the drive lags it ~1 ms)
    assert np.max(np.abs(both["trace"]["conveyor"] - law)) < 1e-4
    assert np.max(np.abs(both["trace"]["conveyor"] - alone["trace"]["conveyor"])) < 5e-6  # as the script did
    assert abs(both["rms_error_m"] - alone["rms_error_m"]) < 2e-4


def test_scripted_machine_options_are_refused_when_an_agent_drives_the_machine(tmp_path, in_root, capsys):
    out = tmp_path / "out"
    assert spec_run(["spec/", "-b", "pb_eol_eih", "--duration", "0.1", "--settle", "0", "--amplitude", "0.2", "--out", str(out),
                     "-q", "--no-plot"]) == 1
    assert "--amplitude" in capsys.readouterr().err


@pytest.mark.slow
def test_twenty_seconds_of_both_agents_give_the_papers_figures(tmp_path, in_root):
    """The figures of README (20 s, after 2 s): a_2 driving the conveyor changes them by < 0.2 mm."""
    eih = _run(tmp_path / "eih", "spec/", "-b", "pb_eol_eih")
    sac = _run(tmp_path / "sac", "spec/", "-b", "pb_eol_sac")
    # a_1 alone (spec/a1.spec, the scripted conveyor): 4.28 / 5.81 mm and 5.14 / 7.59 mm (README)
    assert eih["rms_error_m"] == pytest.approx(4.28e-3, abs=2e-4) and eih["max_error_m"] == pytest.approx(5.81e-3, abs=2e-4)
    assert sac["rms_error_m"] == pytest.approx(5.14e-3, abs=2e-4) and sac["max_error_m"] == pytest.approx(7.59e-3, abs=2e-4)
    ff = _run(tmp_path / "ff", "spec/", "-b", "pb_eol_eih_ff")
    assert ff["rms_error_m"] < 0.5 * eih["rms_error_m"] and ff["target_lost_frames"] == 0


def test_the_frame_error_at_the_boundary_names_the_calibration(tmp_path):
    from easpec.compiler.driver import compile_paths

    a1 = (ROOT / "spec" / "a1.spec").read_text(encoding="utf-8").replace(
        "position : P[a_2.0 <- a_2.O_c]", "position : P[0 <- O_c]")
    (tmp_path / "a1.spec").write_text(a1, encoding="utf-8")
    (tmp_path / "a2.spec").write_text((ROOT / "spec" / "a2.spec").read_text(encoding="utf-8"), encoding="utf-8")
    result = compile_paths([tmp_path / "a1.spec", tmp_path / "a2.spec"], generate=False)
    [d] = [d for d in result.diagnostics if d.code == "frame"]
    assert "^T_x c_{1,2}" in d.message and "P[a_2.0 <- a_2.O_c]" in d.message
    assert "T[0 <- a_2.0]" in d.hint
    # compiled alone, a_1's transmission buffer leads outside the unit: no diagnostic about it
    alone = compile_paths([tmp_path / "a1.spec"], generate=False)
    assert alone.ok and not [d for d in alone.diagnostics if d.code in ("frame", "link-missing", "unconnected")]


def test_a_drive_on_a_machine_s_joint_replaces_the_machine_only_when_bound():
    from easpec.runtime.world.scene import SceneOptions, World

    with World(SceneOptions(), PAPER_WORLD) as scripted:
        assert "conveyor" in scripted.machines and "conveyor" not in scripted.drives
        assert "conveyor" not in scripted.device_names
    with World(SceneOptions(bound_devices=frozenset({"conveyor", "irp6"})), PAPER_WORLD) as driven:
        assert driven.machines == {} and "conveyor" in driven.drives and "conveyor" in driven.device_names


def test_a_behaviour_fed_by_another_agent_may_be_measured_without_a_camera(in_root):
    """A tracking metric needs what the behaviour tracks from: a virtual receptor, or what another
    agent sends (its transmission buffers). pb_eol_eih_ff reads a_2's carrier velocity;
    pb_eol_eih reads nothing of a_2, and a_1 alone has no other agent."""
    from easpec.harness.experiment import _fed_by_another_agent

    system = load_agent_module(ROOT / "spec").AGENT
    devices = {e.device: _Still() for e in system.elements if e.device}
    assert _fed_by_another_agent(Scheduler(system, "pb_eol_eih_ff", devices))
    assert not _fed_by_another_agent(Scheduler(system, "pb_eol_eih", devices))
    alone = system.members[0]
    assert not _fed_by_another_agent(Scheduler(alone, "pb_eol_eih_ff", {e.device: _Still() for e in alone.elements
                                                                         if e.device}))


class _Still:
    def read(self):
        return None

    def write(self, value) -> None:
        pass
