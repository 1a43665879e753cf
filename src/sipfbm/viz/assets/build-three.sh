#!/usr/bin/env bash
# Rebuild three.min.js, the part of three.js the viewer uses, as one classic script (global THREE).
# Needs node and npm (the registry); not run by the install or the tests (three.min.js is committed).
#   bash src/sipfbm/viz/assets/build-three.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT
cd "$work"
npm init -y >/dev/null
npm install --silent --no-audit --no-fund three@0.187.0 esbuild@0.28.2
cp "$here/three-entry.js" entry.js
npx esbuild entry.js --bundle --minify --format=iife --global-name=THREE --legal-comments=none \
  --outfile="$here/three.min.js"
cp node_modules/three/LICENSE "$here/THREE-LICENSE"
echo "wrote $here/three.min.js ($(wc -c < "$here/three.min.js") bytes) from three@0.187.0"
