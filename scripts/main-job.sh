#!/usr/bin/env bash
# The main job, from a fresh clone: install, compile the paper's spec (spec/ -> generated/), and run
# the eye-in-hand visual servo (PB-EOL-EIH) for 20 s of simulated time. Outputs in out/pb_eol_eih/.
# Any spec-run option can be appended, e.g.:  bash scripts/main-job.sh --behaviour pb_eol_sac
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=egl
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e .
.venv/bin/spec-compile spec/ -o generated/
behaviour=pb_eol_eih
for ((i = 1; i <= $#; i++)); do
  if [ "${!i}" = "--behaviour" ] || [ "${!i}" = "-b" ]; then j=$((i + 1)); behaviour=${!j}; fi
done
.venv/bin/spec-run spec/ --behaviour "$behaviour" --duration 20 --out "out/$behaviour" "$@"
