"""Timing the checker can prove: the age of the sensor data behind every effector command.

A pass on the checked model (no runtime import). Per behaviour it finds every chain from a real
receptor to a real effector through the links whose consumer buffer a running function reads and
whose data that function passes on to the next output buffer, and bounds the age of the
receptor's reading when the effector applies the command, from the clocks and the i -> i+1 rule
of runtime/scheduler.py: an element at its tick t reads what its producers committed at their
last tick strictly before t (transport happens only between steps). The clocks, what each step
reads and which elements are idle are the agent's plan (runtime/plan.py), the one the scheduler runs. The bounds are enumerated
exactly over one hyperperiod of the chain's clocks; the per-hop bounds are closed forms (below),
which the tests check against the enumeration and against the real Scheduler.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable, Sequence

from easpec.runtime.plan import AgentPlan, Clock, RunPlan

from . import model
from .diagnostics import Diagnostic, DiagnosticSink, Severity
from .plan import plan_of_agent

if TYPE_CHECKING:
    from .driver import CompileResult

#: a consumer that reads every value of its producer at least this many times is warned about
OVERSAMPLING_READS = 4
#: beyond this many effector ticks per hyperperiod the chain bounds are the sums of the hop bounds
MAX_ENUMERATED_TICKS = 200_000


def hop_age_bounds(producer: Clock, consumer: Clock) -> tuple[int, int]:
    """Age (us) of the producer's value at a consumer tick, over all ticks in steady state.

    With g = gcd(P_p, P_c), the consumer's ticks meet the producer's clock at offsets
    (phi_c - phi_p) mod P_p in the residue class of (phi_c - phi_p) mod g, so the age
    ((t_c - phi_p - 1) mod P_p) + 1 takes exactly the values d + m*g, 0 <= m < P_p/g, with
    d = ((phi_c - phi_p - 1) mod g) + 1: min d, max P_p - g + d."""
    g = math.gcd(producer.period_us, consumer.period_us)
    d = (consumer.phase_us - producer.phase_us - 1) % g + 1
    return d, producer.period_us - g + d


def reads_per_value(producer: Clock, consumer: Clock) -> tuple[int, int]:
    """How many consumer ticks read one value of the producer (min, max over its values): the
    consumer ticks in (t_p, t_p + P_p]. With r = (phi_p - phi_c) mod g, min floor((r + P_p)/P_c),
    max floor((r + P_c - g + P_p)/P_c)."""
    g = math.gcd(producer.period_us, consumer.period_us)
    r = (producer.phase_us - consumer.phase_us) % g
    pc = consumer.period_us
    return (r + producer.period_us) // pc, (r + pc - g + producer.period_us) // pc


@dataclass(frozen=True)
class ChainBounds:
    min_us: int
    max_us: int
    min_ticks: int  # ticks of the effector's clock in (reading, command]
    max_ticks: int
    steady_from_us: int  # the first effector tick whose whole chain is on the clocks
    exact: bool  # enumerated over a hyperperiod (False: sums of the hop bounds)


def _ticks_between(clock: Clock, t0: int, t1: int) -> int:
    """The clock's ticks in (t0, t1], its clock extended backwards before its phase."""
    return (t1 - clock.phase_us) // clock.period_us - (t0 - clock.phase_us) // clock.period_us


def chain_bounds(clocks: Sequence[Clock]) -> ChainBounds:
    """Bounds of t_n - t_0 for the chain X_0 -> ... -> X_n (X_0 the receptor, X_n the effector)
    where t_n is an effector tick and t_k is X_k's last tick before t_{k+1}. Each hop waits for
    the consumer's next tick. Ages repeat with the hyperperiod H = lcm of the periods, so one
    hyperperiod of effector ticks from the steady start is enumerated."""
    start = clocks[0].phase_us
    for c in clocks[1:]:
        start = c.first_tick_after(start)
    effector = clocks[-1]
    hyper = math.lcm(*(c.period_us for c in clocks))
    count = hyper // effector.period_us
    if count > MAX_ENUMERATED_TICKS:
        hops = [hop_age_bounds(p, c) for p, c in zip(clocks, clocks[1:])]
        lo, hi = sum(h[0] for h in hops), sum(h[1] for h in hops)
        return ChainBounds(lo, hi, lo // effector.period_us, -(-hi // effector.period_us), start, False)
    ages, ticks = [], []
    for k in range(count):
        t_n = start + k * effector.period_us
        t = t_n
        for c in reversed(clocks[:-1]):
            seen = c.last_tick_before(t)
            assert seen is not None, "a steady chain has every tick"
            t = seen
        ages.append(t_n - t)
        ticks.append(_ticks_between(effector, t, t_n))
    return ChainBounds(min(ages), max(ages), min(ticks), max(ticks), start, True)


# ---- chains on the checked model ----
@dataclass(frozen=True)
class Hop:
    """One link of a chain: the producer's value as its consumer reads it."""

    producer: str  # element symbols
    consumer: str
    buffer: str  # the consumer's input buffer symbol
    min_age_us: int
    max_age_us: int
    min_reads: int  # consumer ticks that read one producer value
    max_reads: int


@dataclass(frozen=True)
class Chain:
    agent: str
    behaviour: str | None  # None: the agent has no behaviours
    path: tuple[str, ...]  # element symbols, receptor first
    hops: tuple[Hop, ...]
    bounds: ChainBounds
    effector_period_us: int

    def to_json(self) -> dict:
        b = self.bounds
        return {
            "agent": self.agent, "behaviour": self.behaviour, "receptor": self.path[0],
            "effector": self.path[-1], "path": list(self.path),
            "min_ms": b.min_us / 1000, "max_ms": b.max_us / 1000,
            "min_ticks": b.min_ticks, "max_ticks": b.max_ticks,
            "tick_ms": self.effector_period_us / 1000, "steady_from_ms": b.steady_from_us / 1000,
            "exact": b.exact,
            "hops": [{"producer": h.producer, "consumer": h.consumer, "buffer": h.buffer,
                      "min_age_ms": h.min_age_us / 1000, "max_age_ms": h.max_age_us / 1000,
                      "min_reads": h.min_reads, "max_reads": h.max_reads} for h in self.hops],
        }


@dataclass(frozen=True)
class TimingReport:
    agent: model.AgentDef
    behaviours: tuple[str | None, ...]
    chains: tuple[Chain, ...]


#: element slot -> its clock in the agent's plan
Clocks = dict[str, Clock]


def _behaviour_names(agent: model.AgentDef) -> tuple[str | None, ...]:
    names: list[str] = []
    for e in agent.elements:
        names += [b.name for b in e.behaviours if b.name not in names]
    return tuple(names) or (None,)


def running_functions(element: model.ElementDef, behaviour: str | None) -> tuple[model.FunctionDef, ...]:
    """The functions an element runs under a behaviour: a control subsystem's behaviour's, or all."""
    if element.behaviours and behaviour is not None:
        chosen = next((b.functions for b in element.behaviours if b.name == behaviour), ())
        return tuple(f for f in element.functions if f.slot in chosen)
    return element.functions


@dataclass(frozen=True)
class Passage:
    """How an input's data reaches an output within one element: directly in one step
    (``memory`` empty), or through memory fields, each written for i+1 and read by a later
    step: one tick of the element per field."""

    memory: tuple[str, ...] = ()


def _element_flow(functions: Sequence[model.FunctionDef]) -> dict[tuple[str, str], tuple[str, ...]]:
    """(input slot, output slot) -> the memory fields on the freshest way the input's data takes
    to the output through the running functions' statements (empty: in one step). A statement's
    value depends on the inputs and memory fields it reads, through the values it names; what it
    writes to memory is read at the next step (0-1 breadth-first search: a memory write costs one
    tick)."""
    edges: dict[tuple[str, str], set[tuple[str, str]]] = {}

    def deps(ir: model.IR, local: dict[str, set[tuple[str, str]]]) -> set[tuple[str, str]]:
        if isinstance(ir, model.Ref):
            if ir.space in ("input", "memory"):
                return {(ir.space, ir.slot)}
            return set(local.get(ir.slot, ())) if ir.space == "local" else set()
        return set().union(*(deps(c, local) for c in model.children(ir)))

    for f in functions:
        local: dict[str, set[tuple[str, str]]] = {}
        for st in f.statements:
            found = deps(st.value, local)
            if st.kind == "local":
                local[st.slot] = found
            else:
                for d in found:
                    edges.setdefault(d, set()).add((st.kind, st.slot))
    flow: dict[tuple[str, str], tuple[str, ...]] = {}
    for start in sorted(n for n in edges if n[0] == "input"):
        best: dict[tuple[str, str], tuple[str, ...]] = {start: ()}
        frontier = [start]
        while frontier:  # by rounds of memory writes: the first way found is the freshest
            nxt: list[tuple[str, str]] = []
            queue = list(frontier)
            while queue:
                node = queue.pop()
                for target in sorted(edges.get(node, ())):
                    via = best[node] + ((target[1],) if target[0] == "memory" else ())
                    if target in best and len(best[target]) <= len(via):
                        continue
                    best[target] = via
                    (nxt if target[0] == "memory" else queue).append(target)
            frontier = [n for n in nxt if n[0] == "memory"]
        for (kind, slot), via in best.items():
            if kind == "output":
                flow[(start[1], slot)] = via
    return flow


def run_plan(plan: AgentPlan, behaviour: str | None) -> RunPlan:
    """The agent's plan under ``behaviour`` (None: an agent without behaviours), as the scheduler
    runs it."""
    controls = {m.control for m in plan.modes if m.control is not None and m.name == behaviour}
    return plan.run({c: behaviour for c in controls if behaviour is not None})


class BehaviourDataflow:
    """The dataflow of one behaviour: which links carry data a running function uses."""

    def __init__(self, agent: model.AgentDef, behaviour: str | None, plan: AgentPlan | None = None) -> None:
        self.agent = agent
        self.plan = run_plan(plan if plan is not None else plan_of_agent(agent), behaviour)
        self.elements = {e.slot: e for e in agent.elements}
        self.functions = {slot: running_functions(e, behaviour) for slot, e in self.elements.items()}
        self.flows = {slot: _element_flow(fs) for slot, fs in self.functions.items()}
        self.idle = set(self.plan.idle)

    def reads(self, link: model.LinkDef) -> bool:
        """Whether the consumer uses what arrives over the link (a device takes it as a command)."""
        return self.plan.plan.element(link.consumer).is_device or link.consumer_buffer in self.plan.step(link.consumer).reads

    def active(self, link: model.LinkDef) -> bool:
        return link.consumer not in self.idle and link.producer not in self.idle and self.reads(link)

    def passes_on(self, slot: str, input_slot: str, output_slot: str) -> Passage | None:
        """How the element's running functions pass the input's data on to the output (None: they
        do not)."""
        via = self.flows[slot].get((input_slot, output_slot))
        return None if via is None else Passage(via)

    def paths(self) -> Iterable[tuple[model.LinkDef, ...]]:
        """Simple paths of active links from a real receptor to a real effector (through the
        consumers' memory where their data goes that way: :meth:`passes_on`)."""
        out: dict[str, list[model.LinkDef]] = {}
        for ln in self.agent.links:
            if self.active(ln):
                out.setdefault(ln.producer, []).append(ln)

        def walk(links: tuple[model.LinkDef, ...], seen: frozenset[str]):
            last = links[-1]
            if self.elements[last.consumer].kind == "real_effector":
                yield links
                return
            for ln in out.get(last.consumer, ()):
                if ln.consumer not in seen and self.passes_on(last.consumer, last.consumer_buffer,
                                                              ln.producer_buffer) is not None:
                    yield from walk(links + (ln,), seen | {ln.consumer})

        for e in self.agent.elements:
            if e.kind == "real_receptor" and e.slot not in self.idle:
                for ln in out.get(e.slot, ()):
                    yield from walk((ln,), frozenset({e.slot, ln.consumer}))


def _buffer(agent_elements: dict[str, model.ElementDef], link: model.LinkDef) -> model.BufferDef:
    return next(b for b in agent_elements[link.consumer].inputs if b.slot == link.consumer_buffer)


def _hop(elements: dict[str, model.ElementDef], clocks: Clocks, link: model.LinkDef) -> Hop:
    p, c = elements[link.producer], elements[link.consumer]
    lo, hi = hop_age_bounds(clocks[p.slot], clocks[c.slot])
    rlo, rhi = reads_per_value(clocks[p.slot], clocks[c.slot])
    return Hop(str(p.symbol), str(c.symbol), str(_buffer(elements, link).symbol), lo, hi, rlo, rhi)


def _memory_hop(element: model.ElementDef, field: str) -> Hop:
    """The data waiting one tick of the element in one of its memory fields (written for i+1)."""
    name = next((m.name for m in element.memory if m.slot == field), field)
    me = str(element.symbol)
    return Hop(me, me, f"^{element.kind.letter} {me}.{name}", element.period_us, element.period_us, 1, 1)


def timing_report(agent: model.AgentDef, sink: DiagnosticSink | None = None) -> TimingReport:
    """Every receptor-to-effector chain of every behaviour with its age bounds; reports to
    ``sink`` the data age limits no value can meet and the links whose consumer reads each
    value many times."""
    elements = {e.slot: e for e in agent.elements}
    plan = plan_of_agent(agent)  # (once: every behaviour's dataflow and every hop reads it)
    of = {e.slot: e.clock for e in plan.elements}
    behaviours = _behaviour_names(agent)
    chains: list[Chain] = []
    for name in behaviours:
        flow = BehaviourDataflow(agent, name, plan)
        for links in flow.paths():
            path = (links[0].producer,) + tuple(ln.consumer for ln in links)
            clocks: list[Clock] = [of[path[0]]]
            hops: list[Hop] = []
            for ln, nxt in zip(links, links[1:] + (None,)):
                hops.append(_hop(elements, of, ln))
                clocks.append(of[ln.consumer])
                if nxt is None:
                    continue
                passage = flow.passes_on(ln.consumer, ln.consumer_buffer, nxt.producer_buffer)
                assert passage is not None
                for field in passage.memory:  # read at the element's next tick: one period later
                    hops.append(_memory_hop(elements[ln.consumer], field))
                    clocks.append(clocks[-1])
            bounds = chain_bounds(clocks)
            chains.append(Chain(str(agent.symbol), name, tuple(str(elements[s].symbol) for s in path),
                                tuple(hops), bounds, elements[path[-1]].period_us))
        if sink is not None:
            for ln in agent.links:
                if flow.active(ln):
                    _check_oversampling(elements, of, ln, sink)
    if sink is not None:
        for ln in agent.links:
            _check_age_limit(elements, of, ln, sink)
    return TimingReport(agent, behaviours, tuple(chains))


def _ms(us: int) -> str:
    return f"{us / 1000:g} ms"


def _check_age_limit(elements: dict[str, model.ElementDef], clocks: Clocks, link: model.LinkDef,
                     sink: DiagnosticSink) -> None:
    buffer = _buffer(elements, link)
    if buffer.max_age_us is None:
        return
    p, c = elements[link.producer], elements[link.consumer]
    lo, _ = hop_age_bounds(clocks[p.slot], clocks[c.slot])
    if lo > buffer.max_age_us:
        sink.report("age-limit", buffer.span,
                    f"{buffer.symbol} within {_ms(buffer.max_age_us)} can never be met: {c.symbol} (period "
                    f"{_ms(c.period_us)}, phase {_ms(c.phase_us)}) reads what {p.symbol} (period "
                    f"{_ms(p.period_us)}, phase {_ms(p.phase_us)}) committed at least {_ms(lo)} earlier",
                    f"every read gives none; allow at least {_ms(lo)}, or change the periods or phases")


def _check_oversampling(elements: dict[str, model.ElementDef], clocks: Clocks, link: model.LinkDef,
                        sink: DiagnosticSink) -> None:
    p, c = elements[link.producer], elements[link.consumer]
    lo, hi = reads_per_value(clocks[p.slot], clocks[c.slot])
    if lo >= OVERSAMPLING_READS:
        times = f"{lo} times" if lo == hi else f"{lo} to {hi} times"
        buffer = _buffer(elements, link)
        sink.report("oversampling", buffer.span,
                    f"{c.symbol} (period {_ms(c.period_us)}) reads each value of {p.symbol} (period "
                    f"{_ms(p.period_us)}) {times} through {buffer.symbol}",
                    f"the repeated reads see no new data; run {c.symbol} slower, or make sure its functions "
                    f"are meant to act on a held value")


def timing_of(result: "CompileResult") -> tuple[list[TimingReport], list[Diagnostic]]:
    """The reports of every agent of the files that checked without errors, and the compile's
    diagnostics with the timing warnings added."""
    failed = {d.span.file for d in result.diagnostics if d.severity is Severity.ERROR}
    sink = DiagnosticSink(list(result.diagnostics))
    reports = [timing_report(a, sink) for cs in result.checked for a in cs.agents if a.span.file not in failed]
    return reports, sink.sorted()


# ---- rendering ----
def _range(lo: int, hi: int, unit: str = "") -> str:
    return f"{lo}{unit}" if lo == hi else f"{lo} .. {hi}{unit}"


def _ms_range(lo_us: int, hi_us: int) -> str:
    return f"{lo_us / 1000:g} ms" if lo_us == hi_us else f"{lo_us / 1000:g} .. {hi_us / 1000:g} ms"


def render_timing_text(reports: Iterable[TimingReport]) -> str:
    out: list[str] = []
    for r in reports:
        out.append(f"timing of agent {r.agent.symbol} ({r.agent.span.file}:{r.agent.span.line}): the age of the "
                   f"sensor data behind each effector command")
        for name in r.behaviours:
            chains = [c for c in r.chains if c.behaviour == name]
            label = f"behaviour {name}" if name is not None else "all functions"
            if not chains:
                out.append(f"  {label}: no chain from a real receptor to a real effector")
                continue
            out.append(f"  {label}:")
            for c in chains:
                b = c.bounds
                out.append(f"    {' -> '.join(c.path)}: {_ms_range(b.min_us, b.max_us)}, "
                           f"{_range(b.min_ticks, b.max_ticks)} ticks of {c.path[-1]} "
                           f"({_ms(c.effector_period_us)}){'' if b.exact else ' (bounds, not enumerated)'}; "
                           f"from t = {_ms(b.steady_from_us)}")
                width = max(len(f"{h.producer} -> {h.consumer}") for h in c.hops)
                for h in c.hops:
                    reads = f"{_range(h.min_reads, h.max_reads)} read{'s' if h.max_reads != 1 else ''} per value"
                    out.append(f"      {f'{h.producer} -> {h.consumer}':<{width}}  {h.buffer}: "
                               f"{_ms_range(h.min_age_us, h.max_age_us)} old, {reads}")
    return "\n".join(out) + ("\n" if out else "")


def render_timing_json(reports: Iterable[TimingReport]) -> str:
    return json.dumps([c.to_json() for r in reports for c in r.chains], indent=2, ensure_ascii=False) + "\n"
