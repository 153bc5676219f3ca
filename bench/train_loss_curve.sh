#!/usr/bin/env bash
# The training numerics, end to end: 200 optimiser steps of the `tiny` recipe on the tiny
# SUMO world with the fixed seed, compared window by window with a recorded curve.
#
#   bench/train_loss_curve.sh [--dplan BIN] [--work DIR] [--no-dropout] [--record FILE]
#                             [--reference FILE]
#
# Builds the tiny world's train split once under --work (default /tmp/dplan-loss-curve),
# trains, and compares the mean loss of each 50-step window with --reference (default
# bench/reference/train_loss_tiny.json, or train_loss_tiny_nodropout.json with --no-dropout;
# both recorded with the build before the fused training kernels, commit f6be0b8). Exit 1
# when a window differs by more than 2 %. --record FILE writes this build's curve instead.
# About a minute on one core.
#
# With dropout the comparison holds only for the same random masks: the fused dropout draws
# its masks from a counter-based hash, not from ATen's per-element Mersenne Twister, and a
# different mask stream alone moves these 50-step windows by up to 9 % (DPLAN_DROPOUT_SALT=k
# draws another stream: docs/training.md). --no-dropout compares everything else exactly.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
dplan="$root/build/release/bin/dplan"
work=/tmp/dplan-loss-curve
record=""
reference=""
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --dplan) dplan=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    --record) record=$2; shift 2 ;;
    --reference) reference=$2; shift 2 ;;
    --no-dropout) extra=(--no-dropout); shift ;;
    *) echo "train_loss_curve.sh: unknown argument $1" >&2; exit 64 ;;
  esac
done
if [ -z "$reference" ]; then
  reference="$here/reference/train_loss_tiny${extra:+_nodropout}.json"
fi
[ -x "$dplan" ] || { echo "train_loss_curve.sh: no dplan binary at $dplan (build first)" >&2; exit 2; }
mkdir -p "$work"
if [ ! -f "$work/tiny.db" ]; then
  echo "building the tiny world's train split in $work ..." >&2
  "$dplan" world build --preset tiny --splits train --out "$work/tiny.db.partial" -j 1 -q
  mv "$work/tiny.db.partial" "$work/tiny.db"
fi
run="$work/run-$$"
rm -rf "$run"
"$dplan" train --data "$work/tiny.db" --config tiny --epochs 50 --max-steps 200 --seed 3407 --threads 1 \
  --checkpoint-every 1000 "${extra[@]}" --out "$run" -q
/usr/bin/python3 - "$run/metrics.jsonl" "$record" "$reference" <<'PY'
import json, sys
metrics, record, reference = sys.argv[1:4]
rows = [json.loads(l) for l in open(metrics) if l.strip()]
steps = [(r["step"], r["loss"]) for r in rows if "loss" in r and r.get("event") is None]
windows = []
for lo in range(0, 200, 50):
    v = [l for s, l in steps if lo < s <= lo + 50]
    windows.append(sum(v) / len(v))
curve = {"steps": 200, "window": 50, "window_mean_loss": windows,
         "points": [{"step": s, "loss": l} for s, l in steps]}
if record:
    json.dump(curve, open(record, "w"), indent=1)
    print("recorded", record, ["%.4f" % w for w in windows])
    sys.exit(0)
ref = json.load(open(reference))["window_mean_loss"]
worst = 0.0
print("window  reference  this build  difference")
for i, (a, b) in enumerate(zip(ref, windows)):
    d = (b - a) / a
    worst = max(worst, abs(d))
    print(f"{i*50+1:3d}-{i*50+50:3d}  {a:9.4f}  {b:10.4f}  {100*d:+8.2f} %")
print(f"largest difference {100*worst:.2f} % (limit 2 %)")
sys.exit(0 if worst <= 0.02 else 1)
PY
rc=$?
rm -rf "$run"
exit $rc
