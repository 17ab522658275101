"""Finding a module's files as ``import`` would, without running any of them: the spec of each
package on the way to a dotted module and of the module itself, asked of the import system's
finders (a package's spec names where its submodules are; nothing is executed). The binding
check reads an operation library's source this way, and spec-run checks a dotted name is a
generated module before it imports it."""
from __future__ import annotations

import importlib.machinery
import sys
from importlib.machinery import ModuleSpec


def module_specs(name: str) -> list[ModuleSpec] | None:
    """The specs of ``a``, ``a.b``, ... ``name``, in order (None: one of them is not found, or a
    package on the way has no submodules). A module imported already gives its own spec."""
    parts = name.split(".")
    found: list[ModuleSpec] = []
    path = None
    for i in range(len(parts)):
        if i and path is None:
            return None
        spec = _find(".".join(parts[:i + 1]), path)
        if spec is None:
            return None
        found.append(spec)
        path = spec.submodule_search_locations
    return found


def _find(name: str, path) -> ModuleSpec | None:
    loaded = sys.modules.get(name)
    if loaded is not None and getattr(loaded, "__spec__", None) is not None:
        return loaded.__spec__
    for finder in sys.meta_path:
        find = getattr(finder, "find_spec", None)
        if find is not None:
            try:
                spec = find(name, path)
            except (ImportError, ValueError):
                spec = None
            if spec is not None:
                return spec
    return importlib.machinery.PathFinder.find_spec(name, path)
