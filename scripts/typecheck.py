"""Type-check the project with mypy (configuration: [tool.mypy] in pyproject.toml).

The top-level folders compiler/, runtime/, grammar/, generated/, harness/ and testing/ are installed as
easpec.compiler, easpec.runtime, ... (setuptools package-dir); mypy has no such mapping, so this
lays a tree of links build/typecheck/easpec/<name> -> <name> that mypy_path points at, and checks
the packages by their installed names. Usage: python scripts/typecheck.py [mypy options]
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("compiler", "runtime", "grammar", "generated", "harness", "docgen", "testing", "lsp", "native")


def link_tree() -> Path:
    tree = ROOT / "build" / "typecheck" / "easpec"
    tree.mkdir(parents=True, exist_ok=True)
    for name in PACKAGES:
        link = tree / name
        if link.is_symlink() and Path(os.readlink(link)) == ROOT / name:
            continue
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(ROOT / name, target_is_directory=True)
    return tree


def main(argv: list[str]) -> int:
    link_tree()
    return subprocess.call([sys.executable, "-m", "mypy", *argv], cwd=ROOT)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
