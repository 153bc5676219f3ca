#!/usr/bin/env bash
# Reruns the guidance evidence of docs/guidance.md: closed-loop runs of the shipped model on a
# benchmark split, unguided and with each guidance combination, then the comparison tables.
#
#   tools/guidance_evidence.sh [OUT_DIR] [STORE]    # defaults: guidance-evidence/, a tiny world
#
# Environment: DPLAN (the binary, default build/release/bin/dplan), JOBS (default 2),
# CHECKPOINT (default: models/dplan-world-official.dpt, the official-parameterisation model that
# guidance needs: docs/guidance.md), SPLIT (default bench14), MODES ("non-reactive reactive"),
# REAL_STORE (a store of the real scenes: adds their non-reactive runs), BENCH_ITERATIONS,
# REFINE_SAMPLES (diffusion-refine samples, default 4).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-guidance-evidence}
STORE=${2:-$OUT/world.db}
DPLAN=${DPLAN:-build/release/bin/dplan}
JOBS=${JOBS:-2}
CHECKPOINT=${CHECKPOINT:-models/dplan-world-official.dpt}
SPLIT=${SPLIT:-bench14}
MODES=${MODES:-"non-reactive reactive"}
export SUMO_HOME=${SUMO_HOME:-/usr/share/sumo}
mkdir -p "$OUT"
if [ ! -f "$STORE" ]; then
  "$DPLAN" world build --preset tiny --splits "$SPLIT" --out "$STORE" -j "$JOBS" -q
fi
common=(--store "$STORE" --split "$SPLIT" -j "$JOBS" -q)
[ -n "${CHECKPOINT:-}" ] && common+=(--checkpoint "$CHECKPOINT")

run() {  # run NAME MODE ARGS...
  local name=$1 mode=$2
  shift 2
  local dir="$OUT/$name-$mode"
  if [ -f "$dir/summary.json" ]; then return; fi
  echo "guidance_evidence: $name ($mode)" >&2
  local t0=$SECONDS
  "$DPLAN" simulate "${common[@]}" --mode "$mode" --out "$dir" "$@"
  echo "guidance_evidence: $name ($mode) took $((SECONDS - t0)) s" >&2
}

for mode in $MODES; do
  run pdm-closed "$mode" --planner pdm-closed
  run unguided "$mode" --planner diffusion
  run collision "$mode" --planner diffusion --guide collision
  run comfort "$mode" --planner diffusion --guide comfort
  run refine "$mode" --planner diffusion-refine --samples "${REFINE_SAMPLES:-4}"
done
# The combinations, non-reactive.
nr=non-reactive
run collision-official $nr --planner diffusion --guide collision-official
run comfort-pose $nr --planner diffusion --guide comfort,motion=0
run collision+comfort $nr --planner diffusion --guide collision --guide comfort
run collision+comfort-pose $nr --planner diffusion --guide collision --guide comfort,motion=0
run collision+drivable $nr --planner diffusion --guide collision --guide drivable
run all-four $nr --planner diffusion --guide collision --guide drivable \
  --guide speed,v_low=10,v_high=14 --guide comfort
# Target speed with the lane speed limits masked from the model.
run no-limits non-reactive --planner diffusion --no-speed-limits
run no-limits+speed-mean non-reactive --planner diffusion --no-speed-limits \
  --guide speed,v_low=10,v_high=14,profile=0
run no-limits+speed non-reactive --planner diffusion --no-speed-limits \
  --guide speed,v_low=10,v_high=14
run no-limits+speed+comfort non-reactive --planner diffusion --no-speed-limits \
  --guide speed,v_low=10,v_high=14 --guide comfort
has_reactive() { [[ " $MODES " == *" reactive "* ]]; }
if has_reactive; then
  run no-limits reactive --planner diffusion --no-speed-limits
  run no-limits+speed+comfort reactive --planner diffusion --no-speed-limits \
    --guide speed,v_low=10,v_high=14 --guide comfort
fi

# The real scenes (REAL_STORE: a store of ../shared/data, see docs/simulation.md), non-reactive.
if [ -n "${REAL_STORE:-}" ]; then
  for spec in "unguided:" "collision:--guide collision" "collision+drivable:--guide collision --guide drivable"; do
    name=${spec%%:*}
    dir="$OUT/real-$name"
    if [ ! -f "$dir/summary.json" ]; then
      # shellcheck disable=SC2086
      "$DPLAN" simulate --store "$REAL_STORE" -j "$JOBS" -q --planner diffusion --out "$dir" \
        ${CHECKPOINT:+--checkpoint "$CHECKPOINT"} ${spec#*:}
    fi
  done
fi

table() {  # table MODE NAME...
  local mode=$1
  shift
  local dirs=() labels=()
  for name in "$@"; do
    dirs+=("$OUT/$name-$mode")
    labels+=("$name")
  done
  python3 tools/compare_runs.py "${dirs[@]}" --labels "$(IFS=,; echo "${labels[*]}")"
}
echo "### non-reactive"
echo
table $nr pdm-closed unguided collision collision-official comfort comfort-pose \
  collision+comfort collision+comfort-pose collision+drivable all-four refine
for mode in $MODES; do
  [ "$mode" = $nr ] && continue
  echo
  echo "### $mode"
  echo
  table "$mode" pdm-closed unguided collision comfort refine
done
if [ -n "${REAL_STORE:-}" ]; then
  echo
  echo "### real scenes (non-reactive)"
  echo
  python3 tools/compare_runs.py "$OUT/real-unguided" "$OUT/real-collision" \
    "$OUT/real-collision+drivable" --labels "unguided,collision,collision+drivable"
fi
echo
echo "### target speed, speed limits masked (non-reactive)"
echo
# The driven speed past the first 5 s (the ramp from the starting speed) too.
for after in "" 5; do
  python3 tools/compare_runs.py "$OUT/unguided-non-reactive" "$OUT/no-limits-non-reactive" \
    "$OUT/no-limits+speed-mean-non-reactive" "$OUT/no-limits+speed-non-reactive" \
    "$OUT/no-limits+speed+comfort-non-reactive" ${after:+--after "$after"} \
    --labels "unguided,limits masked,+ mean speed (profile=0),+ speed profile,+ speed profile + comfort"
  echo
  if has_reactive; then
    python3 tools/compare_runs.py "$OUT/no-limits-reactive" "$OUT/no-limits+speed+comfort-reactive" \
      ${after:+--after "$after"} --labels "reactive: limits masked,reactive: + speed profile + comfort"
    echo
  fi
done

# Overhead: bench plan latency (median CPU ms, one thread, one sample) per energy and all four.
echo
echo "### overhead (dplan bench plan, CPU time per plan)"
echo
echo "| guidance | median ms (CPU) | median ms (wall) | × unguided (CPU) |"
echo "|---|---|---|---|"
bench_args=(bench plan --json --iterations "${BENCH_ITERATIONS:-15}" --warmup 2 --scene typical)
[ -n "${CHECKPOINT:-}" ] && bench_args+=(--checkpoint "$CHECKPOINT" --config small)
base=""
for g in "" "collision" "collision,mode=x0" "speed" "speed,profile=0" "comfort" "drivable" \
  "collision drivable speed comfort"; do
  args=()
  for e in $g; do args+=(--guide "$e"); done
  out=$("$DPLAN" "${bench_args[@]}" "${args[@]}")
  cpu=$(python3 -c 'import json,sys; print("%.1f" % json.load(sys.stdin)["median_cpu_ms"])' <<<"$out")
  wall=$(python3 -c 'import json,sys; print("%.1f" % json.load(sys.stdin)["median_ms"])' <<<"$out")
  [ -z "$base" ] && base=$cpu
  ratio=$(python3 -c "print('%.2f' % ($cpu / $base))")
  echo "| ${g:-none} | $cpu | $wall | $ratio |"
done
