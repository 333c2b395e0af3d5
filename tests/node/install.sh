#!/usr/bin/env bash
# Make (once) the tests' Node.js packages: Foxglove's own client library and what the client uses
# (tests/node/package.json, pinned with its package-lock.json), installed into DIR/node_modules.
# Safe when several test binaries call it at once (flock); remade when the pins change.
# Prints DIR/node_modules on stdout. Needs node and npm (tests/run installs them where missing).
# usage: tests/node/install.sh DIR
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
dir="$1"
for tool in node npm; do
  command -v "$tool" >/dev/null 2>&1 || {
    echo "the live-view tests need Node.js and npm ($tool not found): run tests/run, which installs them (apt-get install nodejs npm)" >&2
    exit 1
  }
done
mkdir -p "$(dirname "$dir")"
exec 9>"$dir.lock"
flock 9
if ! { cmp -s "$here/package.json" "$dir/package.json" && cmp -s "$here/package-lock.json" "$dir/package-lock.json" && [ -d "$dir/node_modules" ]; } 2>/dev/null; then
  rm -rf "$dir"
  mkdir -p "$dir"
  echo "installing the tests' Node.js packages in $dir (once)" >&2
  cp "$here/package.json" "$here/package-lock.json" "$dir/"
  # Exactly the locked versions; no package's install scripts run.
  (cd "$dir" && npm ci --ignore-scripts --no-audit --no-fund --loglevel=error >&2) || {
    rm -rf "$dir"
    echo "npm ci failed in $dir (tests/node/package-lock.json)" >&2
    exit 1
  }
fi
echo "$dir/node_modules"
