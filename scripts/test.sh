#!/usr/bin/env bash
# Builds (incrementally) and runs every test: unit, integration, golden and slow.
# This is the README's test command and what CI runs.
set -euo pipefail
cd "$(dirname "$0")/.."
export SUMO_HOME=/usr/share/sumo
cmake --preset release >/dev/null
cmake --build --preset release -j "$(nproc)"
ctest --preset release "$@"
