"""Names that look alike: two names of one spec that differ in their letters but read the same
(a Greek omicron beside a Latin o) are two names to the checker and one to a reader, in the spec
and in its documents. As rustc's ``confusable_idents`` lint, the second is warned about, naming the
first. The notation's names mix Latin and Greek letters only (the grammar's SYMBOL), so the
skeleton maps the Greek letters that Unicode's confusables (UTS #39) give a Latin look-alike."""
from __future__ import annotations

import unicodedata
from typing import Iterator

from . import model
from .diagnostics import DiagnosticSink
from .source import Span

#: Greek letters and their Latin look-alikes (from UTS #39 confusables.txt, the Greek block)
_LOOK_ALIKE = str.maketrans({
    "Α": "A", "Β": "B", "Ε": "E", "Ζ": "Z", "Η": "H", "Ι": "I", "Κ": "K", "Μ": "M", "Ν": "N", "Ο": "O",
    "Ρ": "P", "Τ": "T", "Υ": "Y", "Χ": "X", "Ϲ": "C", "Ϳ": "J",
    "α": "a", "γ": "y", "ι": "i", "κ": "k", "ν": "v", "ο": "o", "ρ": "p", "σ": "o", "υ": "u", "χ": "x",
    "ϲ": "c", "ϳ": "j", "ϱ": "p", "ϰ": "k",
})


def skeleton(text: str) -> str:
    """What a name looks like: compatibility forms folded (NFKC), Greek look-alikes as Latin."""
    return unicodedata.normalize("NFKC", text).translate(_LOOK_ALIKE)


def _names(spec: model.CheckedSpec) -> Iterator[tuple[str, str, Span]]:
    """(what it is, name as written, where) of every name the spec declares."""
    for op in spec.operations:
        yield "operation", op.name, op.span
    for k in spec.constants:
        yield "constant", k.symbol.text(), k.span
    for agent in spec.agents:
        for el in agent.elements:
            yield "element", el.symbol.text(), el.span
            for b in el.inputs + el.outputs:
                yield "buffer", b.symbol.text(), b.span
            for f in el.memory:
                yield f"memory field of {el.symbol.text()}", f.name, f.span
            for fn in el.functions:
                for st in fn.statements:
                    if st.kind == "local":
                        yield f"value of {fn.symbol.text()}", st.symbol, st.span


def check_confusables(spec: model.CheckedSpec, sink: DiagnosticSink) -> None:
    seen: dict[str, tuple[str, str, Span]] = {}
    for what, name, span in _names(spec):
        key = skeleton(name)
        first = seen.setdefault(key, (what, name, span))
        if first[1] != name:
            here, there = next((a, b) for a, b in zip(unicodedata.normalize("NFKC", name),
                                                      unicodedata.normalize("NFKC", first[1])) if a != b)
            sink.report("confusable", span, f"{what} {name} looks like {first[0]} {first[1]} (declared at "
                        f"{first[2].location()}): it has {unicodedata.name(here, repr(here))} where that has "
                        f"{unicodedata.name(there, repr(there))}",
                        "rename one of them: two names that read the same are one name to a reader")
