#!/usr/bin/env bash
# tidy.sh: clang-tidy with the project's .clang-tidy over every source file of the library
# (src/), JOBS files at a time (default: the number of cores). Prints each finding, a summary by
# check, and exits 1 when there is any. About 30 min on 2 cores: the libtorch files take about a
# minute each. Usage: scripts/tidy.sh [FILE...]   (default: every src/**/*.cpp)
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$repo/build/tidy"
cd "$repo"
if [ ! -f "$build/compile_commands.json" ] || [ ! -f "$build/generated/dplan/scenario.pb.h" ]; then
  # GCC's precompiled headers are unreadable to clang: a database without them.
  cmake -S . -B "$build" -G Ninja -DCMAKE_DISABLE_PRECOMPILE_HEADERS=ON \
    -DCMAKE_EXPORT_COMPILE_COMMANDS=ON > "$build.configure.log" 2>&1 ||
    { cat "$build.configure.log"; exit 1; }
  ninja -C "$build" generated/dplan/scenario.pb.h > /dev/null
fi
if [ $# -gt 0 ]; then files=("$@"); else mapfile -t files < <(find src -name '*.cpp' | sort); fi
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
printf '%s\n' "${files[@]}" |
  xargs -P "${JOBS:-$(nproc)}" -I{} sh -c \
    'clang-tidy -p "$1" --quiet "$2" 2>/dev/null | grep -E "(warning|error):" > "$3/$(echo "$2" | tr / _).txt" || true' \
    _ "$build" {} "$out"
findings="$(cat "$out"/*.txt | sort -u)"
if [ -z "$findings" ]; then
  echo "clang-tidy: ${#files[@]} files, no findings"
  exit 0
fi
echo "$findings"
echo
echo "clang-tidy: $(echo "$findings" | wc -l) findings in ${#files[@]} files, by check:"
echo "$findings" | grep -oE '\[[a-z0-9.,-]+\]$' | sort | uniq -c | sort -rn
exit 1
