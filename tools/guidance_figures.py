#!/usr/bin/env python3
"""The figures of docs/guidance.md: planned speed along open-loop plans, unguided and guided.

    python3 tools/guidance_figures.py STORE [--dplan build/release/bin/dplan]
        [--checkpoint models/dplan-world-official.dpt] [--out docs/img] [--scenes ID@STEP,...]

Runs `dplan plan` on each scene (same seed for every variant, so the variants differ by the
guidance alone) and draws:
  guidance_comfort.png  unguided, --guide comfort (motion=1), --guide comfort,motion=0
  guidance_speed.png    lane speed limits masked: unguided, the mean-speed energy
                        (--guide speed,profile=0; 10-14 m/s), the speed profile (--guide speed),
                        and the profile with --guide comfort
Needs matplotlib and numpy (Debian: python3-matplotlib, python3-numpy).
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

DEFAULT_SCENES = ("tiny-test-r0-v109-t00177-near_multiple_vehicles@60,"
                  "tiny-test-r0-v101-t00024-low_magnitude_speed@60,"
                  "tiny-test-r0-v104-t00117-starting_right_turn@100")


V_MAX = 25.0  # m/s, the top of the speed axis


def speeds(plan):
    """Planned speed (m/s) over each 0.1-s step, from the current pose on."""
    p0 = plan["ego_pose"]
    pts = [(p0["x"], p0["y"])] + [(e["x"], e["y"]) for e in plan["ego"]]
    return [math.hypot(b[0] - a[0], b[1] - a[1]) / 0.1 for a, b in zip(pts, pts[1:])]


def run_plan(args, scene, step, extra, tmp):
    out = os.path.join(tmp, f"{scene}@{step}@{abs(hash(tuple(extra)))}.json")
    cmd = [args.dplan, "plan", "--store", args.store, "--scenario", scene, "--step", str(step),
           "--seed", "0", "--out", out] + (["--checkpoint", args.checkpoint] if args.checkpoint
                                            else []) + extra
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"guidance_figures: {' '.join(cmd)} failed:\n{r.stderr}")
    with open(out) as f:
        return json.load(f)


def figure(args, scenes, variants, path, title, band=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(scenes), figsize=(4.6 * len(scenes), 4.6), squeeze=False)
    with tempfile.TemporaryDirectory() as tmp:
        for ax, (scene, step) in zip(axes[0], scenes):
            for label, extra, style in variants:
                plan = run_plan(args, scene, step, extra, tmp)
                v = speeds(plan)
                t = [0.1 * (i + 1) for i in range(len(v))]
                energy = plan.get("guidance", {}).get("energies", {})
                tag = ", ".join(f"{k} {e:.3g}" for k, e in energy.items())
                if tag:
                    label += f" (E: {tag})"
                if max(v) > V_MAX:  # off the axis: say how far
                    label += f"; first 0.1 s: {v[0]:.0f} m/s" if v[0] > V_MAX else "; off scale"
                ax.plot(t, v, style, label=label, lw=1.4)
            if band:
                ax.axhspan(band[0], band[1], color="tab:green", alpha=0.12, label="target band")
            ax.set_title(f"{scene.split('-', 4)[-1]} @ step {step}", fontsize=9)
            ax.set_ylim(0.0, V_MAX)
            ax.set_xlabel("plan time (s)")
            ax.set_ylabel("planned speed (m/s)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"guidance_figures: wrote {path}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("store")
    ap.add_argument("--dplan", default="build/release/bin/dplan")
    ap.add_argument("--checkpoint", default="models/dplan-world-official.dpt")
    ap.add_argument("--out", default="docs/img")
    ap.add_argument("--scenes", default=DEFAULT_SCENES, help="ID@STEP,...")
    args = ap.parse_args()
    scenes = []
    for item in args.scenes.split(","):
        sid, _, step = item.partition("@")
        if not step.isdigit():
            sys.exit(f"guidance_figures: --scenes item '{item}' is not ID@STEP")
        scenes.append((sid, int(step)))
    os.makedirs(args.out, exist_ok=True)
    figure(args, scenes,
           [("unguided", [], "k-"), ("comfort", ["--guide", "comfort"], "tab:orange"),
            ("comfort, motion=0", ["--guide", "comfort,motion=0"], "tab:blue")],
           os.path.join(args.out, "guidance_comfort.png"),
           "Comfort guidance (Gauss-Newton step): planned speed, same noise")
    figure(args, scenes,
           [("limits masked", ["--no-speed-limits"], "k-"),
            ("+ mean speed 10-14 (profile=0)",
             ["--no-speed-limits", "--guide", "speed,v_low=10,v_high=14,profile=0"], "tab:red"),
            ("+ speed profile 10-14 (the default)",
             ["--no-speed-limits", "--guide", "speed,v_low=10,v_high=14"], "tab:orange"),
            ("+ speed profile 10-14 + comfort",
             ["--no-speed-limits", "--guide", "speed,v_low=10,v_high=14", "--guide", "comfort"],
             "tab:purple")],
           os.path.join(args.out, "guidance_speed.png"),
           "Target-speed guidance (straight through): planned speed, lane limits masked",
           band=(10.0, 14.0))


if __name__ == "__main__":
    main()
