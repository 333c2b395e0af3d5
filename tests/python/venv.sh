#!/usr/bin/env bash
# Make (once) the tests' Python environment: a venv at DIR with tests/python/requirements.txt.
# Safe when several test binaries call it at once (flock); remade when the requirements change.
# Prints the venv's python on stdout.
# usage: tests/python/venv.sh DIR
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
req="$here/requirements.txt"
dir="$1"
mkdir -p "$(dirname "$dir")"
exec 9>"$dir.lock"
flock 9
if ! cmp -s "$req" "$dir/requirements.txt" 2>/dev/null; then
  rm -rf "$dir"
  echo "making the tests' Python environment in $dir (once)" >&2
  python3 -m venv "$dir" >&2
  "$dir/bin/python" -m pip install -q --disable-pip-version-check -r "$req" >&2
  cp "$req" "$dir/requirements.txt"
fi
echo "$dir/bin/python"
