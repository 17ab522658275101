"""The modules a spec's operations may be bound to: the runtime's own and those named (comma
separated) in the environment variable EASPEC_LIBRARIES, e.g. EASPEC_LIBRARIES=mylab.ops
(spec-run --allow-library). A spec naming any other module (os, subprocess, ...) cannot make the
runtime import it. Imports nothing: the compiler checks bindings against the same list."""
from __future__ import annotations

import os

DEFAULT_LIBRARY_ROOTS = ("easpec.runtime.ops",)


def library_roots() -> tuple[str, ...]:
    extra = tuple(r.strip() for r in os.environ.get("EASPEC_LIBRARIES", "").split(",") if r.strip())
    return DEFAULT_LIBRARY_ROOTS + extra


def allowed(module: str) -> bool:
    """Whether ``module`` is one of the allowed libraries or inside one."""
    return any(module == r or module.startswith(r + ".") for r in library_roots())
