#!/usr/bin/env bash
# The tests, from a fresh clone: install with the test, video, rerun and processes extras and run the suite (about 8 minutes
# on 2 cores). Long runs are opt-in:  bash scripts/test.sh -m slow   (FUZZ_EXAMPLES=20000 for a long fuzz)
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=egl
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e '.[test,video,rerun,processes]' --constraint constraints.txt
.venv/bin/python -m pytest -q "$@"
