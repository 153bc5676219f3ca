#!/usr/bin/env bash
# sanitize.sh [FUZZ_SECONDS]: the sanitizer job of CI (.ci/run runs it after scripts/test.sh).
# One clang build, build/fuzz, compiles the modules that need no libtorch (geometry, scenario,
# store, importers, .npz, sim, metrics, the baseline planners, PDM-Closed) and the network with
# its checkpoint reader (model, diffusion) with AddressSanitizer, UndefinedBehaviorSanitizer and
# libFuzzer's coverage; then
#   1. their unit tests run there (ctest), any sanitizer report failing the test;
#   2. every fuzz target runs FUZZ_SECONDS (default 10) on its seeds (scripts/fuzz_smoke.sh).
# Debian's libtorch itself is not instrumented (our calls into it are); the modules above the
# network (features, training, guidance, the learned planners, viz, world) are left out.
set -euo pipefail
cd "$(dirname "$0")/.."
export SUMO_HOME=/usr/share/sumo
seconds="${1:-10}"
jobs="$(nproc)"
start=$(date +%s)
scripts/fuzz_configure.sh
ninja -C build/fuzz -j "$jobs"
echo "sanitize: built in $(( $(date +%s) - start )) s"
# halt_on_error: the first report fails the test; the leak checker runs at exit.
export ASAN_OPTIONS="halt_on_error=1:detect_leaks=1:abort_on_error=0"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
ctest --test-dir build/fuzz --output-on-failure -j "$jobs"
echo "sanitize: unit tests passed under ASan + UBSan after $(( $(date +%s) - start )) s"
DPLAN_FUZZ_JOBS="$jobs" scripts/fuzz_smoke.sh "$seconds"
echo "sanitize: done in $(( $(date +%s) - start )) s"
