"""The optional parts of easpec (the extras of its package: video, rerun, processes): what a
missing one says, and how to install it where the user is — in a checkout, the editable install of
that checkout; elsewhere, the package from the index."""
from __future__ import annotations

from pathlib import Path


class MissingExtra(RuntimeError):
    """An optional dependency that is not installed; the message says how to install it. The
    commands exit 1 for it (the command line was right; the installation lacks a part)."""


def install_hint(extra: str, root: Path | None = None) -> str:
    """The command that installs ``extra``: ``pip install -e 'CHECKOUT[extra]'`` when this easpec
    runs from a checkout (its pyproject.toml beside the source; ``root``: that folder, by default
    the one above this package's), else ``pip install 'easpec[extra]'``."""
    root = Path(__file__).resolve().parent.parent if root is None else root
    project = root / "pyproject.toml"
    try:
        in_checkout = project.is_file() and 'name = "easpec"' in project.read_text(encoding="utf-8")
    except OSError:
        in_checkout = False
    return f"pip install -e '{root}[{extra}]'" if in_checkout else f"pip install 'easpec[{extra}]'"
