#!/usr/bin/env bash
# fuzz_smoke.sh [SECONDS]: configures (scripts/fuzz_configure.sh) and builds the libFuzzer
# targets (build/fuzz, clang; libtorch only for the checkpoint target), seeds them
# (tests/fuzz/make_corpus.sh) and runs each for SECONDS (default 20) on its seeds. Exits
# non-zero on the first crash, leak, timeout or sanitizer report; the input is left as
# build/fuzz/fuzz/artifacts/<target>/crash-*.
# The mutation seed is fixed (DPLAN_FUZZ_SEED, default 1) so that CI runs the same inputs.
# See tests/fuzz/README.md.
set -euo pipefail

seconds="${1:-20}"
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$repo/build/fuzz"
jobs="${DPLAN_FUZZ_JOBS:-1}"

"$repo/scripts/fuzz_configure.sh"
nice -n 10 ninja -C "$build" -j "$jobs" dplan_fuzz

corpus="$build/fuzz/corpus"
"$repo/tests/fuzz/make_corpus.sh" "$build" "$corpus"

targets=(womd_json scenarionet_json nuplan_db nuplan_map nuplan_sql npz npy codec store store_sql config)
# The checkpoint reader's target is built when the fuzz build has libtorch's model module.
if [[ -x "$build/fuzz/checkpoint_fuzz" ]]; then targets+=(checkpoint); fi
for t in "${targets[@]}"; do
  artifacts="$build/fuzz/artifacts/$t"
  rm -rf "$artifacts"
  mkdir -p "$artifacts" "$build/fuzz/smoke/$t"
  echo "== $t (${seconds} s)"
  # New inputs go to a scratch dir first, so the seed corpus stays as make_corpus.sh wrote it.
  nice -n 10 "$build/fuzz/${t}_fuzz" "$build/fuzz/smoke/$t" "$corpus/$t" \
    -max_total_time="$seconds" -seed="${DPLAN_FUZZ_SEED:-1}" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 \
    -artifact_prefix="$artifacts/" 2>&1 | grep -E "^(stat::|#[0-9]+ +DONE|==[0-9]+==|SUMMARY|Test unit|artifact_prefix)" || true
  if ls "$artifacts"/* > /dev/null 2>&1; then
    echo "fuzz_smoke: $t found a failing input: $(ls "$artifacts")" >&2
    exit 1
  fi
done
echo "fuzz_smoke: all targets ran ${seconds} s without a failure"
