#!/usr/bin/env bash
# The peer tools that tests/export.rs checks exports with: Mitsuba 3,
# usd-core and pygltflib in a Python venv, the Khronos glTF validator from
# npm in a local folder. Prints the environment variables that point the
# tests at them; .ci/run evaluates that output.
#
#   eval "$(bash .ci/peer_tools.sh DIR)"
set -euo pipefail
dir="${1:-target/peer-tools}"
mkdir -p "$dir"
dir="$(cd "$dir" && pwd)"
if ! command -v python3 >/dev/null || ! python3 -m venv --help >/dev/null 2>&1 \
    || ! command -v npm >/dev/null; then
    if command -v apt-get >/dev/null; then
        apt-get update -qq >&2
        apt-get install -y -qq python3 python3-venv npm >&2
    fi
fi
if [ ! -x "$dir/venv/bin/python" ]; then
    python3 -m venv "$dir/venv" >&2
fi
"$dir/venv/bin/pip" install -q --disable-pip-version-check \
    mitsuba numpy usd-core pygltflib >&2
if [ ! -d "$dir/node/node_modules/gltf-validator" ]; then
    mkdir -p "$dir/node"
    npm install --silent --prefix "$dir/node" gltf-validator >&2
fi
echo "export SYLVA_PYTHON='$dir/venv/bin/python'"
echo "export SYLVA_NODE_MODULES='$dir/node/node_modules'"
