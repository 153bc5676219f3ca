#!/usr/bin/env bash
# sanitize.sh: builds the modules that need no libtorch with AddressSanitizer and
# UndefinedBehaviorSanitizer (build/asan-lite: geometry, scenario, store, importers, sim,
# metrics, the baseline planners and PDM-Closed) and runs their unit tests there. The libtorch
# modules are left out: Debian's libtorch is not built with ASan, so an instrumented build of
# them reports libtorch's own allocations. CI runs this after scripts/test.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
export SUMO_HOME=/usr/share/sumo
cmake -S . -B build/asan-lite -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDPLAN_SANITIZE=ON \
  -DDPLAN_BUILD_APPS=OFF -DDPLAN_BUILD_BENCH=OFF \
  -DDPLAN_SKIP_MODULES="world;features;model;diffusion;planners/diffusion;train;guidance;viz" \
  > build/asan-lite.configure.log 2>&1 || { cat build/asan-lite.configure.log; exit 1; }
cmake --build build/asan-lite -j "$(nproc)"
# halt_on_error: the first report fails the test; the leak checker runs at exit.
export ASAN_OPTIONS="halt_on_error=1:detect_leaks=1:abort_on_error=0"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
ctest --test-dir build/asan-lite --output-on-failure -j 2 "$@"
