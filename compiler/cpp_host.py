"""The C++ host of an agent (``spec-compile --target cpp`` writes ``AGENT_agent.hpp`` beside
``AGENT_native.cpp``): a header a C++ program includes to run the agent with no Python.

It holds the agent's plain C++ steps (``cpp.py``'s, the same text as in ``AGENT_native.cpp``) and
a class ``easpec::AGENT::Agent`` that runs them as the Python scheduler does, on the compiler's
plan (``plan.py``: the elements' clocks, the links, what runs under each behaviour): every element's
buffers (``easpec/host.hpp``: an input's value with its times and history, an output's with its
time and origin) and memory (the spec's initial values), the instant written out at compile time
(compute every element due from the snapshot at i, commit for i+1, then transport), the age limits,
the ``??`` fallbacks counted by spec line, and the spec's invariants of the steps it runs, checked
after each step and counted as the Python monitor counts them (``cpp_invariants.py``: ``agent.invariants``;
those it cannot evaluate in C++ it names, with why). The devices are the program's: an abstract ``Devices``
with a ``read_NAME``/``write_NAME`` per real effector and receptor, by its device name; the
kinematic models that ``load_kinematic_model`` loads are given to the constructor.

It runs the behaviours under which every running element is C++: virtual receptors (their work
is OpenCV's on images) and tasks (their guards are evaluated in Python) are not covered, and the
header says which behaviours it runs and why not the others. Text only; imports no native code.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

from easpec.runtime.plan import AgentPlan, RunPlan, StepPlan

from . import model
from . import spec_types as ty
from .cpp import (
    CPP_WORDS,
    NATIVE_OPERATIONS,
    Unit,
    Unsupported,
    build_unit,
    cpp_literal,
    cpp_type,
    site_text,
    string_literal,
    value_type,
)
from .cpp import steps_text as _steps_text
from .cpp_invariants import InvariantCode, invariant_code, sites_text
from .plan import plan_of_agent

#: operations of initial values only, with a C++ twin in easpec/host.hpp
_INITIAL_OPERATIONS = {"geometry:pose": "host::pose", "vision:plane_in_camera": "host::plane_in_camera"}
_KINEMATIC_MODEL = "kinematics:load_kinematic_model"


@dataclass
class Host:
    """What the host of one agent runs: the behaviours it covers (name -> element slot -> the step
    method it computes; "" for a device), those it does not and why, the elements any covered
    behaviour runs (declaration order), and the C++ types of their buffers (slot, buffer) -> type."""

    spec: model.CheckedSpec
    agent: model.AgentDef
    plan: AgentPlan
    unit: Unit
    modes: dict[str, dict[str, str]] = field(default_factory=dict)
    refused: dict[str, str] = field(default_factory=dict)
    held: list[model.ElementDef] = field(default_factory=list)
    types: dict[tuple[str, str], str] = field(default_factory=dict)
    control: str | None = None
    step_plans: dict[tuple[str, str], StepPlan] = field(default_factory=dict)  # (slot, method) -> its step
    invariants: list["HostInvariant"] = field(default_factory=list)  # those it checks, in C++
    unchecked: dict[str, str] = field(default_factory=dict)  # element.invariant -> why it is not checked
    invariant_sites: list[tuple[str, ...]] = field(default_factory=list)


@dataclass(frozen=True)
class HostInvariant:
    """An invariant the host checks: its element, definition, C++ function, and the behaviours (by
    their index in the host's) under which it is required."""

    element: model.ElementDef
    invariant: model.InvariantDef
    code: InvariantCode
    modes: tuple[int, ...]

    @property
    def key(self) -> str:
        """``element.invariant``, as the Python monitor names it."""
        return f"{self.element.symbol.text()}.{self.invariant.name}"


def _device_types(el: model.ElementDef) -> dict[tuple[str, str], str]:
    """A device's buffers as C++ types; its outputs share one reading, so one type."""
    types = {(el.slot, b.slot): cpp_type(b.type) for b in (*el.inputs, *el.outputs)}
    if len({types[(el.slot, b.slot)] for b in el.outputs}) > 1:
        raise Unsupported("outputs of different types from one reading")
    if not _identifier(el.device or el.slot):
        raise Unsupported(f"its device name {el.device!r} is not a C++ name")
    return types


def _identifier(name: str) -> bool:
    return name.isidentifier() and name.isascii() and name not in CPP_WORDS


def _method(run: RunPlan, slot: str) -> str | None:
    step = run.step(slot)
    return step.fused or (step.functions[0] if len(step.functions) == 1 else None)


def _element_types(host: Host, el: model.ElementDef, method: str | None) -> dict[tuple[str, str], str]:
    """The C++ types of a running element's buffers (Unsupported: it cannot run in C++, why)."""
    if el.kind.is_device:
        return _device_types(el)
    if el.kind == "virtual_receptor":
        raise Unsupported("a virtual receptor: its work is OpenCV's on images (Python)")
    if method is None or not any(c.definition == el.definition and c.method == method for c in host.unit.steps):
        missing = dict(next((c.missing for c in host.unit.coverage if c.definition == el.definition), ()))
        raise Unsupported(f"its step {method}: {missing.get(method or '', 'no C++ step')}")
    return {(el.slot, b.slot): _qualified(host, host.unit.field_types[(el.definition, b.slot)])
            for b in (*el.inputs, *el.outputs)}


def _qualified(host: Host, ct: str) -> str:
    """A C++ type of the unit as the host's namespace names it (the record structs are the unit's)."""
    return re.sub(r"\b(rec_\d+)\b", rf"::{host.unit.namespace}::\1", ct)


def _cover(host: Host, name: str, runs: tuple[str, ...]) -> None:
    """Whether behaviour ``name`` runs in C++: each of its running elements' steps and types."""
    elements = {e.slot: e for e in host.agent.elements}
    control = host.control
    if control is not None and name in {t.name for t in elements[control].tasks}:
        host.refused[name] = "a task: its guards are evaluated by the Python scheduler"
        return
    run = host.plan.run({control: name} if control else {})
    steps, types, plans = {}, {}, {}
    try:
        for slot in sorted(runs, key=lambda s: elements[s].kind != "virtual_receptor"):  # (the reason first)
            el = elements[slot]
            steps[slot] = "" if el.kind.is_device else (_method(run, slot) or "")
            types.update(_element_types(host, el, steps[slot] or None))
            _memory_lines(host, el)
            plans[(slot, steps[slot])] = run.step(slot)
    except Unsupported as exc:
        host.refused[name] = f"{el.symbol.text()}: {exc}"
        return
    host.modes[name] = steps
    host.types.update(types)
    host.step_plans.update(plans)


def plan_host(spec: model.CheckedSpec, agent: model.AgentDef, unit: Unit | None = None) -> Host:
    """What the C++ host of ``agent`` covers, from the compiler's plan and the C++ steps."""
    plan = plan_of_agent(agent)
    host = Host(spec, agent, plan, unit or build_unit(spec, agent))
    controls = {m.control for m in plan.modes}
    if len(controls) > 1:
        host.refused = {m.name: "several control subsystems choose behaviours" for m in plan.modes}
        return host
    host.control = next(iter(controls))
    for mode in plan.modes:
        _cover(host, mode.name, mode.runs)
    running = {slot for steps in host.modes.values() for slot in steps}
    host.held = [e for e in agent.elements if e.slot in running]
    for el in host.held:
        for inv in () if el.kind.is_device else el.invariants:
            _plan_invariant(host, el, inv)
    return host


def _plan_invariant(host: Host, el: model.ElementDef, inv: model.InvariantDef) -> None:
    """Whether the host checks ``inv`` of ``el`` (under the covered behaviours that require it), or why not."""
    modes = tuple(i for i, (name, steps) in enumerate(host.modes.items())
                  if el.slot in steps and (not inv.behaviour or inv.behaviour == name))
    if not modes:
        return
    key = f"{el.symbol.text()}.{inv.name}"
    try:
        code = invariant_code(host.spec, el, inv, host.invariant_sites)
    except Unsupported as exc:
        host.unchecked[key] = str(exc)
        return
    codes = {c.method: c for c in host.unit.steps if c.definition == el.definition}
    names = list(host.modes)
    for i in modes:
        method = host.modes[names[i]][el.slot]
        unwritten = [s for s in code.outputs if s not in codes[method].outputs]
        if unwritten:
            host.unchecked[key] = f"it reads {', '.join(unwritten)}, which the step {method} does not write"
            return
    host.invariants.append(HostInvariant(el, inv, code, modes))


# ---- initial values ---------------------------------------------------------------------------
def _initial(host: Host, ir: model.IR) -> str:
    """An initial value as a C++ expression: literals, vectors, trajectories, constants, and the
    operations with a C++ twin (``load_kinematic_model``: the models the program gives)."""
    if isinstance(ir, model.Lit):
        return cpp_literal(ir.python)
    if isinstance(ir, model.ListLit):
        items = [_initial(host, i) for i in ir.items]
        if ir.kind == "vector":
            return f"gen::vector({{{', '.join(f'static_cast<double>({i})' for i in items)}}})"
        return f"std::vector<ops::Pose>{{{', '.join(items)}}}"
    if isinstance(ir, model.Ref) and ir.space == "constant":
        k = next(k for k in host.spec.constants if k.slot == ir.slot)
        return _initial(host, k.value)
    if isinstance(ir, model.Op) and ir.function == "rt.neg" and not ir.lifted:
        return f"(-{_initial(host, ir.args[0])})"
    if isinstance(ir, model.Op) and not ir.lifted:
        return _initial_call(host, ir)
    raise Unsupported(f"the initial value at {site_text(ir.span)}")


def _initial_call(host: Host, ir: model.Op) -> str:
    op = next((o for o in host.spec.operations if o.slot == ir.function), None)
    key = f"{op.module.rsplit('.', 1)[-1]}:{op.function}" if op is not None else ir.function
    if key == _KINEMATIC_MODEL and len(ir.args) == 1 and isinstance(ir.args[0], model.Lit):
        name = ir.args[0].python
        if not (name[:1] in "'\"" and name[-1:] == name[:1] and name[1:-1].isprintable() and "\\" not in name):
            raise Unsupported(f"the kinematic model name {name}")
        return f"host::kinematic_model(models, {string_literal(name[1:-1])})"
    args = ", ".join(_initial(host, a) for a in ir.args)
    if key in _INITIAL_OPERATIONS:
        return f"{_INITIAL_OPERATIONS[key]}({args})"
    if key in NATIVE_OPERATIONS and op is not None and op.module.startswith("easpec.runtime.ops."):
        return f"ops::{op.function}({args})"
    raise Unsupported(f"the initial value at {site_text(ir.span)}: {op.name if op else ir.function} has no C++ twin")


def _memory_lines(host: Host, el: model.ElementDef) -> list[str]:
    """The element's memory at instant 0, as the Python target's initial_memory gives it: a static
    function of the class (the program may ask for it before it has an Agent)."""
    if el.kind.is_device:
        return []
    e = f"::{host.unit.namespace}::{el.definition}"
    lines = [f"  /// {el.symbol.text()}'s memory at instant 0 (its kinematic models from ``models``)",
             f"  static {e}::Memory initial_{el.slot}(const host::KinematicModels& models) {{",
             "    (void)models;", f"    {e}::Memory m;"]
    for f in el.memory:
        ct = _qualified(host, host.unit.field_types[(el.definition, f.slot)])
        value = "std::nullopt" if isinstance(f.initial, model.Lit) and f.initial.python == "None" \
            else f"gen::as<{ct}>({_initial(host, f.initial)})"
        lines.append(f"    m.{f.slot} = {value};  // {site_text(f.span)}  {f.name}")
    return lines + ["    return m;", "  }"]


# ---- the header ---------------------------------------------------------------------------------
def _methods(host: Host, slot: str) -> list[str]:
    """The steps an element computes under the covered behaviours, in a fixed order (its index in
    the header's mode table)."""
    return list(dict.fromkeys(steps[slot] for steps in host.modes.values() if slot in steps))


def _device_name(el: model.ElementDef) -> str:
    return el.device or el.slot


def _reading_type(host: Host, el: model.ElementDef) -> str | None:
    return host.types[(el.slot, el.outputs[0].slot)] if el.outputs else None


def _devices_class(host: Host) -> list[str]:
    lines = ["/// The agent's real effectors and receptors, by their device names: the program implements them",
             "/// (a real robot's drivers, or fakes). At its tick a real effector is written each input that holds",
             "/// a value, then read; a real receptor is read. One reading goes to every output buffer.",
             "class Devices {", " public:", "  virtual ~Devices() = default;"]
    for el in host.held:
        if not el.kind.is_device:
            continue
        name, what = _device_name(el), f"{el.symbol.text()} ({el.kind.value}, device \"{el.device}\", {site_text(el.span)})"
        for b in el.inputs:
            method = f"write_{name}" if len(el.inputs) == 1 else f"write_{name}_{b.slot}"
            v = value_type(host.types[(el.slot, b.slot)])
            lines += [f"  /// {what}: its command, {b.symbol.text()}", f"  virtual void {method}(const {v}& value) = 0;"]
        if el.outputs:
            to = ", ".join(b.symbol.text() for b in el.outputs)
            lines += [f"  /// {what}: its reading, to {to}", f"  virtual {_reading_type(host, el)} read_{name}() = 0;"]
    return lines + ["};", ""]


def _state_struct(host: Host, el: model.ElementDef) -> list[str]:
    """An element's state: its buffers, memory (and what its step at i wrote, for i+1), clock."""
    slot, ns = el.slot, host.unit.namespace
    lines = [f"  /// {el.symbol.text()} ({el.kind.value}, {site_text(el.span)})", f"  struct State_{slot} {{"]
    for b in el.inputs:
        lines.append(f"    host::Input<{value_type(host.types[(slot, b.slot)])}> {b.slot};  "
                     f"// {site_text(b.span)}  {b.symbol.text()}")
    for b in el.outputs:
        lines.append(f"    host::Output<{value_type(host.types[(slot, b.slot)])}> {b.slot};  "
                     f"// {site_text(b.span)}  {b.symbol.text()}")
    if el.kind.is_device:
        if el.outputs:
            lines.append(f"    {_reading_type(host, el)} reading{{}};  // its reading at i, committed for i+1")
    else:
        e = f"::{ns}::{el.definition}"
        lines += [f"    {e}::Memory memory;  // at i", f"    {e}::Outputs y;  // what its step at i wrote, for i+1",
                  f"    {e}::Memory n;  // its memory for i+1"]
    lines += ["    int method = -1;  // the step it computes under the behaviour run (-1: idle)",
              "    std::int64_t next_us = host::NEVER;  // its next tick",
              "    std::int64_t step = 0;  // how many steps it has committed", f"  }} {slot};"]
    return lines


def _compute_device(host: Host, el: model.ElementDef) -> list[str]:
    name = _device_name(el)
    lines = [f"  bool compute_{el.slot}(bool write) {{", f"    auto& e = {el.slot};"]
    for b in el.inputs:
        method = f"write_{name}" if len(el.inputs) == 1 else f"write_{name}_{b.slot}"
        lines.append(f"    if (write && e.{b.slot}.value) devices_.{method}(*e.{b.slot}.value);")
    if el.outputs:
        lines.append(f"    e.reading = devices_.read_{name}();")
    lines += ["    return true;", "  }", f"  void commit_{el.slot}(std::int64_t now, bool counted = true) {{",
              f"    auto& e = {el.slot};"]
    for b in el.outputs:
        v = value_type(host.types[(el.slot, b.slot)])
        lines += [f"    e.{b.slot}.value = gen::as<std::optional<{v}>>(e.reading);",
                  f"    e.{b.slot}.time_us = now;", f"    e.{b.slot}.origin_us = now;"]
    lines += [f"    e.{b.slot}.fresh = false;" for b in el.inputs]
    return lines + ["    if (counted) ++e.step;", "  }"]


def _compute_virtual(host: Host, el: model.ElementDef) -> list[str]:
    """Its step at instant i, from the snapshot of its inputs (none when older than their limit)
    and memory; what it writes is kept for the commit."""
    slot, ns, e = el.slot, host.unit.namespace, f"::{host.unit.namespace}::{el.definition}"
    methods = _methods(host, slot)
    codes = {c.method: c for c in host.unit.steps if c.definition == el.definition}
    required = [b.slot for b in el.inputs if not isinstance(b.type, ty.OptionalT)]
    lines = [f"  bool compute_{slot}(std::int64_t now) {{", f"    auto& e = {slot};"]
    if required:
        lines.append(f"    if ({' || '.join(f'!e.{r}.value' for r in required)}) return false;  // not ready yet")
    lines.append(f"    {e}::Inputs x;")
    for b in el.inputs:
        age = -1 if b.max_age_us is None else b.max_age_us
        lines.append(f"    x.{b.slot} = gen::as<{host.types[(slot, b.slot)]}>"
                     f"(host::snapshot(e.{b.slot}, now, {age}, stale_reads));")
    lines += [f"    {e}::Times t;", f"    t.period = gen::seconds({el.period_us});", "    t.now_us = now;"]
    checked = [v for v in host.invariants if v.element.slot == slot]
    times = {s for m in methods for s, _ in codes[m].times} | {s for v in checked for s in v.code.times}
    lines += [f"    t.{s} = e.{s}.time();" for s in sorted(times)]
    lines += ["    gen::Fallbacks fell_back;", "    e.n = e.memory;", "    switch (e.method) {"]
    lines += [f"      case {i}: e.y = {e}::{m}(x, e.memory, e.n, t, fell_back); break;" for i, m in enumerate(methods)]
    lines += ["      default: return false;", "    }", f"    host::count(fallbacks, fell_back, ::{ns}::SITES);"]
    return lines + [f"    check_{slot}(x, t, now);"] * bool(checked) + ["    return true;", "  }"]


def _check(host: Host, el: model.ElementDef) -> list[str]:
    """The invariants of an element's step at ``now`` that the behaviour run requires, on the snapshot
    at i (x, its memory) and the step's results (y, n); their ?? counted apart from the run's."""
    checked = [(k, v) for k, v in enumerate(host.invariants) if v.element.slot == el.slot]
    if not checked:
        return []
    e, ns = f"::{host.unit.namespace}::{el.definition}", host.unit.namespace
    lines = [f"  void check_{el.slot}(const {e}::Inputs& x, const {e}::Times& t, std::int64_t now) {{",
             f"    auto& e = {el.slot};", "    gen::Fallbacks fell_back;"]
    for k, v in checked:
        lines.append(f"    host::tally(invariants, invariant_rows_[{k}], [&] {{ return ::{ns}::{v.code.function}"
                     f"(x, e.memory, e.y, e.n, t, fell_back); }}, now);  // {v.key}")
    return lines + [f"    host::count(invariant_fallbacks, fell_back, ::{ns}::INVARIANT_SITES);", "  }"]


def _commit_virtual(host: Host, el: model.ElementDef) -> list[str]:
    """The commit for i+1: the outputs its step wrote, their times and origins (the oldest origin
    of the inputs each depends on, as the plan says), its memory; its inputs are no longer new."""
    slot = el.slot
    codes = {c.method: c for c in host.unit.steps if c.definition == el.definition}
    lines = [f"  void commit_{slot}(std::int64_t now) {{", f"    auto& e = {slot};", "    switch (e.method) {"]
    for i, m in enumerate(_methods(host, slot)):
        origins = dict(host.step_plans[(slot, m)].origins)
        lines.append(f"      case {i}:  // {m}")
        for k in codes[m].outputs:
            deps = ", ".join(f"e.{r}.origin_us" for r in origins.get(k, ()))
            lines += [f"        e.{k}.value = gen::as<std::optional<{value_type(host.types[(slot, k)])}>>(e.y.{k});",
                      f"        e.{k}.time_us = now;",
                      f"        e.{k}.origin_us = {f'host::oldest(now, {{{deps}}})' if deps else 'now'};"]
        lines.append("        break;")
    lines += ["      default: break;", "    }", "    e.memory = std::move(e.n);"]
    return lines + [f"    e.{b.slot}.fresh = false;" for b in el.inputs] + ["    ++e.step;", "  }"]


def _links(host: Host, producer: str | None = None) -> list[str]:
    """Transport (between steps) over the links between held elements, out of ``producer``, or all."""
    held = {e.slot for e in host.held}
    return [f"    host::receive({ln.consumer}.{ln.consumer_buffer}, {ln.producer}.{ln.producer_buffer}, now);"
            for ln in host.plan.links if ln.producer in held and ln.consumer in held
            and producer in (None, ln.producer)]


def _tick(host: Host) -> list[str]:
    """One instant, written out: every element due computes from the snapshot at i, all commit
    for i+1, the links out of those that ran carry their outputs, the clocks move on."""
    lines = ["  /// Runs every element due at the next event (the Python Scheduler.tick).", "  void tick() {",
             "    const std::int64_t now = next_event_us();", "    if (now >= host::NEVER) return;",
             "    time_us_ = now;"]
    for el in host.held:
        arg = "true" if el.kind.is_device else "now"
        lines.append(f"    const bool due_{el.slot} = {el.slot}.next_us == now;")
        lines.append(f"    const bool ran_{el.slot} = due_{el.slot} && compute_{el.slot}({arg});")
    lines += [f"    if (ran_{el.slot}) commit_{el.slot}(now);" for el in host.held]
    for el in host.held:
        links = _links(host, el.slot)
        if links:
            lines += [f"    if (ran_{el.slot}) {{", *("  " + ln for ln in links), "    }"]
    lines += [f"    if (due_{el.slot}) {el.slot}.next_us += {el.period_us};" for el in host.held]
    return lines + ["  }"]


def _constructor(host: Host) -> list[str]:
    """The agent at instant 0 under ``behaviour``: its memory, its clocks (idle elements never
    tick), the real elements' first readings in their outputs and carried to their consumers."""
    lines = ["  /// The agent at instant 0 running ``behaviour`` (one of BEHAVIOURS; std::invalid_argument",
             "  /// otherwise); ``models``: the kinematic models its initial memory loads, by name.",
             "  Agent(Devices& devices, const std::string& behaviour, const host::KinematicModels& models = {})",
             "      : devices_(devices), mode_(mode_of(behaviour)), behaviour_(behaviour) {"]
    for el in host.held:
        lines += [f"    {el.slot}.{b.slot}.history_us = {b.history_us};" for b in el.inputs if b.history_us is not None]
        if not el.kind.is_device:
            lines.append(f"    {el.slot}.memory = initial_{el.slot}(models);")
    table = ", ".join("{" + ", ".join(str(_methods(host, e.slot).index(steps[e.slot]) if e.slot in steps else -1)
                                      for e in host.held) + "}" for steps in host.modes.values())
    lines.append(f"    static constexpr int METHODS[{len(host.modes)}][{len(host.held)}] = {{{table}}};")
    for i, el in enumerate(host.held):
        lines += [f"    {el.slot}.method = METHODS[mode_][{i}];",
                  f"    if ({el.slot}.method >= 0) {el.slot}.next_us = {el.phase_us};"]
    for el in host.held:
        if el.kind.is_device and el.outputs:
            lines.append(f"    if ({el.slot}.method >= 0 && compute_{el.slot}(false)) commit_{el.slot}(0, false);")
    return lines + _invariant_rows(host) + ["    const std::int64_t now = 0;", *_links(host), "  }"]


def _invariant_rows(host: Host) -> list[str]:
    """The invariants the behaviour run requires, each a row of ``invariants`` (in INVARIANTS' order)."""
    if not host.invariants:
        return []
    table = ", ".join("{" + ", ".join("true" if i in v.modes else "false" for v in host.invariants) + "}"
                      for i in range(len(host.modes)))
    return [f"    static constexpr bool REQUIRED[{len(host.modes)}][{len(host.invariants)}] = {{{table}}};",
            f"    for (std::size_t k = 0; k < {len(host.invariants)}; ++k) {{",
            "      invariant_rows_[k] = REQUIRED[mode_][k] ? static_cast<int>(invariants.size()) : -1;",
            "      if (REQUIRED[mode_][k]) invariants.push_back({INVARIANTS[k].first, INVARIANTS[k].second});",
            "    }"]


def _mode_of(host: Host) -> list[str]:
    known = ", ".join(host.modes)
    refused = "; ".join(f"{n}: {why}" for n, why in host.refused.items())
    return ["  static int mode_of(const std::string& behaviour) {",
            "    for (std::size_t i = 0; i < BEHAVIOURS.size(); ++i)",
            "      if (behaviour == BEHAVIOURS[i]) return static_cast<int>(i);",
            f"    throw std::invalid_argument(\"the C++ host of \" {string_literal(host.agent.symbol.text())} \" runs \" {string_literal(known or 'nothing')} "
            f"\", not '\" + behaviour + \"'\" {string_literal((' (' + refused + ')') if refused else '')});", "  }"]


def _plan_data(host: Host) -> list[str]:
    """The plan, as data (host.hpp's structs): the elements, their links, what each behaviour runs."""
    index = {e.slot: i for i, e in enumerate(host.agent.elements)}
    elements = [f"    {{{string_literal(e.slot)}, {string_literal(e.symbol.text())}, {string_literal(e.kind.value)}, {e.period_us}, {e.phase_us}}},"
                for e in host.agent.elements]
    links = [f"    {{{index[ln.producer]}, {string_literal(ln.producer_buffer)}, {index[ln.consumer]}, {string_literal(ln.consumer_buffer)}}},"
             for ln in host.plan.links]
    control = -1 if host.control is None else index[host.control]
    modes = [f"    {{{control}, {string_literal(name)}, {{{', '.join(str(index[s]) for s in steps)}}}}},"
             for name, steps in host.modes.items()]
    return ["/// The agent's elements (declaration order: the order of one instant's steps), its links, and",
            "/// what runs under each behaviour the host covers (easpec/host.hpp; runtime/plan.py).",
            "inline const std::vector<host::ElementPlan> ELEMENTS = {", *elements, "};",
            "inline const std::vector<host::LinkPlan> LINKS = {", *links, "};",
            "inline const std::vector<host::ModePlan> MODES = {", *modes, "};",
            "/// The behaviours and tasks it does not run in C++, and why.",
            "inline const std::vector<std::pair<const char*, const char*>> NOT_COVERED = {",
            *(f"    {{{string_literal(n)}, {string_literal(why)}}}," for n, why in host.refused.items()), "};",
            "/// The invariants it checks (element.invariant, spec line) and those it does not, and why.",
            "inline const std::vector<std::pair<const char*, const char*>> INVARIANTS = {",
            *(f"    {{{string_literal(v.key)}, {string_literal(v.invariant.span.location())}}}," for v in host.invariants),
            "};", "inline const std::vector<std::pair<const char*, const char*>> INVARIANTS_NOT_CHECKED = {",
            *(f"    {{{string_literal(n)}, {string_literal(why)}}}," for n, why in host.unchecked.items()), "};", ""]


def _invariants_text(host: Host) -> list[str]:
    """The invariant functions (cpp_invariants.py), in the steps' namespace, and their ?? sites."""
    if not host.invariants:
        return []
    return [f"namespace {host.unit.namespace} {{", "",
            "/// The spec lines of each ?? site an invariant counts (what its gen::Fallbacks indexes).",
            f"inline const std::vector<std::vector<const char*>> INVARIANT_SITES = {{{sites_text(host.invariant_sites)}}};",
            "", *(line for v in host.invariants for line in v.code.lines), f"}}  // namespace {host.unit.namespace}", ""]


def checks_said(host: Host) -> str:
    """What the host checks of the spec's invariants, in a sentence (the header's, spec-compile's)."""
    checked = ", ".join(v.key for v in host.invariants) or "none"
    return f"checks invariants: {checked}" + "".join(f"; not {n}: {why}" for n, why in host.unchecked.items())


def _agent_class(host: Host) -> list[str]:
    names = ", ".join(string_literal(n) for n in host.modes)
    lines = [f"/// {host.agent.symbol.text()}, run as the Python scheduler runs it: simulated time, integer microseconds;",
             "/// tick() runs the next instant, run_until(t) every instant up to t. Its elements' state is public",
             "/// (read it; the program changes it only through its Devices).", "class Agent {", " public:",
             f"  inline static const std::vector<std::string> BEHAVIOURS = {{{names}}};", ""]
    lines += _constructor(host)
    for el in host.held:
        lines += _memory_lines(host, el)
    lines += ["", "  const std::string& behaviour() const { return behaviour_; }",
              "  /// The time of the last instant run (0 before the first).",
              "  std::int64_t time_us() const { return time_us_; }",
              "  /// The time of the next instant (host::NEVER: nothing ever ticks).",
              "  std::int64_t next_event_us() const {", "    std::int64_t t = host::NEVER;"]
    lines += [f"    if ({el.slot}.next_us < t) t = {el.slot}.next_us;" for el in host.held]
    lines += ["    return t;", "  }", *_tick(host),
              "  /// Runs every instant up to ``t_us`` (the Python Scheduler.run_until).",
              "  void run_until(std::int64_t t_us) {", "    while (next_event_us() <= t_us) tick();", "  }", "",
              "  /// How often each ?? of the spec fell back, by spec line; the inputs hidden for their age.",
              "  host::FallbackCounter fallbacks;", "  std::int64_t stale_reads = 0;",
              "  /// The invariants of its steps the behaviour run requires (INVARIANTS' that apply), counted as",
              "  /// the Python monitor counts them; the ?? of what they require, by spec line (not the run's).",
              "  host::InvariantTable invariants;", "  host::FallbackCounter invariant_fallbacks;", ""]
    for el in host.held:
        lines += _state_struct(host, el)
    lines += ["", " private:", "  Devices& devices_;", "  int mode_;", "  std::string behaviour_;",
              "  std::int64_t time_us_ = 0;", *_mode_of(host)]
    if host.invariants:
        lines.append(f"  int invariant_rows_[{len(host.invariants)}] = {{}};  // INVARIANTS' row in invariants (-1: not required)")
    for el in host.held:
        lines += _compute_device(host, el) if el.kind.is_device else \
            _compute_virtual(host, el) + _check(host, el) + _commit_virtual(host, el)
    return lines + ["};", ""]


def generate_host(spec: model.CheckedSpec, agent: model.AgentDef, version: str,
                  unit: Unit | None = None) -> tuple[str, Host]:
    """``AGENT_agent.hpp``: the agent's plain C++ steps and the class that runs them (see the
    module), and what it covers."""
    host = plan_host(spec, agent, unit)
    ns = agent.slot
    said = [f"//   not {n}: {why}" for n, why in host.refused.items()]
    said.append(f"// It checks invariants: {', '.join(v.key for v in host.invariants) or 'none'}"
                " (after each step of theirs that the behaviour run requires).")
    said += [f"//   not {n}: {why}" for n, why in host.unchecked.items()]
    body = (_devices_class(host) + _agent_class(host)) if host.modes else []
    return "\n".join([
        f"// {spec.source}, agent {agent.symbol.text()}: a C++ host of its steps, no Python (spec-compile --target cpp, "
        f"easpec {version}).",
        "// Generated: do not edit. A program includes it, implements Devices and runs an Agent (docs/embedding.md).",
        f"// It runs: {', '.join(host.modes) or 'nothing'} (every element running under them is C++).", *said,
        "#pragma once", "", "#include <cstdint>", "#include <optional>", "#include <stdexcept>", "#include <string>",
        "#include <utility>", "#include <vector>", "", '#include "easpec/host.hpp"', "",
        "// ---- the steps: plain C++ (the same as in the nanobind module's translation unit) ----",
        *_steps_text(host.unit), *_invariants_text(host),
        "namespace easpec {", f"namespace {ns} {{", "", *_plan_data(host), *body,
        f"}}  // namespace {ns}", "}  // namespace easpec", ""]), host
