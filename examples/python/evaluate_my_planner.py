"""Your own planner in dplan's closed loop and nuPlan's metrics: constant velocity in Python.

    PYTHONPATH=build/release/python /usr/bin/python3 examples/python/evaluate_my_planner.py world.db
"""
import sys

import numpy as np

import dplan

T = 0.1 * np.arange(1, 81)  # the plan's times: 0.1 s ... 8 s


def my_planner(features, ego):
    """features: the model's input dict (official keys, ego frame); ego: the state now.
    Returns (80, 3): x, y, heading of the rear axle in the ego frame at T."""
    return np.stack([ego["v_lon"] * T, np.zeros(80), np.zeros(80)], axis=1)


summary = dplan.simulate(sys.argv[1], my_planner, mode="non-reactive", jobs=2, out="runs/mine")
print(f"CLS {summary['score']:.2f} on {summary['num_scenarios']} scenarios (runs/mine)")
