"""A system of agents in one process: their elements in one schedule, linked through their
transmission buffers as the notation says (${}^{T}_{y}c_{j',j}$ of $a_{j'}$ feeds
${}^{T}_{x}c_{j,j'}$ of $a_j$). The composition is an :class:`AgentDefinition` like any agent, so
the scheduler runs it with the same rules for every link: a value committed at a step of the
producer reaches the consumer only between steps (its first step strictly later sees it), its
production time travels with it (``within`` limits hold across agents), and every element keeps its
own period and phase; an agent's clock may also be shifted as a whole (``clock_offsets_us``)."""
from __future__ import annotations

from dataclasses import replace
from typing import Any, Mapping, Sequence

from .agent import AgentDefinition, Link, Transmission
from .plan import compose_plans, plan_of


class CompositionError(ValueError):
    """The agents cannot be composed (a name or slot twice, a transmission with no other end)."""


def compose(agents: Sequence[AgentDefinition], clock_offsets_us: Mapping[str, int] | None = None,
            name: str | None = None) -> AgentDefinition:
    """One system of ``agents``. A transmission buffer whose peer agent is among them is linked to
    the peer's matching buffer (an error if the peer declares none); one whose peer is not stays
    open, listed in the result's ``transmissions`` (an input that is never fed stays none).
    ``clock_offsets_us`` (agent name -> microseconds) shifts every clock of that agent."""
    agents = tuple(agents)
    if not agents:
        raise CompositionError("a system needs at least one agent")
    by_name: dict[str, AgentDefinition] = {}
    for a in agents:
        if a.name in by_name:
            raise CompositionError(f"agent {a.name} is given twice")
        by_name[a.name] = a
    offsets = dict(clock_offsets_us or {})
    unknown = sorted(set(offsets) - set(by_name))
    if unknown:
        raise CompositionError(f"clock offsets for {', '.join(unknown)}, which are not among the agents "
                               f"({', '.join(by_name)})")
    elements = []
    owner: dict[str, str] = {}
    for a in agents:
        shift = int(offsets.get(a.name, 0))
        if shift < 0:
            raise CompositionError(f"the clock offset of {a.name} must not be negative, got {shift} us")
        for e in a.elements:
            if e.slot in owner:
                raise CompositionError(f"element {e.symbol} of {a.name} has the slot {e.slot!r} of an element "
                                       f"of {owner[e.slot]}: slots must be unique across the agents")
            owner[e.slot] = a.name
            elements.append(replace(e, phase_us=e.phase_us + shift) if shift else e)
    links: list[Link] = [ln for a in agents for ln in a.links]
    between: list[Link] = []  # the links between agents
    open_ends: list[Transmission] = []
    for a in agents:
        for t in a.transmissions:
            peer = by_name.get(t.peer)
            if peer is None:
                open_ends.append(t)
                continue
            other = next((p for p in peer.transmissions if p.peer == a.name and p.element == t.peer_element
                          and p.buffer == t.peer_buffer), None)
            if other is None or other.direction == t.direction:
                raise CompositionError(
                    f"{a.name}'s transmission buffer {_symbol(a, t)} ({t.direction}) needs "
                    f"{'an output' if t.direction == 'input' else 'an input'} {t.peer_buffer} of {t.peer_element} in "
                    f"{peer.name}, which {peer.name} does not declare")
            if t.direction == "input":
                between.append(Link(t.peer_element, t.peer_buffer, t.element, t.buffer))
    links += between

    def initial_memory() -> dict[str, dict[str, Any]]:
        memory: dict[str, dict[str, Any]] = {}
        for a in agents:
            memory.update(a.initial_memory())
        return memory

    sources = list(dict.fromkeys(a.source for a in agents))
    name = name or " + ".join(by_name)
    plan = compose_plans(name, [plan_of(a) for a in agents], between, offsets)
    return AgentDefinition(name=name, source=", ".join(sources), elements=tuple(elements),
                           links=tuple(links), initial_memory=initial_memory, transmissions=tuple(open_ends),
                           members=agents, plan=plan)


def _symbol(agent: AgentDefinition, t: Transmission) -> str:
    try:
        return agent.element(t.element).buffers.get(t.buffer, t.buffer)
    except KeyError:
        return t.buffer
