"""The invariants of an agent's steps in C++, for its C++ host (``cpp_host.py``) and the adapters of
``spec-run --target cpp`` (``cpp.py``'s ``unit_invariants``: the monitor counts their verdicts): each invariant of
an element definition as a plain C++ function over the step's structs, the snapshot at i (``x``,
``m``) and the step's results at i+1 (``y``, ``n``), written by the steps' expression writer
(``cpp.py``'s ``StepWriter``) from the model's IR (``model.InvariantDef``: ``assume`` reads ``x``,
``m``; ``holds`` also the outputs and next memory, Ref spaces ``output``, ``next_memory``).

As ``runtime/invariants.py`` evaluates them: the function gives none when the assumption does not
hold (its ``??`` fallbacks counted nowhere), else whether what must hold holds (its ``??``
fallbacks reported to the caller, which counts them apart from the run's). Values are plain
coordinates (the checker checked the frames of the invariant; the C++ compiler checks the steps').
An invariant with something that has no C++ twin is not written (Unsupported: why). Text only.
"""
from __future__ import annotations

from dataclasses import dataclass

from . import model
from .cpp import FrameTags, Records, StepWriter, Unsupported, site_text, string_literal
from .fuse import Step


@dataclass(frozen=True)
class InvariantCode:
    """One invariant in C++: the function (in the unit's namespace), its text, the inputs whose times
    it reads, and the outputs it reads (a step must write them for it to be checked)."""

    function: str
    lines: tuple[str, ...]
    times: tuple[str, ...]
    outputs: tuple[str, ...]
    inputs: tuple[tuple[str, str], ...] = ()  # (slot, C++ type) of the inputs it reads
    memory: tuple[tuple[str, str], ...] = ()  # (slot, C++ type or "model") of the memory at i it reads
    next_memory: tuple[str, ...] = ()  # the memory fields it reads at i+1


class _InvariantWriter(StepWriter):
    """An invariant's expression over ``x``, ``m`` (at i), ``y``, ``n`` (at i+1), in plain coordinates."""

    def __init__(self, el: model.ElementDef, operations: dict[str, model.Operation],
                 constants: dict[str, model.ConstantDef], sites: list[tuple[str, ...]],
                 records: Records | None = None) -> None:
        super().__init__(el, Step("", (), (), ()), operations, sites, records or Records(), constants, FrameTags())
        self.outputs = {b.slot: b for b in el.outputs}
        self.read_outputs: list[str] = []
        self.read_next: dict[str, bool] = {}  # memory slot -> whether it is a kinematic model

    def _typed(self, ir: model.IR, text: str, t) -> str:
        self.carried[ir] = None
        return text

    def _typed_read(self, ir: model.Ref, name: str, t) -> None:
        self.carried[ir] = None

    def _ref(self, ir: model.Ref) -> str:
        if ir.space == "output" and ir.slot in self.outputs:
            self.carried[ir] = None
            if ir.slot not in self.read_outputs:
                self.read_outputs.append(ir.slot)
            return f"y_{ir.slot}"
        if ir.space == "next_memory" and ir.slot in self.memory:
            self.carried[ir] = None
            self.read_next[ir.slot] = self.field_type(self.memory[ir.slot].type).startswith("std::shared_ptr<")
            return f"n_{ir.slot}"
        return super()._ref(ir)

    def _op(self, ir: model.Op) -> str:
        """``p.x``, ``v.y``, ``v.z`` (primitives.component: the entry, as a float) too."""
        if ir.function == "rt.component" and not ir.lifted and isinstance(ir.args[1], model.Lit) \
                and ir.args[1].python in ("0", "1", "2"):
            self.carried[ir] = None
            return f"static_cast<double>(({self.expr(ir.args[0])})[{ir.args[1].python}])"
        return super()._op(ir)

    def reads(self) -> list[str]:
        lines = super().reads()
        for slot in self.read_outputs:
            b = self.outputs[slot]
            lines.append(f"  const auto& y_{slot} = y.{slot};  // {site_text(b.span)}  {b.symbol.text()}, at i+1")
        for slot, is_model in self.read_next.items():
            f = self.memory[slot]
            read = f"auto& n_{slot} = *n.{slot};" if is_model else f"const auto& n_{slot} = n.{slot};"
            lines.append(f"  {read}  // {site_text(f.span)}  {f.name}, at i+1")
        return lines


def _part(w: _InvariantWriter, ir: model.IR) -> tuple[list[str], str]:
    value = w.expr(ir)
    return w.reads(), value


class KnownRecords(Records):
    """The record structs of a translation unit, as they are: an invariant over a record type the
    unit has no struct of is Unsupported (the unit's structs are written already)."""

    def __init__(self, records: Records) -> None:
        super().__init__()
        self.structs = dict(records.structs)

    def struct(self, t) -> str:
        from . import spec_types as ty

        name = self.structs.get(ty.RecordT(t.fields))
        if name is None:
            raise Unsupported(f"a record type its unit has no struct of ({t})")
        return name


def invariant_code(spec: model.CheckedSpec, el: model.ElementDef, inv: model.InvariantDef,
                   sites: list[tuple[str, ...]], records: Records | None = None) -> InvariantCode:
    """``inv`` of ``el`` as a C++ function (Unsupported: why not; ``sites`` then as it was); its
    record values typed as ``records`` names their structs (KnownRecords: a unit's), when given."""
    operations = {op.slot: op for op in spec.operations}
    constants = {k.slot: k for k in spec.constants}
    mark = len(sites)
    try:
        parts: list[tuple[list[str], str] | None] = []
        times: set[str] = set()
        outputs: list[str] = []
        inputs: dict[str, str] = {}
        memory: dict[str, str] = {}
        following: dict[str, bool] = {}
        for ir in (inv.assume, inv.holds):
            if ir is None:
                parts.append(None)
                continue
            w = _InvariantWriter(el, operations, constants, sites, records)
            parts.append(_part(w, ir))
            times |= set(w.times)
            outputs += [s for s in w.read_outputs if s not in outputs]
            inputs.update(w.read_inputs)
            memory.update(w.read_memory)
            following.update(w.read_next)
    except Unsupported:
        del sites[mark:]
        raise
    function = f"{el.definition}__invariant_{inv.name}"
    holds = parts[1]
    assert holds is not None
    return InvariantCode(function, tuple(_function_lines(el, inv, function, parts[0], holds)),
                         tuple(sorted(times)), tuple(outputs), tuple(inputs.items()), tuple(memory.items()),
                         tuple(following))


def _function_lines(el: model.ElementDef, inv: model.InvariantDef, function: str,
                    assume: tuple[list[str], str] | None, holds: tuple[list[str], str]) -> list[str]:
    d = el.definition
    lines = [f"/// {el.symbol.text()}'s invariant {inv.name} ({site_text(inv.span)}): none when its assumption",
             "/// does not hold of x, m (its ?? counted nowhere), else whether it holds of the step (its ?? in counted)",
             f"inline std::optional<bool> {function}(const {d}::Inputs& x, const {d}::Memory& m, const {d}::Outputs& y,",
             f"    const {d}::Memory& n, const {d}::Times& t, gen::Fallbacks& counted) {{",
             "  (void)x, (void)m, (void)y, (void)n, (void)t, (void)counted;"]
    if assume is not None and inv.assume is not None:
        lines += ["  {", "    gen::Fallbacks fell_back;  // the assumption's: counted nowhere", "    (void)fell_back;",
                  *("  " + r for r in assume[0]),
                  f"    if (!({assume[1]})) return std::nullopt;  // {site_text(inv.assume.span)}  assume", "  }"]
    lines += ["  gen::Fallbacks& fell_back = counted;", "  (void)fell_back;", *holds[0],
              f"  return static_cast<bool>({holds[1]});  // {site_text(inv.holds.span)}  holds", "}", ""]
    return lines


def sites_text(sites: list[tuple[str, ...]]) -> str:
    """The ?? sites of the invariants, by spec line (what ``counted`` indexes)."""
    return ", ".join("{" + ", ".join(map(string_literal, group)) + "}" for group in sites)
