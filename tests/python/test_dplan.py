"""Tests of the Python module dplan (python/, docs/python.md), with Debian's /usr/bin/python3.

    PYTHONPATH=build/release/python DPLAN_BINARY_DIR=build/release \
        /usr/bin/python3 -m pytest -q tests/python

The fixtures are a tiny embedded world built with the dplan CLI ($DPLAN_BINARY_DIR/bin/dplan,
SUMO_HOME=/usr/share/sumo) and `dplan features build` on it; the module is checked against
the CLI on the same store.
"""

import json
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
import unittest

import numpy as np

import dplan

BINARY_DIR = os.environ.get("DPLAN_BINARY_DIR", "build/release")
DPLAN = os.path.join(BINARY_DIR, "bin", "dplan")
STEPS = np.arange(1, 81, dtype=np.float64)
TMP = None


def cli(*args, check=True):
    env = dict(os.environ, SUMO_HOME=os.environ.get("SUMO_HOME", "/usr/share/sumo"))
    r = subprocess.run([DPLAN, *args], capture_output=True, text=True, env=env)
    if check and r.returncode != 0:
        raise AssertionError(f"dplan {' '.join(args)} failed ({r.returncode}): {r.stderr}")
    return r


def setUpModule():
    global TMP
    TMP = tempfile.mkdtemp(prefix="dplan_python_test_")
    cli("world", "build", "--preset", "tiny", "--out", store_path(), "-j", "2", "-q")


def tearDownModule():
    shutil.rmtree(TMP, ignore_errors=True)


def store_path():
    return os.path.join(TMP, "tiny.db")


def constant_velocity(features, ego):
    """The built-in constant-velocity planner in Python: straight on at the current speed."""
    plan = np.zeros((80, 3))
    plan[:, 0] = ego["v_lon"] * 0.1 * STEPS
    return plan


def ego_history(run_dir, scenario_id):
    with open(os.path.join(run_dir, "scenarios", scenario_id + ".json")) as f:
        return json.load(f)


class ClosedLoopTest(unittest.TestCase):
    def test_python_planner_drives_like_the_builtin_one_bit_for_bit(self):
        for mode in ("non-reactive", "reactive"):
            a_dir, b_dir = os.path.join(TMP, "cv-" + mode), os.path.join(TMP, "py-" + mode)
            builtin = dplan.simulate(store_path(), "constant-velocity", mode=mode, out=a_dir)
            python = dplan.simulate(store_path(), constant_velocity, mode=mode, out=b_dir, jobs=2)
            self.assertEqual(builtin["score"], python["score"], mode)
            self.assertEqual(python["planner"], "constant_velocity")
            self.assertGreater(builtin["score"], 0.0)  # some scenarios are driven, not all crash
            self.assertEqual(len(python["per_scenario"]), len(dplan.Store(store_path())))
            for row_a, row_b in zip(builtin["per_scenario"], python["per_scenario"]):
                self.assertEqual(row_a["metrics"], row_b["metrics"], row_a["id"])
                self.assertEqual(row_b["fallback_plans"], 0)
                ego_a = ego_history(a_dir, row_a["id"])["ego"]
                ego_b = ego_history(b_dir, row_b["id"])["ego"]
                self.assertEqual(len(ego_a), len(ego_b))
                for s, t in zip(ego_a, ego_b):
                    for key in ("x", "y", "heading", "v", "a", "steering"):
                        self.assertEqual(s[key], t[key], (row_a["id"], key))
            with open(os.path.join(b_dir, "summary.json")) as f:
                self.assertEqual(json.load(f)["score"], python["score"])

    def test_the_summary_is_the_clis(self):
        out = os.path.join(TMP, "idm-cli")
        cli("simulate", "-q", "--store", store_path(), "--planner", "idm", "--split", "val",
            "--out", out)
        with open(os.path.join(out, "summary.json")) as f:
            from_cli = json.load(f)
        from_python = dplan.simulate(dplan.Store(store_path()), "idm", split="val")
        for key in ("score", "metrics", "by_type", "per_scenario", "failed", "planner", "mode"):
            self.assertEqual(from_cli[key], from_python[key], key)
        rows = dplan.run_metrics(out)
        self.assertEqual([r["id"] for r in rows], [r["id"] for r in from_cli["per_scenario"]])
        for r in rows:
            self.assertIn("score", r["metrics"]["no_ego_at_fault_collisions"])
            self.assertIn("at_fault_collision", r["failure_onsets"])

    def test_a_planner_that_raises_or_returns_nan_falls_back_with_the_reason(self):
        def raises(features, ego):
            if ego["iteration"] == 3:
                raise ValueError("no plan today")
            return constant_velocity(features, ego)

        def nan(features, ego):
            plan = constant_velocity(features, ego)
            if ego["iteration"] == 3:
                plan[10, 1] = np.nan
            return plan

        def wrong_shape(features, ego):
            return np.zeros((80, 2))

        cases = [(raises, "the Python planner raised ValueError: no plan today (at "),
                 (nan, "the Python planner returned a non-finite value in row 10"),
                 (wrong_shape, "the Python planner returned shape (80, 2), not (N, 3) with N >= 2")]
        scenario_id = dplan.Store(store_path()).ids(limit=1)[0]
        for planner, reason in cases:
            out = os.path.join(TMP, "fallback-" + planner.__name__)
            summary = dplan.simulate(store_path(), planner, scenarios=[scenario_id], out=out)
            self.assertEqual(summary["num_failed"], 0)
            self.assertGreaterEqual(summary["per_scenario"][0]["fallback_plans"], 1)
            run = ego_history(out, scenario_id)
            self.assertEqual(run["ego"][3]["plan_status"], "fallback")
            messages = [m for m in run["plan_messages"] if m["iteration"] == 3]
            self.assertEqual(len(messages), 1)
            self.assertTrue(messages[0]["message"].startswith(reason), messages[0]["message"])

    def test_a_keyboard_interrupt_stops_the_run(self):
        def interrupted(features, ego):
            raise KeyboardInterrupt

        with self.assertRaises(KeyboardInterrupt):
            dplan.simulate(store_path(), interrupted)

    def test_ctrl_c_stops_a_long_run_soon(self):
        timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
        start = time.monotonic()
        timer.start()
        with self.assertRaises(KeyboardInterrupt):
            dplan.simulate(store_path(), "pdm-closed", mode="reactive")  # ~20 s uninterrupted
        timer.join()
        self.assertLess(time.monotonic() - start, 5.0)

    def test_other_python_threads_run_while_dplan_simulates(self):
        ticks = [0]
        stop = threading.Event()

        def count():
            while not stop.is_set():
                ticks[0] += 1

        t = threading.Thread(target=count)
        t.start()
        try:
            before = ticks[0]
            dplan.simulate(store_path(), "pdm-closed", limit=2)
            during = ticks[0] - before
        finally:
            stop.set()
            t.join()
        self.assertGreater(during, 0)

    def test_bad_input_raises_with_the_clis_message(self):
        missing = os.path.join(TMP, "missing.db")
        r = cli("info", missing, check=False)
        self.assertEqual(r.returncode, 2)
        message = r.stderr.strip().removeprefix("dplan: error: ")
        with self.assertRaises(dplan.StoreError) as e:
            dplan.Store(missing)
        self.assertEqual(str(e.exception), message)
        self.assertEqual(e.exception.file, missing)
        with self.assertRaises(dplan.StoreError) as e:
            dplan.simulate(missing, "idm")
        self.assertEqual(str(e.exception), message)
        with self.assertRaises(dplan.ConfigError) as e:
            dplan.simulate(store_path(), "no-such-planner")
        self.assertIn("no-such-planner", str(e.exception))
        self.assertIsInstance(e.exception, ValueError)
        with self.assertRaises(dplan.DataError):
            dplan.simulate(store_path(), "idm", split="no-such-split")
        with self.assertRaises(dplan.DataError):
            dplan.run_metrics(os.path.join(TMP, "no-run"))


class StoreAndFeaturesTest(unittest.TestCase):
    def test_scenarios_as_numpy(self):
        store = dplan.Store(store_path())
        rows = store.list(split="val")
        self.assertTrue(rows)
        self.assertTrue(all(r["split"] == "val" for r in rows))
        sc = store.load(rows[0]["id"])
        self.assertEqual(sc.id, rows[0]["id"])
        ego = sc.ego
        self.assertEqual(ego["states"].shape, (sc.num_steps, 9))
        self.assertEqual(ego["valid"].shape, (sc.num_steps,))
        self.assertTrue(ego["valid"][sc.current_step])
        agents = sc.agents
        self.assertEqual(agents["states"].shape, (len(agents["ids"]), sc.num_steps, 8))
        self.assertEqual(len(agents["categories"]), len(agents["ids"]))
        lanes = sc.map["lanes"] + sc.map["lane_connectors"]
        self.assertTrue(lanes)
        self.assertEqual(lanes[0]["centerline"].shape[1], 2)
        lane_ids = {lane["id"] for lane in lanes}
        self.assertTrue(set(sc.route["lane_ids"]) <= lane_ids)
        self.assertEqual(sc.timestamps_us.shape, (sc.num_steps,))
        self.assertEqual(len(list(store.scenarios(split="val"))), len(rows))
        with self.assertRaises(dplan.StoreError):
            store.load("no-such-scenario")

    def test_features_equal_the_npz_files_of_features_build(self):
        out = os.path.join(TMP, "features")
        cli("features", "build", "--store", store_path(), "--split", "val", "--limit", "2",
            "--out", out, "-q")
        with open(os.path.join(out, "index.json")) as f:
            files = set(json.load(f))
        store = dplan.Store(store_path())
        items = []
        for sc in store.scenarios(split="val", limit=2):
            for step in dplan.planning_steps(sc):
                items.append((sc, step))
        self.assertEqual({dplan.sample_file_name(sc.id, step) for sc, step in items}, files)
        for sc, step in items:
            expected = np.load(os.path.join(out, dplan.sample_file_name(sc.id, step)))
            got = dplan.features(sc, step)
            self.assertEqual(set(got), set(expected.files))
            for key in expected.files:
                if key in ("map_name", "token"):
                    self.assertEqual(got[key], str(expected[key]), key)
                    continue
                self.assertEqual(got[key].dtype, expected[key].dtype, key)
                np.testing.assert_array_equal(got[key], expected[key], err_msg=key)
                self.assertFalse(got[key].flags.writeable)
        batch = dplan.features_batch(items[:3], jobs=2)
        for i, (sc, step) in enumerate(items[:3]):
            one = dplan.features(sc, step)
            np.testing.assert_array_equal(batch["lanes"][i], one["lanes"])
            self.assertEqual(batch["token"][i], one["token"])
        self.assertEqual(batch["neighbor_agents_past"].shape[0], 3)
        with self.assertRaises(dplan.ConfigError):
            dplan.features(items[0][0], 100000)

    def test_diffusion_planner_plan_is_plan_json(self):
        sc = dplan.Store(store_path()).load(dplan.Store(store_path()).ids(split="val")[0])
        out = os.path.join(TMP, "plan.json")
        cli("plan", "--store", store_path(), "--scenario", sc.id, "--step", "30", "--samples",
            "2", "--out", out)
        with open(out) as f:
            expected = json.load(f)
        planner = dplan.DiffusionPlanner(samples=2)
        got = planner.plan(sc, 30)
        self.assertEqual(got, expected)
        self.assertEqual(got["status"], "ok")
        self.assertEqual(len(got["ego"]), 80)
        with self.assertRaises(dplan.DataError):
            dplan.DiffusionPlanner(checkpoint=os.path.join(TMP, "missing.dpt"))


if __name__ == "__main__":
    unittest.main()
