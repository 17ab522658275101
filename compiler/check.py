"""The checker: runs the passes in order over one parsed spec."""
from __future__ import annotations

from . import model, syntax
from .check_bindings import check_bindings
from .check_confusables import check_confusables
from .check_declarations import DeclarationChecker
from .check_functions import FunctionChecker
from .diagnostics import DiagnosticSink


def check_spec(spec: syntax.Spec, sink: DiagnosticSink) -> model.CheckedSpec:
    declarations = DeclarationChecker(spec, sink)
    decls = declarations.run()
    checked = FunctionChecker(decls, sink, spec.file, declarations.types).run()
    check_bindings(checked, sink)
    check_confusables(checked, sink)
    return checked
