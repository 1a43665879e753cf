#!/usr/bin/env bash
# Install sipfbm with its test dependencies into ./.venv (created if missing) and run the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install --quiet -e ".[test]"
# The 25 slowest tests are listed at the end, so that the suite's time can be watched run by run.
exec .venv/bin/python -m pytest --durations=25 "$@"
