#!/usr/bin/env bash
# fuzz_configure.sh: configures build/fuzz, the clang build with ASan, UBSan and libFuzzer
# coverage in every library that needs no libtorch, plus the network and its checkpoint reader
# (model, diffusion: our code instrumented, Debian's libtorch not), with their unit tests and the
# fuzz targets.
# Used by scripts/sanitize.sh and scripts/fuzz_smoke.sh; see tests/fuzz/README.md.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$repo/build/fuzz"
mkdir -p "$build"
CC=clang CXX=clang++ cmake -S "$repo" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DDPLAN_FUZZ=ON -DDPLAN_BUILD_TESTS=ON -DDPLAN_BUILD_APPS=OFF -DDPLAN_BUILD_BENCH=OFF \
  -DDPLAN_SKIP_MODULES="world;planners/diffusion;train;guidance;viz;features" \
  > "$build.configure.log" 2>&1 || { cat "$build.configure.log"; exit 1; }
