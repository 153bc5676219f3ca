#!/usr/bin/env python3
"""Compares `dplan simulate --out` run directories: one markdown row per run.

    tools/compare_runs.py runs/unguided runs/collision [--v-low 10 --v-high 14] [--after S]
        [--labels a,b]

Columns (over the run's scenarios; the planner drives from the planning start to the end):
  CLS             the run's closed-loop score (summary.json, 0-100)
  at-fault        scenarios with an at-fault collision, and the number of such collisions
  TTC ok          share of scenarios whose time to collision stays within bound
  drivable        share of scenarios whose ego stays in the drivable area
  comfortable     share of scenarios passing nuPlan's comfort metric
  |jerk| > 4.13   share of scenarios whose longitudinal jerk leaves nuPlan's bound
  max |jerk|      median over scenarios of the largest longitudinal jerk, m/s^3
  mean v          mean over scenarios of the ego's mean speed, m/s
  v in band       share of scenarios whose mean speed lies in [v_low, v_high]
  --after S       both speed columns over the simulation time t >= S s only (past a ramp
                  from the starting speed), and a third: the share of that time in the band
  progress        mean ego progress along the expert route (ratio)
Only the standard library: runs on any python3.
"""
import argparse
import json
import os
import statistics
import sys


def load_run(path):
    summary_path = os.path.join(path, "summary.json")
    try:
        with open(summary_path) as f:
            summary = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        sys.exit(f"compare_runs: {summary_path}: {e}")
    scenarios = []
    folder = os.path.join(path, "scenarios")
    for entry in summary.get("per_scenario", []):
        file = os.path.join(folder, entry["id"] + ".json")
        try:
            with open(file) as f:
                scenarios.append(json.load(f))
        except (OSError, json.JSONDecodeError) as e:
            sys.exit(f"compare_runs: {file}: {e}")
    return summary, scenarios


def stat(metrics, metric, key, default=0.0):
    return metrics.get(metric, {}).get("stats", {}).get(key, default)


def row(label, summary, scenarios, v_low, v_high, after=None):
    n = len(scenarios)
    if n == 0:
        return f"| {label} | no scenarios |"
    at_fault = [stat(s["metrics"], "no_ego_at_fault_collisions", "number_of_all_at_fault_collisions")
                for s in scenarios]
    def share(metric):
        return sum(1 for s in scenarios if s["metrics"].get(metric, {}).get("score", 0) >= 1.0) / n
    jerk = [max(abs(stat(s["metrics"], "ego_is_comfortable", "max_ego_lon_jerk")),
                abs(stat(s["metrics"], "ego_is_comfortable", "min_ego_lon_jerk"))) for s in scenarios]
    jerk_bad = sum(1 for s in scenarios
                   if stat(s["metrics"], "ego_is_comfortable", "ego_lon_jerk_within_bounds", 1.0) < 1.0) / n
    start = after if after is not None else float("-inf")
    driven = [[e["v"] for e in s["ego"] if e["t"] >= start] for s in scenarios]
    driven = [v for v in driven if v]
    speeds = [statistics.fmean(v) for v in driven]
    in_band = sum(1 for v in speeds if v_low <= v <= v_high) / max(len(speeds), 1)
    time_in_band = ""
    if after is not None:
        time_in_band = (f" {statistics.fmean(sum(1 for x in v if v_low <= x <= v_high) / len(v) for v in driven):.2f} |"
                        if driven else " - |")
    progress = statistics.fmean(stat(s["metrics"], "ego_progress_along_expert_route",
                                     "ego_expert_progress_along_route_ratio") for s in scenarios)
    return (f"| {label} | {summary.get('score', float('nan')):.2f} | "
            f"{sum(1 for c in at_fault if c > 0)} ({int(sum(at_fault))}) | "
            f"{share('time_to_collision_within_bound'):.2f} | {share('drivable_area_compliance'):.2f} | "
            f"{share('ego_is_comfortable'):.2f} | {jerk_bad:.2f} | {statistics.median(jerk):.2f} | "
            f"{statistics.fmean(speeds) if speeds else float('nan'):.2f} | {in_band:.2f} |"
            f"{time_in_band} {progress:.2f} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="dplan simulate --out directories")
    parser.add_argument("--labels", help="comma-separated row labels (default: directory names)")
    parser.add_argument("--v-low", type=float, default=10.0)
    parser.add_argument("--v-high", type=float, default=14.0)
    parser.add_argument("--after", type=float, help="speed columns over t >= AFTER s only")
    args = parser.parse_args()
    labels = args.labels.split(",") if args.labels else [os.path.basename(os.path.normpath(r)) for r in args.runs]
    if len(labels) != len(args.runs):
        sys.exit("compare_runs: --labels must name every run")
    band = f"[{args.v_low:g}, {args.v_high:g}]"
    if args.after is None:
        speed_columns = f"mean v | v in {band}"
    else:
        speed_columns = (f"mean v (t >= {args.after:g} s) | v in {band} (t >= {args.after:g} s) | "
                         f"time in {band} (t >= {args.after:g} s)")
    print(f"| run | CLS | at-fault (n) | TTC ok | drivable | comfortable | jerk out | max jerk | "
          f"{speed_columns} | progress |")
    print("|---" * (11 if args.after is None else 12) + "|")
    for label, run in zip(labels, args.runs):
        summary, scenarios = load_run(run)
        print(row(label, summary, scenarios, args.v_low, args.v_high, args.after))


if __name__ == "__main__":
    main()
