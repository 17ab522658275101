"""Operation bindings, checked at compile time: an operation bound to an allowed library
(runtime/libraries.py) names a module that exists, a function that module defines, and a function
that takes the operation's parameters — located at the operation's declaration, as mypy and rustc
report a call of what does not exist, instead of an ImportError or a TypeError at the first step.

The module is found through the import system's finders and read as source (``ast``), never
imported: the compiler imports no simulator, vision or kinematics library, and checking a spec runs
none of its code. What cannot be seen in the source (a name bound by ``import *``, by an
assignment, or in a compiled module) is taken on trust, and checked when the module is bound."""
from __future__ import annotations

import ast
from pathlib import Path

from easpec.runtime.libraries import allowed

from . import model
from .diagnostics import DiagnosticSink
from .modules import module_specs


def check_bindings(spec: model.CheckedSpec, sink: DiagnosticSink) -> None:
    sources: dict[str, _Module | None] = {}
    for op in spec.operations:
        if not allowed(op.module) or not op.function.isidentifier() \
                or not all(p.isidentifier() for p in op.module.split(".")):
            continue  # (refused when bound, with the way to allow it; or reported already: [library])
        if op.module not in sources:
            sources[op.module] = _Module.find(op.module)
        found = sources[op.module]
        if found is None:
            sink.report("binding", op.span, f"operation {op.name} is bound to {op.module}.{op.function}, but no "
                        f"module {op.module} can be found", "check the library's module path and that it is installed")
            continue
        _check(op, found, sink)


def _check(op: model.Operation, module: "_Module", sink: DiagnosticSink) -> None:
    if op.function not in module.names:
        if not module.open:
            sink.report("binding", op.span, f"operation {op.name} is bound to {op.module}.{op.function}, which "
                        f"{module.path.name} does not define", _near(op.function, module.names))
        return
    fn = module.functions.get(op.function)
    if fn is None:
        return
    args = fn.args
    positional = args.posonlyargs + args.args
    required = len(positional) - len(args.defaults)
    n = len(op.params)
    if n < required or (n > len(positional) and args.vararg is None):
        names = ", ".join(a.arg for a in positional) + (f", *{args.vararg.arg}" if args.vararg else "")
        count = str(len(positional)) if required == len(positional) else f"{required} to {len(positional)}"
        sink.report("binding", op.span, f"operation {op.name} takes {n} parameter{'s' * (n != 1)}, but "
                    f"{op.module}.{op.function}({names}) takes {count}",
                    f"declare the operation with the function's parameters ({module.path.name}:{fn.lineno})")
    elif any(d is None for d in args.kw_defaults):
        sink.report("binding", op.span, f"{op.module}.{op.function} has keyword-only parameters without a default "
                    f"({', '.join(a.arg for a, d in zip(args.kwonlyargs, args.kw_defaults) if d is None)}): "
                    f"an operation's call gives positional arguments only", "give them defaults")


def _near(name: str, names: set[str]) -> str:
    import difflib

    close = difflib.get_close_matches(name, sorted(n for n in names if not n.startswith("_")), n=1)
    return f"did you mean {close[0]}?" if close else "bind the operation to a function the module defines"


class _Module:
    """A module's source as the binding check reads it: its top-level functions, every name it
    binds, and whether ``import *`` makes that list open."""

    def __init__(self, path: Path, tree: ast.Module) -> None:
        self.path = path
        self.functions: dict[str, ast.FunctionDef | ast.AsyncFunctionDef] = {}
        self.names: set[str] = set()
        self.open = False
        for node in tree.body:
            self._bind(node)

    def _bind(self, node: ast.stmt) -> None:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            self.functions[node.name] = node
            self.names.add(node.name)
        elif isinstance(node, ast.ClassDef):
            self.names.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            for alias in node.names:
                if alias.name == "*":
                    self.open = True
                self.names.add((alias.asname or alias.name).split(".")[0])
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            self.names.update(n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name))
        elif isinstance(node, (ast.If, ast.Try)):  # conditional definitions: every branch's
            self.open = True  # (what runs is not known here)
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.stmt):
                    self._bind(child)

    @classmethod
    def find(cls, name: str) -> "_Module | None":
        """The module's source, found as the import system would find it, without running it."""
        path = _source_path(name)
        if path is None:
            return None
        try:
            tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        except (OSError, UnicodeDecodeError, SyntaxError, ValueError):
            return None
        return cls(path, tree)


def _source_path(name: str) -> Path | None:
    specs = module_specs(name)
    spec = specs[-1] if specs else None
    if spec is None or not spec.has_location or spec.origin is None or not spec.origin.endswith(".py"):
        return None
    return Path(spec.origin)
