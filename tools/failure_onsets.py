#!/usr/bin/env python3
"""Where closed-loop failures began: per scenario type, from `dplan simulate --out` run dirs.

    tools/failure_onsets.py runs/dp [runs/other ...]

For each run, one markdown table: per scenario type the scenarios, and for each failure kind
(an at-fault collision, the ego far outside the drivable area, the ego off the route) how many
scenarios had it and the median simulated time at which it first happened (scenarios/<id>.json
`failure_onsets`, iterations of 0.1 s). `dplan render --run DIR --scenario ID` draws one.
Only the standard library.
"""
import json
import os
import statistics
import sys

KINDS = ["at_fault_collision", "off_drivable_area", "off_route"]


def main(argv):
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    for run in argv:
        summary_path = os.path.join(run, "summary.json")
        try:
            with open(summary_path) as f:
                summary = json.load(f)
        except (OSError, json.JSONDecodeError) as e:
            print(f"{summary_path}: {e}", file=sys.stderr)
            return 2
        by_type = {}
        every = []
        for row in summary["per_scenario"]:
            path = os.path.join(run, "scenarios", row["id"] + ".json")
            with open(path) as f:
                onsets = json.load(f).get("failure_onsets")
            if onsets is None:
                print(f"{path}: no failure_onsets (a run of an older dplan)", file=sys.stderr)
                return 2
            every.append(onsets)
            for tag in row["tags"] or ["untagged"]:
                by_type.setdefault(tag, []).append(onsets)
        print(f"\n{run} ({summary['planner']}, {summary['mode']}, CLS {summary['score']:.2f})\n")
        print("| type | n | " + " | ".join(f"{k}: scen. (median onset s)" for k in KINDS) + " |")
        print("|---|---|" + "---|" * len(KINDS))
        rows = sorted(by_type.items()) + [("**all**", every)]
        for tag, onsets in rows:
            cells = []
            for k in KINDS:
                t = [0.1 * o[k] for o in onsets if o.get(k) is not None]
                cells.append(f"{len(t)} ({statistics.median(t):.1f})" if t else "0")
            print(f"| {tag} | {len(onsets)} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
