#!/usr/bin/env bash
# Install sipfbm into ./.venv (created if missing) and run the main job: `sipfbm simulate`
# (the paper's simulation, Sec. 4.3.1: trajectory.csv, summary.json and figures in ./sipfbm-out/).
# Extra arguments are passed on, e.g. `paper-experiment --json`.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install --quiet -e .
# The last step of the install: compile the numba kernels into their disk cache (`sipfbm compile`, both
# cores; about a minute on a fresh 2-core machine), so that no run pays for it. Done again only when
# the package's sources change (then it mostly loads the cache).
key=$(cat pyproject.toml src/sipfbm/*.py | sha256sum | cut -c1-64)
if [ "$(cat .venv/.sipfbm-compiled 2>/dev/null)" != "$key" ]; then
  .venv/bin/sipfbm compile >&2
  echo "$key" > .venv/.sipfbm-compiled
fi
exec .venv/bin/sipfbm simulate "$@"
