#!/bin/sh
# Rebuild three.bundle.min.js, the vendored three.js that reconfig/view/viewer.py inlines into its
# HTML pages, from the npm registry. Needs node and npm; the viewer itself needs neither.
set -eu
THREE_VERSION=0.187.0
ESBUILD_VERSION=0.28.2
here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
npm init -y >/dev/null
npm install --no-audit --no-fund --silent "three@$THREE_VERSION" "esbuild@$ESBUILD_VERSION"
cp "$here/three-entry.mjs" entry.mjs
{
  echo "/* three.js $THREE_VERSION (MIT, see THREE_LICENSE), bundled by build-three.sh */"
  ./node_modules/.bin/esbuild entry.mjs --bundle --minify --format=iife --global-name=THREE --log-level=warning
} > "$here/three.bundle.min.js"
cp node_modules/three/LICENSE "$here/THREE_LICENSE"
echo "wrote $here/three.bundle.min.js ($(wc -c < "$here/three.bundle.min.js") bytes)"
