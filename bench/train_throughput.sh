#!/usr/bin/env bash
# Training throughput table for docs/training.md: `dplan bench train` for both configs at
# batch 32, 64 and 128 (samples/s, share of the GEMM ceiling measured in the same run, peak
# memory), then the small config's scaling at batch 64: 1 rank x 1 thread, 1 rank x 2
# threads, 2 ranks x 1 thread (--nproc 2).
#
#   bench/train_throughput.sh [--dplan BIN] [--steps N]
#
# Run it on an idle machine: it is the machine's two cores that it measures. About 4 minutes.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
dplan="$here/../build/release/bin/dplan"
steps=4
while [ $# -gt 0 ]; do
  case "$1" in
    --dplan) dplan=$2; shift 2 ;;
    --steps) steps=$2; shift 2 ;;
    *) echo "train_throughput.sh: unknown argument $1" >&2; exit 64 ;;
  esac
done
[ -x "$dplan" ] || { echo "train_throughput.sh: no dplan binary at $dplan" >&2; exit 2; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# One measurement: prints the JSON line with the peak resident memory (MiB; with ranks, the
# largest rank's) added.
measure() {
  /usr/bin/time -f "%M" -o "$tmp/rss" "$dplan" bench train --json --steps "$steps" --warmup 1 "$@" \
    > "$tmp/out"
  /usr/bin/python3 -c "
import json,sys
j=json.loads(open('$tmp/out').read().strip().splitlines()[-1])
j['max_rss_mib']=int(open('$tmp/rss').read().split()[-1])/1024
print(json.dumps(j))"
}
echo "| config | batch | ranks x threads | samples/s | share of the GEMM ceiling | step ms (fwd / bwd) | peak memory |"
echo "|---|---|---|---|---|---|---|"
row() {
  /usr/bin/python3 -c "
import json,sys
j=json.loads(sys.stdin.read())
print('| {config} | {batch_size} | {ranks} x {threads} | {samples_per_s:.1f} | {f:.0%} | {median_step_ms:.0f} ({forward_ms:.0f} / {backward_ms:.0f}) | {max_rss_mib:.0f} MiB |'.format(f=j['fraction_of_ceiling'], **j))"
}
for config in cpu paper; do
  for b in 32 64 128; do
    measure --config "$config" --batch-size "$b" --threads 1 | row
  done
done
measure --config cpu --batch-size 64 --threads 2 | row
measure --config cpu --batch-size 64 --threads 1 --nproc 2 | row
measure --config paper --batch-size 32 --threads 2 | row
measure --config paper --batch-size 32 --threads 1 --nproc 2 | row
