#!/usr/bin/env bash
# Build the documentation site into docs/_build/html (tutorials executed; any warning is an error), then check
# its internal links. Installs sipfbm with the extras the tutorials use into ./.venv (created if missing).
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install --quiet -e ".[docs,viz,rl,optimal,distributed,symbolic]"
export MPLBACKEND=Agg
rm -rf docs/_api
.venv/bin/python -m sphinx -W --keep-going -b html -d docs/_build/doctrees docs docs/_build/html "$@"
# External links cannot be reached from here (skipped by conf.py's linkcheck_ignore); local ones are checked.
.venv/bin/python -m sphinx -W --keep-going -b linkcheck -d docs/_build/doctrees docs docs/_build/linkcheck -q
# Offline: no page loads a script from another site (MathJax is served with the site).
if grep -rlE '<script[^>]+src="(https?:)?//' docs/_build/html --include=*.html >/dev/null; then
  echo "docs: a page loads a script from another site:" >&2
  grep -rlE '<script[^>]+src="(https?:)?//' docs/_build/html --include=*.html | head -5 >&2
  exit 1
fi
test -f docs/_build/html/_static/mathjax/tex-chtml.js
echo "docs: docs/_build/html/index.html"
