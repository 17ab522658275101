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

Tasks. A control subsystem's task evaluates the guards of the transitions out of its current
state at its ticks, on the snapshot its step reads (runtime/scheduler.py), so the age of the data
a guard reads is a chain like a command's that ends at the guard's input buffer instead of at an
effector, with the same hops and bounds (the last clock the control subsystem's): one chain per
guard and input buffer it reads, under the task's plan (the producers of what any state or guard
reads run). What a guard reads from memory is not followed. The task's states are behaviours of
the subsystem, and under a task a state's command chains are the behaviour's (an element on such
a chain runs under the behaviour alone), so they are the behaviours' chains.

Links between agents. When several agents are compiled together (one unit: a system, as
``spec-compile spec/``), a transmission buffer ``^T_x c_{j,j'}`` is linked to ``^T_y c_{j',j}``
of a_{j'} (compiler/check_agents.py) and the agents' plans are composed as runtime/system.py
composes them (``compose_plans``). The transport's rule is the scheduler's for every link: in one
schedule the consumer's step at t reads what the producer committed at its last tick strictly
before t, the value's production time travels with it (``within`` is measured from the producer's
tick in the other agent), and each agent keeps its own clocks, an agent's shifted as a whole by
``clock_offsets_us`` (0 unless given: ``offsets_us`` here); the process cluster runs the same
rule between processes (``RunPlan.producer_tick``). So a hop between agents has the bounds of a hop
inside one, on the two agents' clocks, a ``within`` no value can meet is warned about alike, and
chains run through links between agents: they start at a real receptor of any agent, or, where
the data another agent sends comes from no receptor of it, at that agent's element (the age of
what it sent, from the step that computed it). A unit of one agent knows no peer clock: its
transmission inputs start no chain and are not checked.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from itertools import product
from typing import TYPE_CHECKING, Iterable, Mapping, Sequence

from easpec.runtime.agent import Link
from easpec.runtime.plan import AgentPlan, Clock, RunPlan, compose_plans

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
    behaviour: str | None  # None: the agent has no behaviours; a guard's: the state it leaves
    path: tuple[str, ...]  # element symbols, receptor (or the sending element of another agent) first
    hops: tuple[Hop, ...]
    bounds: ChainBounds
    effector_period_us: int  # of the last element: the effector, or the guard's control subsystem
    kind: str = "command"  # command: to a real effector; guard: to what a task's guard reads
    source: str = "receptor"  # receptor, or transmission: from what another agent sent
    agents: tuple[tuple[str, str | None], ...] = ()  # the other agents it crosses, with their behaviour
    task: str | None = None  # a guard's: its task, transition and condition, the buffer it reads
    transition: str | None = None
    condition: str | None = None
    reads: str | None = None

    def to_json(self) -> dict:
        b = self.bounds
        out = {
            "agent": self.agent, "behaviour": self.behaviour,
            "receptor": self.path[0] if self.source == "receptor" else None,
            "effector": self.path[-1] if self.kind == "command" else None, "path": list(self.path),
            "min_ms": b.min_us / 1000, "max_ms": b.max_us / 1000,
            "min_ticks": b.min_ticks, "max_ticks": b.max_ticks,
            "tick_ms": self.effector_period_us / 1000, "steady_from_ms": b.steady_from_us / 1000,
            "exact": b.exact,
            "hops": [{"producer": h.producer, "consumer": h.consumer, "buffer": h.buffer,
                      "min_age_ms": h.min_age_us / 1000, "max_age_ms": h.max_age_us / 1000,
                      "min_reads": h.min_reads, "max_reads": h.max_reads} for h in self.hops],
            "kind": self.kind, "source": self.source, "source_element": self.path[0],
            "other_agents": [{"agent": a, "behaviour": n} for a, n in self.agents],
        }
        if self.kind == "guard":
            out.update({"task": self.task, "transition": self.transition, "condition": self.condition,
                        "reader": self.path[-1], "buffer": self.reads})
        return out


@dataclass(frozen=True)
class GuardTiming:
    """A transition of a task: the input buffers its guard reads (symbols), each with its chains
    (:attr:`TimingReport.guards`, ``transition`` ``source -> target``)."""

    source: str
    target: str
    condition: str
    line: int
    reads: tuple[str, ...]

    @property
    def transition(self) -> str:
        return f"{self.source} -> {self.target}"


@dataclass(frozen=True)
class TaskTiming:
    element: str  # the control subsystem's symbol
    name: str
    states: tuple[str, ...]
    period_us: int  # its guards are evaluated at its ticks
    guards: tuple[GuardTiming, ...]


@dataclass(frozen=True)
class TimingReport:
    agent: model.AgentDef
    behaviours: tuple[str | None, ...]
    chains: tuple[Chain, ...]  # the command chains
    tasks: tuple[TaskTiming, ...] = ()
    guards: tuple[Chain, ...] = ()  # the chains to what the tasks' guards read (kind "guard")


#: element slot -> its clock in the agent's plan
Clocks = dict[str, Clock]


def _behaviour_names(agent: model.AgentDef) -> tuple[str | None, ...]:
    names: list[str] = []
    for e in agent.elements:
        names += [b.name for b in e.behaviours if b.name not in names]
        for t in e.tasks:  # (a task's states are behaviours: covered, whatever the order)
            names += [s for s in t.states if s not in names]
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


# ---- a system: the agents compiled together ----
def links_between(agents: Sequence[model.AgentDef]) -> tuple[model.LinkDef, ...]:
    """The links between ``agents`` their transmission buffers make, as runtime/system.py's
    ``compose`` makes them: ``^T_x c_{j,j'}`` of a_j fed by ``^T_y c_{j',j}`` of a_{j'} when
    a_{j'} is among them and declares it (each link at the consumer's buffer)."""
    by_name: dict[str, model.AgentDef] = {}
    for a in agents:
        by_name.setdefault(a.symbol.text(), a)
    out = []
    for a in agents:
        for t in a.transmissions:
            peer = by_name.get(t.peer.text())
            if t.buffer.direction != "input" or peer is None or peer is a:
                continue
            element = next((e for e in peer.elements if e.slot == t.peer_element_slot), None)
            if element is not None and any(b.slot == t.peer_buffer_slot for b in element.outputs):
                out.append(model.LinkDef(element.slot, t.peer_buffer_slot, t.element, t.buffer.slot, t.buffer.span))
    return tuple(out)


@dataclass(frozen=True)
class System:
    """The agents compiled together, the links between them and their composed plan (one agent:
    its own plan, no link between agents)."""

    agents: tuple[model.AgentDef, ...]
    between: tuple[model.LinkDef, ...]
    plan: AgentPlan

    @property
    def elements(self) -> dict[str, model.ElementDef]:
        return {e.slot: e for a in self.agents for e in a.elements}

    @property
    def owner(self) -> dict[str, model.AgentDef]:
        return {e.slot: a for a in self.agents for e in a.elements}

    @property
    def links(self) -> tuple[model.LinkDef, ...]:
        return tuple(ln for a in self.agents for ln in a.links) + self.between

    @property
    def clocks(self) -> Clocks:
        return {e.slot: e.clock for e in self.plan.elements}

    def hop(self, link: model.LinkDef) -> Hop:
        """The hop over ``link`` (inside an agent or between two) on the system's clocks."""
        return _hop(self.elements, self.clocks, link)


def system_of(agents: Sequence[model.AgentDef], offsets_us: Mapping[str, int] | None = None,
              clocks: Mapping[str, Clock] | None = None, plans: Mapping[str, AgentPlan] | None = None) -> System:
    """The system of ``agents`` as runtime/system.py composes it: an agent's clocks shifted by
    ``offsets_us`` (agent name -> us, as ``clock_offsets_us``), then ``clocks`` (element slot ->
    clock) replacing some, as the Scheduler's ``periods_us`` and ``phases_us`` do. Agents whose
    element slots collide are not composed (each stays alone)."""
    agents = tuple(agents)
    slots = [e.slot for a in agents for e in a.elements]
    member_plans = [(plans or {}).get(a.slot) or plan_of_agent(a) for a in agents]
    if len(agents) == 1 or len(set(slots)) != len(slots):
        if len(agents) != 1:
            raise ValueError("agents whose element slots collide are not one system")
        plan = member_plans[0]
        shift = (offsets_us or {}).get(plan.name)
        if shift:
            plan = compose_plans(plan.name, [plan], (), {plan.name: shift})
        return System(agents, (), plan.with_clocks(clocks or {}))
    between = links_between(agents)
    plan = compose_plans(" + ".join(a.symbol.text() for a in agents), member_plans,
                         [Link(ln.producer, ln.producer_buffer, ln.consumer, ln.consumer_buffer) for ln in between],
                         offsets_us)
    return System(agents, between, plan.with_clocks(clocks or {}))


def _controls(agent: model.AgentDef) -> list[model.ElementDef]:
    return [e for e in agent.elements if e.kind.value == "control_subsystem" and e.behaviours]


class BehaviourDataflow:
    """The dataflow of one behaviour (or, ``task`` given, of a task: what its guards read): which
    links carry data a running function uses. In a system (``system``) the other agents' control
    subsystems run ``others`` (slot -> behaviour; default: their first)."""

    def __init__(self, agent: model.AgentDef, behaviour: str | None, plan: AgentPlan | None = None, *,
                 system: System | None = None, others: Mapping[str, str] | None = None,
                 task: str | None = None) -> None:
        self.agent = agent
        self.system = system if system is not None else System((agent,), (), plan or plan_of_agent(agent))
        own = {e.slot for e in agent.elements}
        name = task if task is not None else behaviour
        choices: dict[str, str] = {}
        if name is not None:
            choices = {m.control: name for m in self.system.plan.modes
                       if m.control in own and m.name == name}
        for a in self.system.agents:
            if a is not agent:
                choices.update({c.slot: (others or {}).get(c.slot, c.behaviours[0].name) for c in _controls(a)})
        self.choices = choices
        self.plan = self.system.plan.run(choices)
        self.own = own
        self.elements = self.system.elements
        self.functions = {slot: running_functions(e, behaviour if slot in own else choices.get(slot))
                          for slot, e in self.elements.items()}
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

    def paths(self, into: tuple[str, str] | None = None) -> Iterable[tuple[model.LinkDef, ...]]:
        """Simple paths of active links from a real receptor to a real effector of the agent (through
        the consumers' memory where their data goes that way: :meth:`passes_on`); ``into`` (element
        slot, input buffer slot): to that buffer instead, which the element reads whatever its step
        reads (a guard's read). In a system, also from the producer of a link between agents, unless
        that path is the tail of one from a receptor."""
        out: dict[str, list[model.LinkDef]] = {}
        for ln in self.system.links:
            final = into is not None and (ln.consumer, ln.consumer_buffer) == into
            if self.active(ln) or (final and ln.producer not in self.idle):
                out.setdefault(ln.producer, []).append(ln)

        def end(ln: model.LinkDef) -> bool:
            if into is not None:
                return (ln.consumer, ln.consumer_buffer) == into
            return self.elements[ln.consumer].kind == "real_effector" and ln.consumer in self.own

        def walk(links: tuple[model.LinkDef, ...], seen: frozenset[str]):
            last = links[-1]
            if end(last):
                yield links
                return
            if self.elements[last.consumer].kind == "real_effector" or (into is not None and last.consumer == into[0]):
                return  # (another agent's effector; the guard's element reads it for its step)
            for ln in out.get(last.consumer, ()):
                if ln.consumer not in seen and self.passes_on(last.consumer, last.consumer_buffer,
                                                              ln.producer_buffer) is not None:
                    yield from walk(links + (ln,), seen | {ln.consumer})

        found: list[tuple[model.LinkDef, ...]] = []
        for e in self.elements.values():
            if e.kind == "real_receptor" and e.slot not in self.idle:
                for ln in out.get(e.slot, ()):
                    found += walk((ln,), frozenset({e.slot, ln.consumer}))
        yield from found
        for b in self.system.between:
            if b in out.get(b.producer, ()):
                for links in walk((b,), frozenset({b.producer, b.consumer})):
                    if not any(f[-len(links):] == links for f in found if len(f) > len(links)):
                        yield links


def _buffer(agent_elements: dict[str, model.ElementDef], link: model.LinkDef) -> model.BufferDef:
    return next(b for b in agent_elements[link.consumer].inputs if b.slot == link.consumer_buffer)


def _hop(elements: dict[str, model.ElementDef], clocks: Clocks, link: model.LinkDef) -> Hop:
    p, c = elements[link.producer], elements[link.consumer]
    lo, hi = hop_age_bounds(clocks[p.slot], clocks[c.slot])
    rlo, rhi = reads_per_value(clocks[p.slot], clocks[c.slot])
    return Hop(str(p.symbol), str(c.symbol), str(_buffer(elements, link).symbol), lo, hi, rlo, rhi)


def _memory_hop(element: model.ElementDef, field: str, clock: Clock) -> Hop:
    """The data waiting one tick of the element in one of its memory fields (written for i+1)."""
    name = next((m.name for m in element.memory if m.slot == field), field)
    me = str(element.symbol)
    return Hop(me, me, f"^{element.kind.letter} {me}.{name}", clock.period_us, clock.period_us, 1, 1)


def _chain(flow: BehaviourDataflow, clocks: Clocks, links: tuple[model.LinkDef, ...], behaviour: str | None,
           kind: str = "command", task: str | None = None, transition: str | None = None,
           condition: str | None = None, reads: str | None = None) -> Chain:
    """The chain along ``links`` with its hops (memory included) and bounds; a guard's (``kind``
    guard) with its task, transition, condition and the buffer it reads."""
    elements = flow.elements
    path = (links[0].producer,) + tuple(ln.consumer for ln in links)
    chain_clocks: list[Clock] = [clocks[path[0]]]
    hops: list[Hop] = []
    for ln, nxt in zip(links, links[1:] + (None,)):
        hops.append(_hop(elements, clocks, ln))
        chain_clocks.append(clocks[ln.consumer])
        if nxt is None:
            continue
        passage = flow.passes_on(ln.consumer, ln.consumer_buffer, nxt.producer_buffer)
        assert passage is not None
        for field in passage.memory:  # read at the element's next tick: one period later
            hops.append(_memory_hop(elements[ln.consumer], field, clocks[ln.consumer]))
            chain_clocks.append(chain_clocks[-1])
    owner = flow.system.owner
    crossed = dict.fromkeys(owner[s] for s in path if owner[s] is not flow.agent)
    agents = tuple((str(a.symbol), next((flow.choices.get(c.slot) for c in _controls(a)), None)) for a in crossed)
    source = "receptor" if elements[path[0]].kind == "real_receptor" else "transmission"
    return Chain(str(flow.agent.symbol), behaviour, tuple(str(elements[s].symbol) for s in path),
                 tuple(hops), chain_bounds(chain_clocks), clocks[path[-1]].period_us, kind, source, agents,
                 task, transition, condition, reads)


def _feeders(agent: model.AgentDef, system: System) -> list[model.AgentDef]:
    """The other agents whose data can reach ``agent`` over links between agents, transitively."""
    owner = system.owner
    found: list[model.AgentDef] = []
    frontier = [agent]
    while frontier:
        a = frontier.pop()
        for ln in system.between:
            p = owner[ln.producer]
            if owner[ln.consumer] is a and p is not agent and p not in found:
                found.append(p)
                frontier.append(p)
    return found


def _combinations(agent: model.AgentDef, system: System) -> list[dict[str, str]]:
    """Every choice of behaviours of the control subsystems of the agents that feed ``agent``."""
    controls = [c for a in _feeders(agent, system) for c in _controls(a)]
    return [dict(zip((c.slot for c in controls), names))
            for names in product(*([b.name for b in c.behaviours] for c in controls))]


def timing_report(agent: model.AgentDef, sink: DiagnosticSink | None = None,
                  system: System | None = None) -> TimingReport:
    """Every receptor-to-effector chain of every behaviour with its age bounds, and every chain to
    what a task's guards read; reports to ``sink`` the data age limits no value can meet and the
    links whose consumer reads each value many times. In ``system`` (the agents compiled with it)
    the chains and the checks go through the links between agents, under every choice of
    behaviours of the agents that feed it."""
    system = system if system is not None else system_of((agent,))
    elements = system.elements
    of = system.clocks  # (once: every behaviour's dataflow and every hop reads the one plan)
    into = [ln for ln in system.links if ln.consumer in {e.slot for e in agent.elements}]
    behaviours = _behaviour_names(agent)
    chains: dict[Chain, None] = {}
    for others in _combinations(agent, system):
        for name in behaviours:
            flow = BehaviourDataflow(agent, name, system=system, others=others)
            for links in flow.paths():
                chains.setdefault(_chain(flow, of, links, behaviour=name))
            if sink is not None:
                for ln in into:
                    if flow.active(ln):
                        _check_oversampling(elements, of, ln, sink)
    tasks: list[TaskTiming] = []
    guards: dict[Chain, None] = {}
    for e in agent.elements:
        for task in e.tasks:
            timed = []
            for t in task.transitions:
                symbols = {b.slot: str(b.symbol) for b in e.inputs}
                timed.append(GuardTiming(t.source, t.target, t.condition, t.span.line,
                                         tuple(symbols[r] for r in t.reads)))
                for others in _combinations(agent, system):
                    flow = BehaviourDataflow(agent, t.source, system=system, others=others, task=task.name)
                    for r in t.reads:
                        for links in flow.paths(into=(e.slot, r)):
                            guards.setdefault(_chain(flow, of, links, behaviour=t.source, kind="guard",
                                                     task=task.name, transition=f"{t.source} -> {t.target}",
                                                     condition=t.condition, reads=symbols[r]))
            tasks.append(TaskTiming(str(e.symbol), task.name, task.states, of[e.slot].period_us, tuple(timed)))
    if sink is not None:
        for ln in into:
            _check_age_limit(elements, of, ln, sink, system)
    return TimingReport(agent, behaviours, tuple(chains), tuple(tasks), tuple(guards))


def _ms(us: int) -> str:
    return f"{us / 1000:g} ms"


def _check_age_limit(elements: dict[str, model.ElementDef], clocks: Clocks, link: model.LinkDef,
                     sink: DiagnosticSink, system: System | None = None) -> None:
    buffer = _buffer(elements, link)
    if buffer.max_age_us is None:
        return
    p, c = elements[link.producer], elements[link.consumer]
    cp, cc = clocks[p.slot], clocks[c.slot]
    lo, _ = hop_age_bounds(cp, cc)
    if lo > buffer.max_age_us:
        other = ""
        if system is not None and link in system.between:
            other = f" of agent {system.owner[p.slot].symbol}"
        sink.report("age-limit", buffer.span,
                    f"{buffer.symbol} within {_ms(buffer.max_age_us)} can never be met: {c.symbol} (period "
                    f"{_ms(cc.period_us)}, phase {_ms(cc.phase_us)}) reads what {p.symbol}{other} (period "
                    f"{_ms(cp.period_us)}, phase {_ms(cp.phase_us)}) committed at least {_ms(lo)} earlier",
                    f"every read gives none; allow at least {_ms(lo)}, or change the periods or phases")


def _check_oversampling(elements: dict[str, model.ElementDef], clocks: Clocks, link: model.LinkDef,
                        sink: DiagnosticSink) -> None:
    p, c = elements[link.producer], elements[link.consumer]
    lo, hi = reads_per_value(clocks[p.slot], clocks[c.slot])
    if lo >= OVERSAMPLING_READS:
        times = f"{lo} times" if lo == hi else f"{lo} to {hi} times"
        buffer = _buffer(elements, link)
        sink.report("oversampling", buffer.span,
                    f"{c.symbol} (period {_ms(clocks[c.slot].period_us)}) reads each value of {p.symbol} (period "
                    f"{_ms(clocks[p.slot].period_us)}) {times} through {buffer.symbol}",
                    f"the repeated reads see no new data; run {c.symbol} slower, or make sure its functions "
                    f"are meant to act on a held value")


def timing_of(result: "CompileResult", offsets_us: Mapping[str, int] | None = None
              ) -> tuple[list[TimingReport], list[Diagnostic]]:
    """The reports of every agent of the files that checked without errors, and the compile's
    diagnostics with the timing warnings added. Several such agents are one system (their links
    between agents followed; ``offsets_us`` shifts an agent's clocks, as ``clock_offsets_us``)."""
    failed = {d.span.file for d in result.diagnostics if d.severity is Severity.ERROR}
    sink = DiagnosticSink(list(result.diagnostics))
    agents = [a for cs in result.checked for a in cs.agents if a.span.file not in failed]
    try:
        systems = [system_of(agents, offsets_us)] * len(agents) if agents else []
    except ValueError:  # element slots that collide (an error elsewhere): each agent alone
        systems = [system_of((a,), offsets_us) for a in agents]
    reports = [timing_report(a, sink, system) for a, system in zip(agents, systems)]
    return reports, sink.sorted()


# ---- rendering ----
def _range(lo: int, hi: int, unit: str = "") -> str:
    return f"{lo}{unit}" if lo == hi else f"{lo} .. {hi}{unit}"


def _ms_range(lo_us: int, hi_us: int) -> str:
    return f"{lo_us / 1000:g} ms" if lo_us == hi_us else f"{lo_us / 1000:g} .. {hi_us / 1000:g} ms"


def _chain_lines(c: Chain, indent: str) -> list[str]:
    b = c.bounds
    via = ""
    if c.source == "transmission":
        via = f" (what {c.agents[0][0]} sent)" if c.agents else " (what another agent sent)"
    others = "".join(f"; {a} runs {n}" for a, n in c.agents if n is not None)
    out = [f"{indent}{' -> '.join(c.path)}{via}: {_ms_range(b.min_us, b.max_us)}, "
           f"{_range(b.min_ticks, b.max_ticks)} ticks of {c.path[-1]} "
           f"({_ms(c.effector_period_us)}){'' if b.exact else ' (bounds, not enumerated)'}; "
           f"from t = {_ms(b.steady_from_us)}{others}"]
    width = max(len(f"{h.producer} -> {h.consumer}") for h in c.hops)
    for h in c.hops:
        reads = f"{_range(h.min_reads, h.max_reads)} read{'s' if h.max_reads != 1 else ''} per value"
        out.append(f"{indent}  {f'{h.producer} -> {h.consumer}':<{width}}  {h.buffer}: "
                   f"{_ms_range(h.min_age_us, h.max_age_us)} old, {reads}")
    return out


def render_timing_text(reports: Iterable[TimingReport]) -> str:
    out: list[str] = []
    for r in reports:
        out.append(f"timing of agent {r.agent.symbol} ({r.agent.span.file}:{r.agent.span.line}): the age of the "
                   f"sensor data behind each effector command")
        for name in r.behaviours:
            label = f"behaviour {name}" if name is not None else "all functions"
            out += _chains_under(f"  {label}", [c for c in r.chains if c.behaviour == name],
                                 "no chain from a real receptor to a real effector")
        for t in r.tasks:
            out.append(f"  task {t.name} of {t.element}: runs {', '.join(t.states)} (their chains above); "
                       f"the data its guards read, at the ticks of {t.element} ({_ms(t.period_us)}):")
            for g in t.guards:
                out.append(f"    {g.transition} {g.condition} (line {g.line}):")
                if not g.reads:
                    out.append("      reads no input buffer")
                for buffer in g.reads:
                    chains = [c for c in r.guards if c.task == t.name and c.transition == g.transition
                              and c.reads == buffer]
                    out += _chains_under(f"      {buffer}", chains, "no chain from a real receptor or another agent")
    return "\n".join(out) + ("\n" if out else "")


def _chains_under(head: str, chains: list, none: str) -> list[str]:
    """``head:`` and its chains, two spaces further in; ``head: none`` when there are none."""
    if not chains:
        return [f"{head}: {none}"]
    indent = " " * (len(head) - len(head.lstrip()) + 2)
    return [f"{head}:"] + [line for c in chains for line in _chain_lines(c, indent)]


def render_timing_json(reports: Iterable[TimingReport]) -> str:
    """Every chain: the command chains, then the guards' (``kind``)."""
    return json.dumps([c.to_json() for r in reports for c in r.chains + r.guards], indent=2,
                      ensure_ascii=False) + "\n"
