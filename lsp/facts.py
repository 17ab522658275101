"""What the checked model and the text add to a declaration: its checked type (frames
included), where an input's data comes from, and the declaration as written, on one line.

The AST has the names and their spans; the model has the types the checker worked out. They meet
here by the keys both use (a symbol's canonical text, a statement's start).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

from easpec.compiler import model
from easpec.compiler.source import SourceFile, Span

#: the b of a transition function ^{a,b}f: whom it computes for
DESTINATIONS = {
    "c": "the control subsystem", "e": "the virtual effectors", "r": "the virtual receptors",
    "E": "the real effectors", "R": "the real receptors", "T": "other agents (transmission buffers)",
}

_COMMENT_OR_STRING = re.compile(r'"[^"\n]*"|%[^\n]*')
_LONGEST = 240


def declared_text(source: SourceFile, span: Span) -> str:
    """The text of ``span``, comments dropped and white space collapsed: a declaration as written,
    for a hover or a completion's detail."""
    if span.file != source.name or span.line < 1:
        return ""
    lines = [source.line(n) for n in range(span.line, max(span.end_line, span.line) + 1)]
    if span.end_line == span.line:
        lines[0] = lines[0][span.column - 1:span.end_column - 1]
    else:
        lines[0] = lines[0][span.column - 1:]
        lines[-1] = lines[-1][:span.end_column - 1]
    text = "\n".join(lines)
    text = _COMMENT_OR_STRING.sub(lambda m: m[0] if m[0].startswith('"') else "", text)
    text = " ".join(text.split())
    return text if len(text) <= _LONGEST else text[:_LONGEST - 1] + "…"


def function_note(symbol_text: str, left_sup: tuple[str, ...]) -> str:
    """What ^{a,b}f computes, from its left superscript: b = a is the element's own memory."""
    if len(left_sup) != 2:
        return ""
    source, destination = left_sup
    if source == destination:
        return f"`{symbol_text}` computes the memory of its element for instant i+1"
    whom = DESTINATIONS.get(destination, f"the {destination} elements")
    return f"`{symbol_text}` computes the output buffers toward {whom} for instant i+1"


@dataclass
class ElementFacts:
    """The checker's view of one element: types of its buffers, memory fields and values."""

    buffers: dict[str, str] = field(default_factory=dict)  # symbol -> type
    fields: dict[str, str] = field(default_factory=dict)  # memory field -> type
    values: dict[tuple[int, int], str] = field(default_factory=dict)  # statement start -> type
    links: dict[str, str] = field(default_factory=dict)  # buffer symbol -> where it comes from / goes


@dataclass
class Facts:
    elements: dict[str, ElementFacts] = field(default_factory=dict)  # element symbol -> its facts
    constants: dict[str, str] = field(default_factory=dict)  # constant symbol -> type

    def element(self, key: str) -> ElementFacts:
        """The facts of element ``key`` (new, empty ones for an element the checker did not reach)."""
        return self.elements.setdefault(key, ElementFacts())


def facts_of(checked: model.CheckedSpec | None) -> Facts:
    """The types and links of a checked spec (nothing when it did not get that far)."""
    facts = Facts()
    if checked is None:
        return facts
    facts.constants = {c.symbol.text(): str(c.type) for c in checked.constants}
    for agent in checked.agents:
        for element in agent.elements:
            facts.elements[element.symbol.text()] = _element_facts(element)
        _add_links(agent, facts)
    return facts


def _element_facts(element: model.ElementDef) -> ElementFacts:
    found = ElementFacts()
    for buffer in (*element.inputs, *element.outputs):
        found.buffers[buffer.symbol.text()] = str(buffer.type)
    for memory_field in element.memory:
        found.fields[memory_field.name] = str(memory_field.type)
    for function in element.functions:
        for statement in function.statements:
            # (a value an operation's body names: the type of its first call)
            found.values.setdefault((statement.span.line, statement.span.column), str(statement.type))
    return found


def _add_links(agent: model.AgentDef, facts: Facts) -> None:
    """Where each input's data comes from and where each output's goes, by the links."""
    elements = {e.slot: e for e in agent.elements}
    buffers = {(e.slot, b.slot): b.symbol.text() for e in agent.elements for b in (*e.inputs, *e.outputs)}
    for link in agent.links:
        producer, consumer = elements.get(link.producer), elements.get(link.consumer)
        if producer is None or consumer is None:
            continue
        out = buffers.get((link.producer, link.producer_buffer), "?")
        into = buffers.get((link.consumer, link.consumer_buffer), "?")
        facts.element(consumer.symbol.text()).links[into] = f"from `{out}` of `{producer.symbol.text()}`"
        links = facts.element(producer.symbol.text()).links
        to = f"`{into}` of `{consumer.symbol.text()}`"
        links[out] = f"{links[out]}, {to}" if out in links else f"to {to}"
    for t in agent.transmissions:
        owner = elements.get(t.element)
        if owner is not None:
            toward = "from" if t.buffer.direction == "input" else "to"
            facts.element(owner.symbol.text()).links[t.buffer.symbol.text()] = (
                f"{toward} `{t.peer_buffer.text()}` of `{t.peer_element.text()}` in agent `{t.peer.text()}`")
