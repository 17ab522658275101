#!/usr/bin/env bash
# The package as a user gets it (CI runs this after the tests; docs/packaging.md):
#   1. build the sdist, and the wheel from the sdist (python -m build), into a temporary folder;
#   2. check that the sdist holds every tracked file (what its tests need) and the wheel the
#      package data (grammar, templates, schema, generated modules; no world: a spec's world
#      lives beside it, the paper's in spec/);
#   3. install the wheel in a fresh virtual environment (its dependencies from pip's cache,
#      --constraint constraints.txt: the versions CI passed with);
#   4. from a temporary folder outside the checkout, holding a copy of spec/ only, run every
#      command (spec-compile, spec-run, spec-doc, spec-agent; spec-test and spec-lsp once the
#      testing and lsp extras are installed) and examples/embedding/step_agent.py;
#   5. unpack the sdist and run some of its tests against the installed wheel.
# Any failing step stops it with "wheel-check: FAILED: <step>" and the step's output.
#   bash scripts/wheel-check.sh                 (KEEP=1 keeps the temporary folder)
# BUILD_PYTHON (default .venv/bin/python, which needs the test extra's `build`) builds;
# VENV_PYTHON (default: the interpreter .venv was made from) makes the fresh environment.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
export MUJOCO_GL=egl
unset PYTHONPATH PYTHONHOME VIRTUAL_ENV
BUILD_PYTHON=${BUILD_PYTHON:-$ROOT/.venv/bin/python}
[ -x "$BUILD_PYTHON" ] || { echo "wheel-check: FAILED: no $BUILD_PYTHON (run bash scripts/test.sh first)" >&2; exit 1; }
VENV_PYTHON=${VENV_PYTHON:-$("$BUILD_PYTHON" -c 'import sys; print(sys._base_executable)')}
CONSTRAINTS=$ROOT/constraints.txt
START=$SECONDS
WORK=$(mktemp -d "${TMPDIR:-/tmp}/easpec-wheel-check.XXXXXX")
if [ "${KEEP:-0}" = 1 ]; then
    trap 'echo "wheel-check: kept $WORK"' EXIT
else
    trap 'rm -rf "$WORK"' EXIT
fi
LOG=$WORK/step.log

# step NAME COMMAND...: run it with its output to $LOG; on failure show the output and stop
step() {
    local name=$1 t0=$SECONDS
    shift
    if ! "$@" >"$LOG" 2>&1; then
        echo "wheel-check: FAILED: $name" >&2
        echo "  command: $*" >&2
        echo "  in: $PWD" >&2
        echo "---- its output (last 60 lines) ----" >&2
        tail -n 60 "$LOG" >&2
        exit 1
    fi
    printf 'wheel-check: ok  %-62s %3ds\n' "$name" $((SECONDS - t0))
}

# expect NAME TEXT FILE: FILE (a step's output) contains TEXT, or stop
expect() {
    if ! grep -qF -- "$2" "$3"; then
        echo "wheel-check: FAILED: $1: expected \"$2\" in:" >&2
        tail -n 30 "$3" >&2
        exit 1
    fi
}

# ---- 1. build ----------------------------------------------------------------------------------
step "build the sdist, then the wheel from it" "$BUILD_PYTHON" -m build --outdir "$WORK/dist" "$ROOT"
shopt -s nullglob
wheels=("$WORK"/dist/easpec-*.whl)
sdists=("$WORK"/dist/easpec-*.tar.gz)
shopt -u nullglob
[ ${#wheels[@]} = 1 ] && [ ${#sdists[@]} = 1 ] || { echo "wheel-check: FAILED: expected one wheel and one sdist in $WORK/dist" >&2; ls -l "$WORK/dist" >&2; exit 1; }
WHEEL=${wheels[0]}
SDIST=${sdists[0]}
VERSION=$(basename "$WHEEL" | cut -d- -f2)
echo "wheel-check: built $(basename "$WHEEL") ($(du -k "$WHEEL" | cut -f1) KB) and $(basename "$SDIST") ($(du -k "$SDIST" | cut -f1) KB)"

# ---- 2. what the archives hold -----------------------------------------------------------------
if git -C "$ROOT" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
    git -C "$ROOT" ls-files -z >"$WORK/tracked"
else
    : >"$WORK/tracked"  # not a checkout (an unpacked sdist): the fixed list below only
fi
check_archives() {
    "$BUILD_PYTHON" - "$SDIST" "$WHEEL" "$WORK/tracked" "$ROOT" <<'EOF'
import os
import sys
import tarfile
import zipfile

sdist, wheel, tracked, root = sys.argv[1:5]
with tarfile.open(sdist) as t:
    names = {n.split("/", 1)[1] for n in t.getnames() if "/" in n}
# (a tracked file deleted or moved away in the work tree, not yet committed, is not asked for)
files = [p for p in open(tracked, encoding="utf-8").read().split("\0") if p and os.path.lexists(os.path.join(root, p))]
# what the tests read beyond the packages: present even when there is no git to list files
needed = ["pyproject.toml", "README.md", "LICENSE", "MANIFEST.in", "constraints.txt",
          "tests/conftest.py", "tests/casefile.py", "tests/cases/README.md", "tests/golden",
          "tests/specs", "tests/worlds", "spec/a1.spec", "spec/a2.spec", "grammar/espec.lark",
          "compiler/templates/agent.py.jinja", "compiler/schemas/diagnostics.schema.json",
          "spec/world.toml", "spec/irp6.xml", "generated/a_1.py",
          "examples/embedding/step_agent.py", "examples/ur5e/world.toml", "examples/panda/world.toml",
          "docs/language.md", "docs/embedding.md", "editors/vscode/syntaxes/easpec.tmLanguage.json",
          "bench/run.py", "scripts/test.sh", "scripts/wheel-check.sh"]
missing = [p for p in files if p not in names and p != ".gitignore"]
missing += [p for p in needed if p not in names and not any(n.startswith(p + "/") for n in names)]
stray = sorted(n for n in names if "node_modules" in n or "__pycache__" in n or n.endswith(".pyc"))
with zipfile.ZipFile(wheel) as z:
    wnames = set(z.namelist())
in_wheel = ["easpec/grammar/espec.lark", "easpec/compiler/templates/agent.py.jinja",
            "easpec/compiler/schemas/diagnostics.schema.json", "easpec/compiler/py.typed",
            "easpec/generated/a_1.py", "easpec/generated/a_2.py"]
wmissing = [p for p in in_wheel if p not in wnames]
# no world is built into the packages: a spec's world (TOML, MJCF) lives beside the spec
worlds = sorted(n for n in wnames if n.endswith((".toml", ".xml")))
for p in sorted(set(missing)):
    print(f"not in the sdist: {p}")
for p in stray:
    print(f"in the sdist but should not be: {p}")
for p in wmissing:
    print(f"not in the wheel: {p}")
for p in worlds:
    print(f"in the wheel but should not be (a world belongs beside its spec): {p}")
if missing or stray or wmissing or worlds:
    print("(MANIFEST.in says what the sdist holds; pyproject.toml's package-data what the wheel holds)")
    sys.exit(1)
print(f"sdist: {len(names)} entries, every one of the {len(files)} tracked files; wheel: {len(wnames)} files")
EOF
}
step "the sdist holds every tracked file, the wheel its package data" check_archives
cat "$LOG"

# ---- 3. a fresh environment with the wheel -----------------------------------------------------
VENV=$WORK/venv
step "a fresh virtual environment ($("$VENV_PYTHON" -c 'import platform; print("Python", platform.python_version())'))" \
    "$VENV_PYTHON" -m venv "$VENV"
PY=$VENV/bin/python
PIP=("$PY" -m pip install --disable-pip-version-check --constraint "$CONSTRAINTS")
step "install the wheel and its dependencies (--constraint constraints.txt)" "${PIP[@]}" "$WHEEL"
export PATH="$VENV/bin:$PATH"

# ---- 4. the commands, outside the checkout -----------------------------------------------------
RUN=$WORK/run
mkdir -p "$RUN"
cp -R "$ROOT/spec" "$RUN/spec"
cp "$ROOT/examples/embedding/step_agent.py" "$RUN/step_agent.py"
cd "$RUN"
step "easpec is imported from the fresh environment, not the checkout" "$PY" -c "
import sys, easpec.compiler as c, easpec.runtime as r
for m in (c, r):
    assert m.__file__.startswith(sys.prefix), f'{m.__name__} comes from {m.__file__}, not {sys.prefix}'
    assert not m.__file__.startswith('$ROOT/'), m.__file__"
step "spec-compile --version" spec-compile --version
expect "spec-compile --version" "spec-compile $VERSION" "$LOG"
step "spec-compile --check spec/" spec-compile --check spec/
expect "spec-compile --check spec/" "Success: no issues found in 2 spec files" "$LOG"
step "spec-compile --check --diagnostics-format json spec/ (and its schema)" "$PY" -c "
import json, subprocess
from easpec.compiler.diagnostics import DIAGNOSTICS_SCHEMA_VERSION, diagnostics_schema
out = subprocess.run(['spec-compile', '--check', '--diagnostics-format', 'json', 'spec/'],
                     capture_output=True, text=True, check=True).stdout
doc = json.loads(out)
assert doc['version'] == DIAGNOSTICS_SCHEMA_VERSION == diagnostics_schema()['properties']['version']['const'], doc
assert doc['diagnostics'] == [], doc"
step "spec-compile spec/ -o gen/" spec-compile spec/ -o gen/
for m in __init__ a_1 a_2; do
    [ -s "gen/$m.py" ] || { echo "wheel-check: FAILED: spec-compile spec/ -o gen/ wrote no gen/$m.py" >&2; exit 1; }
done
# --settle 0.2: the default settle window (2 s) would leave a 0.5 s run no sample (a usage error)
step "spec-run spec/ -b pb_eol_eih --duration 0.5 --settle 0.2 --out out/ --no-plot" \
    spec-run spec/ -b pb_eol_eih --duration 0.5 --settle 0.2 --out out/ --no-plot
for f in metrics.json trace.npz; do
    [ -s "out/$f" ] || { echo "wheel-check: FAILED: spec-run wrote no out/$f" >&2; cat "$LOG" >&2; exit 1; }
done
step "spec-run's metrics.json says the run completed" "$PY" -c "
import json; m = json.load(open('out/metrics.json')); assert m['status'] == 'completed', m['status']"
# a generated module has no world beside it (gen/): --world names the paper's, beside its spec
step "spec-run gen/a_1.py (what spec-compile wrote) -b position --world spec/world.toml --duration 0.2" \
    spec-run gen/a_1.py -b position --world spec/world.toml --duration 0.2 --settle 0.1 --out out-gen/ --no-plot
no_world() {  # spec-run without a world stops with one line and exit status 2 (no world is built in)
    local status=0
    spec-run gen/a_1.py -b position --duration 0.2 --settle 0.1 --out out-none/ --no-plot 2>"$WORK/no-world.err" || status=$?
    cat "$WORK/no-world.err"
    [ "$status" = 2 ] && [ "$(wc -l <"$WORK/no-world.err")" = 1 ] && [ ! -e out-none/metrics.json ]
}
step "spec-run gen/a_1.py without --world: one line, exit status 2" no_world
expect "spec-run gen/a_1.py without --world" "spec-run: error: no world for gen/a_1.py: no world.toml beside it; give one with --world FILE" "$LOG"
help_and_version() {
    local cmd
    for cmd in "$@"; do
        step "$cmd --help" "$cmd" --help
        expect "$cmd --help" "usage: $cmd" "$LOG"
        step "$cmd --version" "$cmd" --version
        expect "$cmd --version" "$cmd $VERSION" "$LOG"
    done
}
help_and_version spec-doc spec-agent
step "python step_agent.py (examples/embedding, a copy outside the checkout)" "$PY" step_agent.py
expect "step_agent.py" "3000 motor commands, waypoint 2, final distance to the last waypoint 0.000 mm" "$LOG"
# spec-test needs the testing extra (Hypothesis), spec-lsp the lsp extra (pygls)
step "install the wheel's testing and lsp extras" "${PIP[@]}" "$WHEEL[testing,lsp]"
help_and_version spec-test spec-lsp

# ---- 5. tests from the sdist, against the installed wheel --------------------------------------
mkdir -p "$WORK/sdist"
tar -xzf "$SDIST" -C "$WORK/sdist"
SRC=$(echo "$WORK"/sdist/easpec-*)
step "install pytest and jsonschema (--constraint constraints.txt)" "${PIP[@]}" pytest jsonschema
cd "$SRC"
step "pytest, in the unpacked sdist: tests/test_cases.py test_diagnostics_json.py test_docs.py test_embedding.py" \
    "$PY" -m pytest -q -p no:cacheprovider -W ignore::pytest.PytestConfigWarning \
    tests/test_cases.py tests/test_diagnostics_json.py tests/test_docs.py tests/test_embedding.py
tail -n 1 "$LOG"
cd "$ROOT"

echo "wheel-check: passed in $((SECONDS - START)) s ($(basename "$WHEEL"), run outside the checkout in $WORK)"
