"""One step of one element, outside the scheduler: the element's transition functions (those of
one behaviour, for a control subsystem that has behaviours) computed from a snapshot of its input
buffers and memory at instant i, as the paper says elements can be tested -- independently."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from hypothesis import strategies as st

from easpec.runtime.agent import AgentDefinition, ElementDefinition, ElementInstance
from easpec.runtime.values import Record

from . import _generated, strategies

__all__ = ["ElementRun", "Snapshot", "StepResult", "runs", "run_of", "step"]


@dataclass(frozen=True)
class Snapshot:
    """An element's input buffers and memory at instant i (slot -> value)."""

    inputs: Mapping[str, Any]
    memory: Mapping[str, Any]


@dataclass
class StepResult:
    outputs: dict  # output buffer slot -> value at i+1
    memory: dict  # memory fields written (slot -> value at i+1)
    fallbacks: dict = field(default_factory=dict)  # spec line of a ?? -> times it fell back
    required: dict = field(default_factory=dict)  # invariant -> whether its assumption held (it was checked)
    defaulted: dict = field(default_factory=dict)  # invariant -> whether a ?? default of it was taken
    #: "source -> target" of each task transition leaving the run's behaviour -> whether its guard held
    guards: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ElementRun:
    """An element of an agent computing under one behaviour ("" : all its functions); ``cpp``, when
    given, the C++ twin of its fused step (``spec-test --target cpp``: easpec.native's step of
    :attr:`fused`, called as the Python one is), which the checks run too and compare with it."""

    agent: AgentDefinition
    instance: ElementInstance
    behaviour: str = ""
    cpp: Callable[..., Any] | None = field(default=None, compare=False, repr=False)

    @property
    def definition(self) -> type[ElementDefinition]:
        return self.instance.definition

    @property
    def functions(self) -> tuple[str, ...]:
        """Slots of the transition functions that run, in declaration order."""
        if self.behaviour:
            return tuple(self.instance.behaviours[self.behaviour])
        return tuple(self.definition.functions)

    @property
    def fused(self) -> str | None:
        """The generated step computing all of :attr:`functions` at once, if there is one."""
        return self.definition.fused_steps.get(self.behaviour)

    @property
    def period(self) -> float:
        return self.instance.period_us * 1e-6

    @property
    def label(self) -> str:
        return f"{self.instance.symbol} ({'behaviour ' + self.behaviour if self.behaviour else 'all functions'})"

    @property
    def test_name(self) -> str:
        """An identifier naming this run (for emitted tests)."""
        return "_".join(p for p in (self.instance.slot, self.behaviour) if p)

    def writes(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """The output buffers and memory fields the running functions write."""
        outs: list[str] = []
        mems: list[str] = []
        for f in self.functions:
            _, o, m = _generated.function_writes(self.definition, f)
            outs += [k for k in o if k not in outs]
            mems += [k for k in m if k not in mems]
        return tuple(outs), tuple(mems)

    def transitions(self) -> tuple:
        """The transitions of the element's tasks that leave the behaviour it runs (TransitionInfo),
        in written order: their guards are evaluated on the same snapshot as its step."""
        if not self.behaviour:
            return ()
        return tuple(t for task in self.definition.tasks.values() for t in task.leaving(self.behaviour))

    def initial_memory(self) -> dict:
        """The element's memory at instant 0, as the spec initialises it."""
        return dict(self.agent.initial_memory().get(self.instance.slot, {}))

    def input_values(self, **bounds: Any) -> st.SearchStrategy:
        """Whole input snapshots (slot -> value): each input drawn from its type, optional ones
        sometimes none."""
        return strategies.fields(self.definition.inputs, **bounds)

    def memory_values(self, memory: str = "around", **bounds: Any) -> st.SearchStrategy:
        """Whole memories (slot -> value): drawn around the spec's initial values
        (``memory="around"``), from the memory types alone (``"arbitrary"``), or kept at the
        initial values (``"initial"``)."""
        if memory not in ("around", "arbitrary", "initial"):
            raise ValueError(f"memory must be around, arbitrary or initial, not {memory!r}")
        if memory == "arbitrary":
            return strategies.fields(self.definition.memory, **bounds)
        initial = self.initial_memory()
        return st.just(initial) if memory == "initial" else strategies.fields(self.definition.memory, initial)

    def snapshots(self, memory: str = "around", **bounds: Any) -> st.SearchStrategy:
        """Snapshots to step from: :meth:`input_values` and :meth:`memory_values` together."""
        return st.builds(Snapshot, self.input_values(**bounds), self.memory_values(memory, **bounds))

    def step(self, snapshot: Snapshot, fused: bool = True, target: str = "python") -> StepResult:
        """One step from ``snapshot``: the fused step when there is one and ``fused``, else the
        functions one by one (all from the same snapshot, their writes merged); ``target="cpp"``:
        the C++ twin of the fused step (:attr:`cpp`)."""
        steps: tuple[Callable[..., Any], ...]
        if target == "cpp":
            if self.cpp is None:
                raise ValueError(f"{self.label}: no C++ step (spec-test --target cpp gives the runs it covers one)")
            steps = (self.cpp,)
        elif target == "python":
            names = (self.fused,) if fused and self.fused else self.functions
            steps = tuple(getattr(self.definition, name) for name in names)
        else:
            raise ValueError(f"target must be python or cpp, not {target!r}")
        x, m = Record(snapshot.inputs), Record(snapshot.memory)
        for v in (*snapshot.inputs.values(), *snapshot.memory.values()):
            _generated.freeze(v)  # values in buffers are immutable, as under the scheduler
        fallbacks = _generated.FallbackCounter()
        outputs: dict = {}
        memory: dict = {}
        for fn in steps:
            out, mem = _generated.call(fn, x, m, self.period, fallbacks)
            outputs.update(out)
            memory.update(mem)
        return StepResult(outputs, memory, dict(fallbacks))


def runs(agent: AgentDefinition) -> list[ElementRun]:
    """Every element with transition functions, once per behaviour if it has behaviours."""
    found = []
    for inst in agent.elements:
        if inst.is_device or not inst.definition.functions:
            continue
        for b in inst.behaviours or ("",):
            found.append(ElementRun(agent, inst, b))
    return found


def run_of(agent: AgentDefinition, element: str, behaviour: str = "") -> ElementRun:
    """The run of ``element`` (slot or spec symbol) under ``behaviour``."""
    inst = agent.element(element)
    if inst.behaviours and behaviour not in inst.behaviours:
        raise ValueError(f"{inst.symbol} computes under a behaviour: one of {', '.join(inst.behaviours)}")
    if not inst.behaviours and behaviour:
        raise ValueError(f"{inst.symbol} has no behaviours")
    return ElementRun(agent, inst, behaviour)


def step(element: ElementRun | ElementInstance, inputs: Mapping[str, Any], memory: Mapping[str, Any],
         behaviour: str = "") -> tuple[dict, dict]:
    """Call the generated code of one element directly: from input buffers and memory at instant
    i (slot -> value), its output buffers and its whole memory at instant i+1."""
    if isinstance(element, ElementInstance):
        if element.behaviours and behaviour not in element.behaviours:
            raise ValueError(f"{element.symbol} computes under a behaviour: one of {', '.join(element.behaviours)}")
        element = ElementRun(AgentDefinition("", "", (element,), (), dict), element, behaviour)
    result = element.step(Snapshot(dict(inputs), dict(memory)))
    return result.outputs, {**memory, **result.memory}
