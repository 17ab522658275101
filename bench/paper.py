"""The paper's agent as the benchmarks see it: what is particular to it comes from ``paper.toml``
(which spec, which behaviours, which spec fields the hand-written step reads and writes); what
follows from its structure (the control step, the vision step, the devices) is derived from
element kinds and links. So no bench module names a device, element, behaviour or memory field.

Also the one place that calls a generated transition function directly (:func:`context`,
:func:`call`), so that a change of their calling convention is a change here.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DATA = HERE / "paper.toml"


@dataclass(frozen=True)
class FieldRef:
    """A buffer or memory field of one element: ``getattr(state, where)[key]`` of its state."""

    element: str  # element slot
    where: str  # "inputs", "outputs" or "memory"
    key: str  # buffer or memory slot

    def read(self, states: Mapping[str, Any]) -> Any:
        """Its value in ``states`` (element slot -> anything with inputs/outputs/memory mappings:
        a scheduler's element views, a recording's snapshots)."""
        return getattr(states[self.element], self.where)[self.key]


@dataclass(frozen=True)
class Paper:
    spec: Path  # the spec file
    behaviour: str  # replayed by the step, vision and scaling sections; implemented by hand
    closed_loop_behaviours: tuple[str, ...]
    cpp_behaviours: tuple[str, ...] = ()  # run with both targets (bench/cpp_target.py)
    handwritten: Mapping[str, Mapping[str, tuple[str, str]]] = field(default_factory=dict)

    @property
    def spec_folder(self) -> Path:
        return self.spec.parent

    def world(self):
        """The world the spec runs in: its folder's world.toml (what spec-run picks without
        --world); SystemExit with spec-run's line when there is none (no world is built in)."""
        from easpec.harness.loader import find_world, no_world_message
        from easpec.runtime.world.description import load_world

        path = find_world(self.spec, None)
        if path is None:
            raise SystemExit(no_world_message(self.spec, "bench", f"put one beside it or change {DATA.name}'s spec"))
        return load_world(path)

    def handwritten_fields(self, agent, group: str) -> dict[str, FieldRef]:
        """bench/handwritten.py's names of ``group`` ("params", "inputs", "outputs") -> fields."""
        return {name: resolve(agent, element, symbol)
                for name, (element, symbol) in self.handwritten[group].items()}


def load(path: Path = DATA) -> Paper:
    with open(path, "rb") as f:
        data = tomllib.load(f)
    return Paper(spec=ROOT / data["spec"], behaviour=data["behaviour"],
                 closed_loop_behaviours=tuple(data["closed_loop_behaviours"]),
                 cpp_behaviours=tuple(data.get("cpp_behaviours", ())),
                 handwritten={g: {k: tuple(v) for k, v in fields.items()}
                              for g, fields in data.get("handwritten", {}).items()})


def _canonical(symbol: str) -> str:
    """A symbol as the generated module records it (``\\varepsilon`` is ``\\epsilon``, no spaces)."""
    return symbol.replace("\\varepsilon", "\\epsilon").replace("\\vartheta", "\\theta").replace(" ", "")


def resolve(agent, element: str, name: str) -> FieldRef:
    """A buffer or memory field of ``element`` (slot or symbol) by its spec symbol or slot."""
    inst = agent.element(element)
    d = inst.definition
    want = _canonical(name)
    for where, table in (("inputs", d.inputs), ("outputs", d.outputs)):
        for slot in table:
            if name == slot or want == _canonical(inst.buffers.get(slot, slot)):
                return FieldRef(inst.slot, where, slot)
    for slot in d.memory:
        if name == slot or want == _canonical(inst.memory_symbols.get(slot, slot)):
            return FieldRef(inst.slot, "memory", slot)
    raise KeyError(f"{DATA.name}: {inst.symbol} has no buffer or memory field {name!r}")


# ---- derived from the agent's structure ----------------------------------------------------------
def device_names(agent) -> tuple[str, ...]:
    """The devices the agent's real effectors and receptors are bound to, in declaration order."""
    return tuple(e.device for e in agent.elements if e.is_device)


def step_elements(scheduler, vision: bool = False) -> tuple[str, ...]:
    """The control step of the running behaviour: its control subsystems and the virtual
    effectors they feed; with ``vision``, also the virtual receptors they read under it (those
    not idle). Element slots, in declaration order (the order a tick runs them in)."""
    views = scheduler.elements
    control = {s for s, v in views.items() if v.kind == "control_subsystem" and not v.idle}
    chosen = set(control)
    for ln in scheduler.agent.links:
        if ln.producer in control and views[ln.consumer].kind == "virtual_effector":
            chosen.add(ln.consumer)
        if vision and ln.consumer in control and views[ln.producer].kind == "virtual_receptor" \
                and not views[ln.producer].idle:
            chosen.add(ln.producer)
    return tuple(s for s in views if s in chosen)


def vision_elements(scheduler) -> tuple[str, ...]:
    """The virtual receptors of the vision step (see :func:`step_elements`)."""
    return tuple(s for s in step_elements(scheduler, vision=True) if scheduler.elements[s].kind == "virtual_receptor")


def link_into(agent, element: str) -> tuple[str, str] | None:
    """(input buffer of ``element``, producer slot) of the first link into ``element`` from a
    device (a virtual receptor's camera frame), None if there is none."""
    devices = {e.slot for e in agent.elements if e.is_device}
    for ln in agent.links:
        if ln.consumer == element and ln.producer in devices:
            return ln.consumer_buffer, ln.producer
    return None


def link_out_of(agent, element: str, consumer_kind: str) -> str | None:
    """The output buffer of ``element`` linked to an element of ``consumer_kind``."""
    kinds = {e.slot: e.definition.kind for e in agent.elements}
    for ln in agent.links:
        if ln.producer == element and kinds[ln.consumer] == consumer_kind:
            return ln.producer_buffer
    return None


# ---- calling generated functions directly ----------------------------------------------------
def context(period_s: float) -> Any:
    """The third argument of a generated transition function: its step context (the element's
    period, s; a fallback counter of its own)."""
    from easpec.runtime.agent import StepContext

    return StepContext(period_s)


def call(fn: Callable, x, m, ctx) -> tuple[dict, dict]:
    """``fn(x, m, ctx)``: one transition function or step of an element on Records ``x`` (inputs)
    and ``m`` (memory); returns (outputs, memory updates)."""
    return fn(x, m, ctx)
