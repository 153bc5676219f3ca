"""The cost of a Python planner in dplan's closed loop, against the same planner built in.

    PYTHONPATH=build/release/python /usr/bin/python3 bench/python_planner_overhead.py \
        [--store world.db] [--split val] [--limit N] [--repeats 3] [--json]

Constant velocity three ways on the same scenarios, one job, non-reactive:
  built-in    dplan's ConstantVelocityPlanner (C++)
  python      the same planner as a Python callable, given the features dict and the ego state
              (what a learned Python planner gets: features built, the GIL taken, arrays viewed)
  python-bare the callable with planner_features=False (features None): the call alone
Per variant: the median planner time per step (us; the simulator's own timing around each
plan, median over every step of every repeat), its overhead over the built-in one, and
simulated seconds per CPU second of the whole loop (best repeat). Without --store it builds the
tiny world with $DPLAN (default build/release/bin/dplan). Run it on an idle machine.
"""

import argparse
import json
import os
import statistics
import subprocess
import tempfile

import numpy as np

import dplan

T = 0.1 * np.arange(1, 81)
ZEROS = np.zeros(80)


def constant_velocity(features, ego):
    return np.stack([ego["v_lon"] * T, ZEROS, ZEROS], axis=1)


def measure(store, planner, repeats, **selection):
    step_us, rates = [], []
    for _ in range(repeats):
        s = dplan.simulate(store, planner, step_times=True, **selection)
        if s["num_failed"]:
            raise SystemExit(f"python_planner_overhead: {s['failed'][0]['reason']}")
        for seconds in s["plan_seconds"].values():
            step_us.extend(1e6 * x for x in seconds)
        rates.append(s["timing"]["simulated_s_per_cpu_s"])
    return statistics.median(step_us), max(rates), len(step_us) // repeats


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store")
    ap.add_argument("--split")
    ap.add_argument("--limit", type=int)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        store = args.store
        if store is None:
            store = os.path.join(tmp, "tiny.db")
            exe = os.environ.get("DPLAN", "build/release/bin/dplan")
            subprocess.run([exe, "world", "build", "--preset", "tiny", "--out", store, "-j", "2",
                            "-q"], check=True, env=dict(os.environ, SUMO_HOME="/usr/share/sumo"))
        selection = {"split": args.split, "limit": args.limit}
        rows = {}
        for name, planner, extra in [
            ("built-in", "constant-velocity", {}),
            ("python", constant_velocity, {}),
            ("python-bare", constant_velocity, {"planner_features": False}),
        ]:
            us, rate, steps = measure(store, planner, args.repeats, **selection, **extra)
            rows[name] = {"median_step_us": us, "simulated_s_per_cpu_s": rate, "steps": steps}
        base = rows["built-in"]["median_step_us"]
        for r in rows.values():
            r["overhead_us"] = r["median_step_us"] - base
    if args.json:
        print(json.dumps({"store": args.store or "tiny world", "repeats": args.repeats,
                          "rows": rows}, indent=1))
        return
    print(f"{rows['built-in']['steps']} steps per repeat, {args.repeats} repeats, "
          f"dplan {dplan.__version__} ({dplan.git_revision})\n")
    print("| planner | median us per step | overhead over built-in (us) | simulated s per CPU s |")
    print("|---|---|---|---|")
    for name, r in rows.items():
        print(f"| {name} | {r['median_step_us']:.1f} | {r['overhead_us']:.1f} | "
              f"{r['simulated_s_per_cpu_s']:.0f} |")


if __name__ == "__main__":
    main()
