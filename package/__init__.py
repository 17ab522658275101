"""easpec: a specification language for robot control systems in the embodied-agent notation, its
compiler and its runtime (README.md). The subpackages are easpec.compiler, easpec.runtime,
easpec.harness, easpec.testing, easpec.docgen, easpec.lsp and easpec.native; importing this
package imports none of them (the version is read from the compiler's one source by its text)."""
from __future__ import annotations

import importlib.metadata as _metadata

try:
    __version__ = _metadata.version("easpec")
except _metadata.PackageNotFoundError:  # (not installed: a checkout on sys.path by hand)
    __version__ = "unknown"
