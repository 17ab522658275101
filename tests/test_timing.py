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
from easpec.compiler.driver import compile_paths
from easpec.compiler.timing import (
    BehaviourDataflow,
    chain_bounds,
    hop_age_bounds,
    reads_per_value,
    timing_of,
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
