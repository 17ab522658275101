#!/usr/bin/env bash
# Rewrite constraints.txt from .venv: the exact version of every installed package that easpec's
# dependencies and all its extras resolve to (pip freeze, filtered to that closure; easpec itself,
# editable entries and anything else installed in .venv left out). scripts/test.sh and
# scripts/wheel-check.sh install with --constraint constraints.txt. To move to newer versions:
# upgrade them in .venv (pip install -U, without the constraints), run this, run bash .ci/run, and
# commit constraints.txt if it passed (docs/packaging.md).
#   bash scripts/freeze-constraints.sh            (PYTHON=path/to/python for another environment)
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
[ -x "$PYTHON" ] || { echo "freeze-constraints: $PYTHON not found: run bash scripts/test.sh first" >&2; exit 1; }
trap 'rm -f constraints.txt.tmp' EXIT
freeze=$("$PYTHON" -m pip freeze --exclude-editable --disable-pip-version-check)
"$PYTHON" - "$freeze" > constraints.txt.tmp <<'EOF'
import platform
import re
import sys
from importlib.metadata import PackageNotFoundError, distribution

try:
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name
except ImportError:  # pip's own copy
    from pip._vendor.packaging.requirements import Requirement
    from pip._vendor.packaging.utils import canonicalize_name

root = distribution("easpec")
extras = sorted(root.metadata.get_all("Provides-Extra") or [])
closure: dict[str, str] = {}  # canonical name -> who needs it first
missing: list[str] = []
todo = [("easpec", frozenset(extras), "")]
seen: set[tuple[str, frozenset[str]]] = set()
while todo:
    name, wanted, why = todo.pop()
    key = (canonicalize_name(name), wanted)
    if key in seen:
        continue
    seen.add(key)
    try:
        dist = distribution(name)
    except PackageNotFoundError:
        missing.append(f"{name} ({why})")
        continue
    closure.setdefault(canonicalize_name(name), why)
    for text in dist.requires or []:
        req = Requirement(text)
        matched = [e for e in (*wanted, "") if req.marker is None or req.marker.evaluate({"extra": e})]
        if not matched:
            continue
        # what it is needed for: an extra of easpec's, or easpec's own dependencies
        todo.append((req.name, frozenset(req.extras), why or (f"extra {matched[0]}" if matched[0] else "dependency")))

pins = []
for line in sys.argv[1].splitlines():
    m = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)", line.strip())
    if m and canonicalize_name(m[1]) in closure and canonicalize_name(m[1]) != "easpec":
        pins.append(line.strip())
unpinned = sorted(set(closure) - {canonicalize_name(p.split("==")[0]) for p in pins} - {"easpec"})

print("# What CI passed with: the exact versions of every package that easpec's dependencies and")
print(f"# extras ({', '.join(extras)}) resolve to,")
print("# as installed in .venv for a passing `bash .ci/run`.")
print("# scripts/test.sh and scripts/wheel-check.sh install with --constraint constraints.txt.")
print("# Refresh: upgrade in .venv, bash scripts/freeze-constraints.sh, bash .ci/run; commit if it")
print("# passed (docs/packaging.md). A constraint only limits versions: it installs nothing more.")
print(f"# Recorded with Python {platform.python_version()} on {platform.system()} {platform.machine()}.")
for m in sorted(missing):
    print(f"# not installed, so not pinned: {m}")
for name in unpinned:  # pip freeze leaves out pip, setuptools and wheel
    print(f"# not in pip freeze, so not pinned: {name}")
print("\n".join(sorted(pins, key=lambda p: canonicalize_name(p.split("==")[0]))))
EOF
mv constraints.txt.tmp constraints.txt
echo "freeze-constraints: wrote constraints.txt ($(grep -vc '^#' constraints.txt) packages)"
