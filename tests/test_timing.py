"""The timing report (compiler/timing.py): the hop formulas against brute-force enumeration, the
chain bounds against the real Scheduler on generated code, the chains of the paper's spec (golden
text and JSON), and the closed loop: ages measured at run time lie within the static bounds."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import operations_for_tests
import pytest
from conftest import ROOT, check_golden
from hypothesis import given, settings
from hypothesis import strategies as st

from easpec.compiler.cli import main
from easpec.compiler.diagnostics import DiagnosticSink
from easpec.compiler.driver import compile_paths
from easpec.compiler.timing import (
    BehaviourDataflow,
    chain_bounds,
    hop_age_bounds,
    reads_per_value,
    render_timing_json,
    render_timing_text,
    system_of,
    timing_of,
    timing_report,
)
from easpec.harness.loader import load_agent_module
from easpec.runtime.plan import Clock
from easpec.runtime.scheduler import Scheduler

GOLDEN = ROOT / "tests" / "golden" / "timing"
CHAIN_SPEC = ROOT / "tests" / "specs" / "chain.spec"
with operations_for_tests.allowed():
    CHAIN = load_agent_module(CHAIN_SPEC)
#: chain.spec's elements in chain order
CHAIN_PATH = ("R_1_1", "r_1_1", "c_1", "e_1_1", "E_1")

clocks = st.builds(lambda p, f: Clock(p * 1000, f * 500), st.integers(1, 6), st.integers(0, 12))


def _brute_hop(producer: Clock, consumer: Clock) -> tuple[set[int], set[int]]:
    """Ages at, and reads per value over, consumer ticks far from the start (several hyperperiods)."""
    hyper = math.lcm(producer.period_us, consumer.period_us)
    start = 10 * hyper + producer.phase_us + consumer.phase_us
    ticks = [consumer.phase_us + k * consumer.period_us for k in range(3 * hyper // consumer.period_us + 1)]
    ticks = [t + start // consumer.period_us * consumer.period_us for t in ticks]
    seen = [producer.last_tick_before(t) for t in ticks]
    ages = {t - p for t, p in zip(ticks, seen)}
    first, last = min(seen), max(seen)  # the values in between were readable all their life
    values = range(first + producer.period_us, last, producer.period_us)
    reads = [sum(1 for s in seen if s == p) for p in values]  # 0: a value no tick read
    return ages, set(reads)


@settings(max_examples=300, deadline=None)
@given(producer=clocks, consumer=clocks)
def test_the_hop_formulas_match_enumeration(producer, consumer):
    ages, reads = _brute_hop(producer, consumer)
    assert hop_age_bounds(producer, consumer) == (min(ages), max(ages))
    assert reads_per_value(producer, consumer) == (min(reads), max(reads))


@settings(max_examples=200, deadline=None)
@given(chain=st.lists(clocks, min_size=2, max_size=5))
def test_the_chain_lies_between_the_sums_of_its_hops(chain):
    b = chain_bounds(chain)
    hops = [hop_age_bounds(p, c) for p, c in zip(chain, chain[1:])]
    assert sum(h[0] for h in hops) <= b.min_us <= b.max_us <= sum(h[1] for h in hops)
    assert b.exact and b.min_ticks <= b.max_ticks


def test_the_sums_are_not_always_attained():
    """Why the chain is enumerated: hops are coupled through the clocks they share."""
    chain = [Clock(2000, 0), Clock(3000, 0), Clock(2000, 1000)]
    b = chain_bounds(chain)
    hops = [hop_age_bounds(p, c) for p, c in zip(chain, chain[1:])]
    assert (b.min_us, b.max_us) != (sum(h[0] for h in hops), sum(h[1] for h in hops))


@pytest.mark.parametrize("chain, expected", [
    # one clock for all: each hop waits one whole period
    ([Clock(1000)] * 5, (4000, 4000, 4, 4)),
    # staggered by 0.2 ms: each hop waits 0.2 ms, the command lands on the next effector tick
    ([Clock(1000, 200 * k) for k in range(5)], (800, 800, 1, 1)),
    # the paper's clocks: camera and receptor 40 ms, c_1 2 ms phase 1 ms, e_{1,1} and E_1 2 ms
    ([Clock(40000), Clock(40000), Clock(2000, 1000), Clock(2000), Clock(2000)], (44000, 82000, 22, 41)),
    # a slow consumer of a fast producer: the age is at most the consumer's wait for a fresh value
    ([Clock(1000), Clock(10000, 500)], (500, 500, 1, 1)),
])
def test_chosen_chains(chain, expected):
    b = chain_bounds(chain)
    assert (b.min_us, b.max_us, b.min_ticks, b.max_ticks) == expected and b.exact


def test_a_huge_hyperperiod_gives_the_sums_of_the_hops():
    chain = [Clock(999_983), Clock(1_000_003), Clock(999_979)]
    b = chain_bounds(chain)
    hops = [hop_age_bounds(p, c) for p, c in zip(chain, chain[1:])]
    assert not b.exact
    assert (b.min_us, b.max_us) == (sum(h[0] for h in hops), sum(h[1] for h in hops))
    assert b.min_ticks <= b.min_us // 999_979 and b.max_ticks * 999_979 >= b.max_us


class StampDevice:
    """A device whose reading is the time it was taken and which records the commands it gets."""

    def __init__(self, scheduler: list) -> None:
        self.scheduler = scheduler
        self.commands: list[tuple[int, int]] = []  # (time applied, time of the sensor reading)

    def read(self) -> np.ndarray:
        return np.array([float(self.scheduler[0].time_us if self.scheduler else 0), 0.0])

    def write(self, value) -> None:
        self.commands.append((self.scheduler[0].time_us, int(value[0])))


def _run_chain(behaviour: str, chain: list[Clock], until_us: int) -> StampDevice:
    """chain.spec under ``behaviour`` with the elements of CHAIN_PATH on ``chain``'s clocks, run on
    the real Scheduler until ``until_us``: the actuator, with the commands it got."""
    ref: list = []
    sensor, actuator = StampDevice(ref), StampDevice(ref)
    s = Scheduler(CHAIN.AGENT, behaviour, {"sensor": sensor, "actuator": actuator}, debug=True,
                  periods_us={slot: c.period_us for slot, c in zip(CHAIN_PATH, chain)},
                  phases_us={slot: c.phase_us for slot, c in zip(CHAIN_PATH, chain)})
    ref.append(s)
    s.run_until(until_us)
    return actuator


@settings(max_examples=40, deadline=None)
@given(chain=st.lists(clocks, min_size=5, max_size=5))
def test_the_bounds_are_what_the_scheduler_does(chain):
    """chain.spec under chosen periods and phases: every command E_1 applies after the steady start
    carries sensor data whose age lies within the bounds, and both bounds occur."""
    b = chain_bounds(chain)
    hyper = math.lcm(*(c.period_us for c in chain))
    actuator = _run_chain("relay", chain, b.steady_from_us + 2 * hyper)
    effector = chain[-1]
    ages = [t - t0 for t, t0 in actuator.commands if t >= b.steady_from_us]
    ticks = [(t - effector.phase_us) // effector.period_us - (t0 - effector.phase_us) // effector.period_us
             for t, t0 in actuator.commands if t >= b.steady_from_us]
    assert len(ages) >= 2 * hyper // effector.period_us
    assert (min(ages), max(ages)) == (b.min_us, b.max_us)
    assert (min(ticks), max(ticks)) == (b.min_ticks, b.max_ticks)


@settings(max_examples=30, deadline=None)
@given(chain=st.lists(clocks, min_size=5, max_size=5))
def test_a_memory_hop_is_one_tick_of_its_element(chain):
    """relay_held passes the data through c_1's memory: the ages the scheduler gives are the bounds
    of the chain with c_1's clock once more after it."""
    b = chain_bounds(chain[:3] + [chain[2]] + chain[3:])
    hyper = math.lcm(*(c.period_us for c in chain))
    actuator = _run_chain("relay_held", chain, b.steady_from_us + 2 * hyper)
    ages = [t - t0 for t, t0 in actuator.commands if t >= b.steady_from_us]
    assert len(ages) >= 2 * hyper // chain[-1].period_us
    assert (min(ages), max(ages)) == (b.min_us, b.max_us)


def test_the_report_follows_memory(in_root):
    """The report's chain of relay_held names the memory field, and its bounds are one c_1 period
    later than relay's."""
    [report], _ = timing_of(compile_paths([CHAIN_SPEC.relative_to(ROOT)], generate=False))
    chains = {c.behaviour: c for c in report.chains}
    direct, held = chains["relay"], chains["relay_held"]
    assert held.path == direct.path
    assert [h.buffer for h in held.hops] == [h.buffer for h in direct.hops][:2] + ["^c c_1.held"] + \
        [h.buffer for h in direct.hops][2:]
    assert (held.bounds.min_us, held.bounds.max_us) == (direct.bounds.min_us + 2000, direct.bounds.max_us + 2000)


def test_the_first_commands_may_be_fresher(in_root):
    """Before the steady start the devices' readings at instant 0 reach their consumers before any
    step (the scheduler primes them): the bounds are stated from ``steady_from``."""
    ref: list = []
    sensor, actuator = StampDevice(ref), StampDevice(ref)
    s = Scheduler(CHAIN.AGENT, "relay", {"sensor": sensor, "actuator": actuator})
    ref.append(s)
    s.run_until(100_000)
    [chain] = [c for c in timing_of(compile_paths([CHAIN_SPEC.relative_to(ROOT)], generate=False))[0][0].chains
               if c.behaviour == "relay"]
    early = [t - t0 for t, t0 in actuator.commands if t < chain.bounds.steady_from_us]
    assert early and min(early) < chain.bounds.min_us


def test_the_paper_s_chains(in_root):
    result = compile_paths([Path("spec/a1.spec")], generate=False)
    [report], diagnostics = timing_of(result)
    chains = {c.behaviour: c for c in report.chains}
    assert report.behaviours == ("position", "pb_eol_sac", "pb_eol_sac_predictive", "pb_eol_eih_predictive",
                                 "pb_eol_eih", "pb_eol_eih_ff")
    # position has no receptor; pb_eol_eih_ff's chain is pb_eol_eih's (what a_2 sends comes from no
    # receptor of a_1); the predictive servos' data waits one tick of c_1 in its memory (the filter's state)
    assert set(chains) == {"pb_eol_sac", "pb_eol_eih", "pb_eol_eih_ff", "pb_eol_sac_predictive",
                           "pb_eol_eih_predictive"} and len(report.chains) == 5
    predictive = chains["pb_eol_eih_predictive"]
    assert predictive.path == ("R_{1,2}", "r_{1,4}", "c_1", "e_{1,1}", "E_1")
    assert [h.producer == h.consumer == "c_1" and h.buffer.startswith("^c c_1.") for h in predictive.hops] == \
        [False, False, True, False, False]
    assert (predictive.bounds.min_us, predictive.bounds.max_us) == (46_000, 84_000)
    assert chains["pb_eol_eih_ff"].path == chains["pb_eol_eih"].path
    eih = chains["pb_eol_eih"]
    assert eih.path == ("R_{1,2}", "r_{1,2}", "c_1", "e_{1,1}", "E_1")
    assert chains["pb_eol_sac"].path == ("R_{1,1}", "r_{1,1}", "c_1", "e_{1,1}", "E_1")
    b = eih.bounds
    assert (b.min_us, b.max_us, b.min_ticks, b.max_ticks, b.exact) == (44_000, 82_000, 22, 41, True)
    # c_1 (every 2 ms) reads the receptors' outputs (every 40 ms): its four inputs from r_{1,1} ... r_{1,4}
    lines = Path("spec/a1.spec").read_text().splitlines()
    inputs = {n for n, text in enumerate(lines, 1) if text.lstrip().startswith("input  ^r_x c_{1,")}
    assert len(inputs) == 4
    assert {(d.code, d.span.line) for d in diagnostics} == {("oversampling", n) for n in inputs}


def test_the_paper_s_task_guards(in_root):
    """track_ball's guards, at c_1's ticks: position's terminal reads ^r_x c_{1,1} (the SAC camera's
    chain up to c_1) and ^e_x c_{1,1} (the encoders: no receptor); the other two ^r_x c_{1,2}."""
    [report], _ = timing_of(compile_paths([Path("spec/a1.spec")], generate=False))
    [task] = report.tasks
    assert (task.element, task.name, task.states) == ("c_1", "track_ball", ("position", "pb_eol_sac", "pb_eol_eih"))
    assert set(task.states) <= set(report.behaviours)
    assert [(g.transition, g.reads) for g in task.guards] == [
        ("position -> pb_eol_sac", ("^e_x c_{1,1}", "^r_x c_{1,1}")),
        ("pb_eol_sac -> pb_eol_eih", ("^r_x c_{1,2}",)), ("pb_eol_eih -> pb_eol_sac", ("^r_x c_{1,2}",))]
    paths = [(c.transition, c.reads, c.path, c.bounds.min_us, c.bounds.max_us) for c in report.guards]
    assert paths == [
        ("position -> pb_eol_sac", "^r_x c_{1,1}", ("R_{1,1}", "r_{1,1}", "c_1"), 41_000, 79_000),
        ("pb_eol_sac -> pb_eol_eih", "^r_x c_{1,2}", ("R_{1,2}", "r_{1,2}", "c_1"), 41_000, 79_000),
        ("pb_eol_eih -> pb_eol_sac", "^r_x c_{1,2}", ("R_{1,2}", "r_{1,2}", "c_1"), 41_000, 79_000)]
    assert all(c.kind == "guard" and c.effector_period_us == 2000 for c in report.guards)


def test_the_paper_s_system(in_root):
    """spec/ compiled together: what a_2 sends reaches E_1 under pb_eol_eih_ff (from c_2: a_2
    has no receptor), 5 ms after c_2's step; c_2 and c_1 tick together, so ^T_x c_{1,2} holds
    values 2 ms old and within 20 ms holds."""
    reports, diagnostics = timing_of(compile_paths([Path("spec/a1.spec"), Path("spec/a2.spec")], generate=False))
    a1 = next(r for r in reports if str(r.agent.symbol) == "a_1")
    [sent] = [c for c in a1.chains if c.source == "transmission"]
    assert (sent.behaviour, sent.path, sent.agents) == ("pb_eol_eih_ff", ("c_2", "c_1", "e_{1,1}", "E_1"),
                                                        (("a_2", "convey"),))
    assert (sent.bounds.min_us, sent.bounds.max_us, sent.hops[0].min_age_us, sent.hops[0].max_age_us) == \
        (5000, 5000, 2000, 2000)
    assert {d.code for d in diagnostics} == {"oversampling"}


def test_only_running_functions_count(in_root):
    """The elements the report treats as idle are the scheduler's, behaviour by behaviour, and
    a buffer no running function reads carries no chain."""
    a1 = load_agent_module(ROOT / "spec")
    result = compile_paths([Path("spec/a1.spec")], generate=False)
    [report], _ = timing_of(result)

    for name in report.behaviours:
        assert BehaviourDataflow(report.agent, name).idle == _scheduler_idle(a1.AGENT, name), name
    # in pb_eol_eih, c_1 reads r_{1,2} and not r_{1,1}: the stand-alone camera is idle
    assert BehaviourDataflow(report.agent, "pb_eol_eih").idle == {"R_1_1", "r_1_1", "r_1_3", "r_1_4"}


class _Silent:
    def read(self):
        return None

    def write(self, value) -> None:
        pass


def _scheduler_idle(agent, behaviour: str) -> set[str]:
    """The scheduler's idle set (devices that read nothing: no step is run)."""
    devices = {e.device: _Silent() for e in agent.elements if e.device}
    return set(Scheduler(agent, behaviour, devices).idle)


@pytest.mark.parametrize("fmt", ["text", "json"])
def test_golden_report_of_the_paper_s_spec(fmt, in_root, capsys, update_golden):
    args = ["--timing", "spec/"] + (["--diagnostics-format", "json"] if fmt == "json" else [])
    assert main(args) == 0
    out, err = capsys.readouterr()
    check_golden(GOLDEN / f"a1.{'txt' if fmt == 'text' else 'json'}", out, update_golden)
    if fmt == "json":
        chains = json.loads(out)
        assert all({"behaviour", "receptor", "effector", "path", "min_ms", "max_ms", "min_ticks",
                    "max_ticks"} <= set(c) for c in chains)
        assert {d["code"] for d in json.loads(err)["diagnostics"]} == {"oversampling"}
    assert not list(Path("generated").glob("*.tmp"))


def test_timing_writes_no_module(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.spec").write_bytes(CHAIN_SPEC.read_bytes())
    assert main(["--timing", "a.spec"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.spec"]


def test_timing_of_a_spec_with_errors_reports_no_chain(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.spec").write_text(CHAIN_SPEC.read_text().replace("period 40 ms\n    input", "input"))
    assert main(["--timing", "--diagnostics-format", "json", "a.spec"]) == 1
    out, err = capsys.readouterr()
    assert json.loads(out) == [] and "period" in {d["code"] for d in json.loads(err)["diagnostics"]}


class ProvenanceProbe:
    """Follows each effector command back to the sensor reading behind it, from the scheduler's
    read-only views: after every transport it notes the production times of every element's
    inputs (what its next step reads), and when an element's step count moves, what it read."""

    def __init__(self, scheduler: Scheduler) -> None:
        self.read_at: dict[tuple[str, int], dict[str, int | None]] = {}  # (element, tick) -> input times
        self._pending = {slot: self._input_times(v) for slot, v in scheduler.elements.items()}
        self._steps = {slot: v.step for slot, v in scheduler.elements.items()}
        scheduler.add_after_transport(self.after_transport)

    @staticmethod
    def _input_times(view) -> dict[str, int | None]:
        return {b: view.input_time_us(b) for b in view.inputs}

    def after_transport(self, scheduler: Scheduler) -> None:
        for slot, view in scheduler.elements.items():
            if view.step != self._steps[slot]:
                self._steps[slot] = view.step
                self.read_at[(slot, scheduler.time_us)] = self._pending[slot]
            self._pending[slot] = self._input_times(view)

    def ages(self, links: list[tuple[str, str]]) -> list[tuple[int, int]]:
        """(effector tick, time of the sensor reading) of every command, following ``links``
        (consumer slot, its input buffer slot) from the effector back to the receptor's consumer."""
        effector = links[0][0]
        out = []
        for (slot, t_n), _ in sorted(self.read_at.items(), key=lambda kv: kv[0][1]):
            if slot != effector:
                continue
            t: int | None = t_n
            for consumer, buffer in links:
                seen = self.read_at.get((consumer, t)) if t is not None else None
                t = seen.get(buffer) if seen else None
                if t is None or t < 0:
                    break
            if t is not None and t >= 0:
                out.append((t_n, t))
        return out


def test_closed_loop_ages_lie_within_the_static_bounds(in_root):
    """pb_eol_eih against the MuJoCo world for 2 s: the age of the eye-in-hand frame behind every
    motor command E_1 applies after the steady start lies within the report's bounds, and both
    bounds occur (they are exact)."""
    from easpec.harness.experiment import RunOptions, run_experiment

    a1 = load_agent_module(ROOT / "spec")
    [report], _ = timing_of(compile_paths([Path("spec/a1.spec")], generate=False))
    [chain] = [c for c in report.chains if c.behaviour == "pb_eol_eih"]
    agent = a1.AGENT
    slots = [agent.element(symbol).slot for symbol in chain.path]
    links = []  # from the effector back: (consumer, its input buffer from the producer)
    for hop, consumer in zip(reversed(chain.hops), reversed(slots[1:])):
        buffers = {symbol: slot for slot, symbol in agent.element(consumer).buffers.items()}
        links.append((consumer, buffers[hop.buffer]))
    probes: list[ProvenanceProbe] = []
    run_experiment(a1, RunOptions("pb_eol_eih", duration_s=2.0, settle_s=0.5),
                   on_scheduler=lambda s: probes.append(ProvenanceProbe(s)))
    b = chain.bounds
    measured = [(t, t - t0) for t, t0 in probes[0].ages(links) if t >= b.steady_from_us]
    assert len(measured) >= 900  # E_1 ticks every 2 ms
    ages = [age for _, age in measured]
    assert b.min_us <= min(ages) and max(ages) <= b.max_us, (min(ages), max(ages))
    assert (min(ages), max(ages)) == (b.min_us, b.max_us)
    clock = Clock(chain.effector_period_us, agent.element(slots[-1]).phase_us)
    ticks = [(t - clock.phase_us) // clock.period_us - (t - age - clock.phase_us) // clock.period_us
             for t, age in measured]
    assert (min(ticks), max(ticks)) == (b.min_ticks, b.max_ticks)


# ---- tasks and links between agents ----
#: two agents in one file: R_{2,1}'s reading travels r_{2,1} -> c_2 -> (transmission) -> c_1 ->
#: e_{1,1} -> E_1 unchanged under sense; under count c_2 sends a value of its memory instead.
#: c_1's task reads the transmission in its guards (hold -> relay never fires: k stays 0).
SYSTEM_TEXT = """\
library testing = operations_for_tests
operation stamp(reading: vector[2]) -> vector[2] = testing.pass_through

agent a_1 {
  control subsystem c_1 {
    period 2 ms phase 1 ms
    input  ^T_x c_{1,2} : optional[vector[2]]
    output ^e_y c_{1,1} : vector[2]
    memory ^c c_1 { k : int = 0 }
    function ^{c,e}f_{1,1} { ^e_y c_{1,1}^{i+1} = ^T_x c_{1,2}^i ?? [-1, 0] }
    function ^{c,e}f_{1,2} { ^e_y c_{1,1}^{i+1} = [-1, 0] }
    behaviour relay { ^{c,e}f_{1,1} }
    behaviour hold { ^{c,e}f_{1,2} }
    task wait {
      initial hold
      hold -> relay when ^T_x c_{1,2} is not none and ^c c_1.k < 0
      relay -> hold when ^T_x c_{1,2} is none
    }
  }
  virtual effector e_{1,1} {
    period 2 ms
    input  ^c_x e_{1,1} : vector[2]
    output ^E_y e_{1,1} : vector[2]
    function ^{e,E}f_{1,1} { ^E_y e_{1,1}^{i+1} = ^c_x e_{1,1}^i }
  }
  real effector E_1 {
    device "actuator"
    period 2 ms
    input  ^e_x E_{1,1} : vector[2]
  }
}

agent a_2 {
  real receptor R_{2,1} {
    device "sensor"
    period 40 ms
    output ^r_y R_{2,1,1} : vector[2]
  }
  virtual receptor r_{2,1} {
    period 40 ms
    input  ^R_x r_{2,1,1} : vector[2]
    output ^c_y r_{2,1}   : vector[2]
    function ^{r,c}f_{2,1} { ^c_y r_{2,1}^{i+1} = stamp(^R_x r_{2,1,1}^i) }
  }
  control subsystem c_2 {
    period 4 ms
    input  ^r_x c_{2,1} : optional[vector[2]]
    output ^T_y c_{2,1} : vector[2]
    memory ^c c_2 { n : vector[2] = [-2, 0] }
    function ^{c,T}f_{2,1} { ^T_y c_{2,1}^{i+1} = ^r_x c_{2,1}^i ?? [-1, 0] }
    function ^{c,T}f_{2,2} { ^T_y c_{2,1}^{i+1} = ^c c_2^i.n }
    behaviour sense { ^{c,T}f_{2,1} }
    behaviour count { ^{c,T}f_{2,2} }
  }
}
"""
#: the system's chain, receptor first, and the elements of a_2 on it
SYSTEM_PATH = ("R_2_1", "r_2_1", "c_2", "c_1", "e_1_1", "E_1")
OF_A2 = ("R_2_1", "r_2_1", "c_2")
AGENTS_SPEC = ROOT / "tests" / "specs" / "agents.spec"


@pytest.fixture(scope="module")
def system_spec(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("system") / "system.spec"
    path.write_text(SYSTEM_TEXT)
    return path


def _reports(path: Path, **kw) -> dict[str, object]:
    reports, _ = timing_of(compile_paths([path], generate=False), **kw)
    return {str(r.agent.symbol): r for r in reports}


def test_a_chain_crosses_agents_compiled_together(system_spec):
    """Compiled together, a_2's receptor reaches a_1's effector through the transmission buffer,
    under the behaviour of a_2 that passes the reading on; under the other, the chain starts at
    c_2 (what a_2 sent). Each hop is the hop formula, the chain the enumeration of its clocks."""
    result = compile_paths([system_spec], generate=False)
    [a1, a2] = [a for cs in result.checked for a in cs.agents]
    report = timing_report(a1, system=system_of([a1, a2]))
    relay = [c for c in report.chains if c.behaviour == "relay"]
    assert [(c.path, c.source, c.agents) for c in relay] == [
        (("R_{2,1}", "r_{2,1}", "c_2", "c_1", "e_{1,1}", "E_1"), "receptor", (("a_2", "sense"),)),
        (("c_2", "c_1", "e_{1,1}", "E_1"), "transmission", (("a_2", "count"),))]
    clocks = [Clock(40000), Clock(40000), Clock(4000), Clock(2000, 1000), Clock(2000), Clock(2000)]
    assert relay[0].bounds == chain_bounds(clocks) and relay[1].bounds == chain_bounds(clocks[2:])
    between = relay[0].hops[2]
    assert (between.producer, between.consumer, between.buffer) == ("c_2", "c_1", "^T_x c_{1,2}")
    assert (between.min_age_us, between.max_age_us) == hop_age_bounds(Clock(4000), Clock(2000, 1000))
    # alone, a_1's transmission input has no producer: no chain, as before
    alone = timing_report(a1)
    assert not alone.chains and not alone.guards
    json_chains = json.loads(render_timing_json([report]))
    assert {c["kind"] for c in json_chains} == {"command", "guard"}
    assert json_chains[0]["receptor"] == "R_{2,1}" and json_chains[1]["receptor"] is None
    assert json_chains[1]["source"] == "transmission" and json_chains[1]["source_element"] == "c_2"


def test_guards_read_chains_of_their_own(system_spec):
    """Each guard of c_1's task, for each input buffer it reads, has the chains to that read,
    ending at c_1's clock, whatever the state it leaves reads (hold reads nothing)."""
    report = _reports(system_spec)["a_1"]
    [task] = report.tasks
    assert (task.element, task.name, task.states, task.period_us) == ("c_1", "wait", ("hold", "relay"), 2000)
    assert [(g.transition, g.reads) for g in task.guards] == [("hold -> relay", ("^T_x c_{1,2}",)),
                                                              ("relay -> hold", ("^T_x c_{1,2}",))]
    guard = [c for c in report.guards if c.transition == "hold -> relay"]
    assert [(c.kind, c.behaviour, c.path, c.reads) for c in guard] == [
        ("guard", "hold", ("R_{2,1}", "r_{2,1}", "c_2", "c_1"), "^T_x c_{1,2}"),
        ("guard", "hold", ("c_2", "c_1"), "^T_x c_{1,2}")]
    clocks = [Clock(40000), Clock(40000), Clock(4000), Clock(2000, 1000)]
    assert guard[0].bounds == chain_bounds(clocks) and guard[1].bounds == chain_bounds(clocks[2:])
    text = render_timing_text([report])
    assert "task wait of c_1: runs hold, relay" in text and "R_{2,1} -> r_{2,1} -> c_2 -> c_1: 45 .. 83 ms" in text


def _scheduler_ages(agent, behaviour: str, links: list[tuple[str, str]], until_us: int, **kw) -> list[tuple[int, int]]:
    """(tick of the last element, time of the reading behind what it read) along ``links``
    (consumer, buffer slot; from the last element back), on the real Scheduler."""
    ref: list = []
    devices = {"sensor": StampDevice(ref), "actuator": StampDevice(ref)}
    s = Scheduler(agent, behaviour, devices, debug=True, **kw)
    ref.append(s)
    probe = ProvenanceProbe(s)
    s.run_until(until_us)
    return probe.ages(links)


def _slots_back(agent, chain) -> list[tuple[str, str]]:
    """A report chain as the probe follows it: (consumer slot, buffer slot), from the end back."""
    slots = [next(e.slot for e in agent.elements if e.symbol == symbol) for symbol in chain.path]
    out = []
    for hop, consumer in zip(reversed(chain.hops), reversed(slots[1:])):
        buffers = {symbol: slot for slot, symbol in agent.element(consumer).buffers.items()}
        out.append((consumer, buffers[hop.buffer]))
    return out


system_clocks = st.lists(clocks, min_size=6, max_size=6)


@settings(max_examples=25, deadline=None)
@given(chain=system_clocks, offset=st.integers(0, 8))
def test_the_system_s_chains_are_what_the_scheduler_does(system_spec, chain, offset):
    """The system of both agents on chosen clocks (a_2's at their spec phase 0, shifted as a whole
    by ``offset`` half milliseconds: compose's clock_offsets_us), run on the real Scheduler: the
    command chain across agents and the guard chain to c_1's read have exactly the enumerated
    bounds."""
    from easpec.runtime.system import compose

    with operations_for_tests.allowed():
        system = load_agent_module(system_spec)
    shift = offset * 500
    agent = compose([m.AGENT for m in system.MODULES], clock_offsets_us={"a_2": shift})
    final = {slot: Clock(c.period_us, shift) if slot in OF_A2 else c for slot, c in zip(SYSTEM_PATH, chain)}
    result = compile_paths([system_spec], generate=False)
    agents = [a for cs in result.checked for a in cs.agents]
    timed = system_of(agents, {"a_2": shift}, final)
    report = timing_report(agents[0], system=timed)
    [command] = [c for c in report.chains if c.behaviour == "relay" and c.source == "receptor"]
    [guard] = [c for c in report.guards if c.transition == "hold -> relay" and c.source == "receptor"]
    assert command.bounds == chain_bounds([final[s] for s in SYSTEM_PATH])
    assert guard.bounds == chain_bounds([final[s] for s in SYSTEM_PATH[:4]])
    periods = {slot: c.period_us for slot, c in zip(SYSTEM_PATH, chain)}
    phases = {slot: c.phase_us for slot, c in zip(SYSTEM_PATH, chain) if slot not in OF_A2}
    hyper = math.lcm(*(c.period_us for c in final.values()))
    for c, behaviour in ((command, "relay"), (guard, "wait")):
        ages = [t - t0 for t, t0 in _scheduler_ages(agent, behaviour, _slots_back(agent, c),
                                                   c.bounds.steady_from_us + 2 * hyper, periods_us=periods,
                                                   phases_us=phases, behaviours={"a_2": "sense"})
                if t >= c.bounds.steady_from_us]
        assert len(ages) >= 2 * hyper // c.effector_period_us
        assert (min(ages), max(ages)) == (c.bounds.min_us, c.bounds.max_us), c.kind


def _agents_spec_system(c1: Clock, c2_period_us: int, shift: int):
    """agents.spec's two agents, compiled together: c_1 on ``c1``, c_2 every ``c2_period_us`` at
    its spec phase 1 ms, a_2 shifted by ``shift``."""
    result = compile_paths([AGENTS_SPEC], generate=False)
    agents = [a for cs in result.checked for a in cs.agents]
    return agents, system_of(agents, {"a_2": shift}, {"c_1": c1, "c_2": Clock(c2_period_us, 1000 + shift)})


@settings(max_examples=60, deadline=None)
@given(c1=clocks, c2=clocks, offset=st.integers(0, 8))
def test_a_hop_between_agents_is_the_hop_formula_and_the_scheduler_s(c1, c2, offset):
    """agents.spec (c_1 and c_2 send each other their step counts) on chosen clocks and a_2's
    shift: the hop over each link between agents equals the enumeration over a hyperperiod and
    the ages c_1 and c_2 read on the composed Scheduler; c_1's ``within 2 ms`` is warned about
    exactly when no read of the run sees a value within it (c_1 never remembers a count)."""
    from easpec.runtime.system import compose

    with operations_for_tests.allowed():
        system = load_agent_module(AGENTS_SPEC)
    shift = offset * 500
    agents, timed = _agents_spec_system(c1, c2.period_us, shift)
    producer2 = Clock(c2.period_us, 1000 + shift)
    ends = {(ln.producer, ln.consumer): ln for ln in timed.between}
    assert set(ends) == {("c_2", "c_1"), ("c_1", "c_2")}
    agent = compose([m.AGENT for m in system.MODULES], clock_offsets_us={"a_2": shift})
    s = Scheduler(agent, "count", {}, periods_us={"c_1": c1.period_us, "c_2": c2.period_us},
                  phases_us={"c_1": c1.phase_us})
    probe = ProvenanceProbe(s)
    hyper = math.lcm(c1.period_us, c2.period_us)
    start = max(c1.phase_us, producer2.phase_us) + max(c1.period_us, c2.period_us)
    s.run_until(start + 3 * hyper)
    for (p, c), producer, consumer in ((("c_2", "c_1"), producer2, c1), (("c_1", "c_2"), c1, producer2)):
        hop = timed.hop(ends[(p, c)])
        ages, _ = _brute_hop(producer, consumer)
        assert (hop.min_age_us, hop.max_age_us) == (min(ages), max(ages))
        buffer = ends[(p, c)].consumer_buffer
        seen = [t - times[buffer] for (slot, t), times in probe.read_at.items()
                if slot == c and t >= start and times.get(buffer) is not None]
        assert (min(seen), max(seen)) == (hop.min_age_us, hop.max_age_us)
    sink = DiagnosticSink()
    timing_report(agents[0], sink, timed)
    warned = [d.code for d in sink.items] == ["age-limit"]
    assert warned == all(age > 2000 for (slot, t), times in probe.read_at.items() if slot == "c_1" and t >= start
                         for age in (t - times["T_x_2"],))


def test_the_transport_between_agents_is_the_scheduler_s_rule():
    """The runtime's transport: a step of c_1 at the same instant as one of c_2 sees c_2's previous
    value (a whole period old), as a link inside an agent."""
    agents, timed = _agents_spec_system(Clock(2000, 1000), 2000, 0)
    [ln] = [ln for ln in timed.between if ln.consumer == "c_1"]
    hop = timed.hop(ln)
    assert (hop.min_age_us, hop.max_age_us, hop.min_reads, hop.max_reads) == (2000, 2000, 1, 1)
