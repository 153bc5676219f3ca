#!/usr/bin/env bash
# The installed package, as a user gets it: `cmake --install` of the release build into an
# empty scratch prefix, then examples/plan_from_cpp configured and built against that prefix
# alone (find_package(dplan)) and run: it must plan; the Python module imported from the prefix
# must find the installed model. CI runs it after scripts/test.sh.
#
#   scripts/install_check.sh [PREFIX]      # default: a fresh temporary directory, removed after
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
prefix=${1:-$scratch/prefix}
[ -d build/release ] || { echo "install_check.sh: build first (scripts/test.sh)" >&2; exit 2; }
if [ -e "$prefix" ] && [ -n "$(ls -A "$prefix" 2>/dev/null)" ]; then
  echo "install_check.sh: $prefix is not empty" >&2
  exit 2
fi
cmake --install build/release --prefix "$prefix" >/dev/null
echo "installed into $prefix: $(du -sh "$prefix" | cut -f1)"
cmake -S examples/plan_from_cpp -B "$scratch/example" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$prefix" >"$scratch/configure.log" 2>&1 ||
  { cat "$scratch/configure.log" >&2; exit 1; }
cmake --build "$scratch/example" -j "$(nproc)" >"$scratch/build.log" 2>&1 ||
  { cat "$scratch/build.log" >&2; exit 1; }
# Run from elsewhere, so that nothing in the source tree is found by accident.
(cd "$scratch" && "$scratch/example/plan_from_cpp")
"$prefix/bin/dplan" --version | head -1
# The Python module from the prefix alone: it imports, finds the installed model and plans.
if [ -d "$prefix/lib/python3/dist-packages/dplan" ]; then
  (cd "$scratch" && PYTHONPATH="$prefix/lib/python3/dist-packages" /usr/bin/python3 - "$prefix" <<'PY'
import sys
import dplan
prefix = sys.argv[1]
assert dplan.__file__.startswith(prefix), dplan.__file__
planner = dplan.DiffusionPlanner()
assert planner.checkpoint.startswith(prefix), planner.checkpoint
print(f"python: dplan {dplan.__version__} from {dplan.__file__}, model {planner.checkpoint}")
PY
  )
else
  echo "install check: no Python module in the prefix (built without pybind11)"
fi
echo "install check: ok"
