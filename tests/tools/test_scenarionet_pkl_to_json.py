"""Tests of tools/scenarionet_pkl_to_json.py (run with Debian's /usr/bin/python3, which has numpy).

    /usr/bin/python3 -m unittest -v test_scenarionet_pkl_to_json      (from tests/tools)

The last tests import the converted scene with the built dplan ($DPLAN_BINARY_DIR/bin/dplan)
and compare against the shared real scenes ($DPLAN_SHARED_DATA/scenarionet); each skips when
that is absent.
"""

import collections
import importlib.util
import json
import math
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE_DIR = os.environ.get("DPLAN_SOURCE_DIR") or os.path.dirname(os.path.dirname(HERE))
TOOL = os.path.join(SOURCE_DIR, "tools", "scenarionet_pkl_to_json.py")

_spec = importlib.util.spec_from_file_location("scenarionet_pkl_to_json", TOOL)
tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tool)

STEPS = 30


def synthetic_scene():
    """A small ScenarioNet-style (Waymo) scene: an ego and a lead car on a straight lane pair,
    numpy state arrays, a set and a defaultdict in the metadata."""
    t = np.arange(STEPS)

    def track(x0, speed, obj_id):
        x = 1000.0 + x0 + speed * 0.1 * t
        position = np.stack([x, np.full(STEPS, 2000.0), np.zeros(STEPS)], axis=1)
        return {
            "type": "VEHICLE",
            "state": {
                "position": position,
                "length": np.full(STEPS, 4.8),
                "width": np.full(STEPS, 2.0),
                "height": np.full(STEPS, 1.6, dtype=np.float32),
                "heading": np.full(STEPS, 2.0 * np.pi),  # unwrapped, as WOMD writes it
                "velocity": np.stack([np.full(STEPS, speed), np.zeros(STEPS)], axis=1),
                "valid": np.ones(STEPS, dtype=bool),
            },
            "metadata": {"track_length": np.int64(STEPS), "type": "VEHICLE", "object_id": obj_id, "dataset": "waymo"},
        }

    def lane(y, entry, exit_):
        pts = np.stack([1000.0 + np.arange(0.0, 200.0, 1.0), np.full(200, y), np.zeros(200)], axis=1)
        return {
            "speed_limit_mph": 40.0,
            "speed_limit_kmh": np.float64(64.37376),
            "type": "LANE_SURFACE_STREET",
            "polyline": pts,
            "interpolating": False,
            "entry_lanes": np.array(entry, dtype=np.int64),
            "exit_lanes": np.array(exit_, dtype=np.int64),
            "left_boundaries": [],
            "right_boundaries": [],
            "left_neighbor": [],
            "right_neighbor": [],
            "width": np.full((200, 2), 1.8),
        }

    def line(y, kind):
        pts = np.stack([1000.0 + np.arange(0.0, 200.0, 2.0), np.full(100, y), np.zeros(100)], axis=1)
        return {"type": kind, "polyline": pts}

    tracks_to_predict = collections.defaultdict(dict)
    metadata = {
        "id": "synthetic0002",
        "coordinate": "waymo",
        "ts": np.round(np.arange(STEPS) * 0.1, 6),
        "metadrive_processed": False,
        "sdc_id": "51",
        "dataset": "waymo",
        "scenario_id": "synthetic0002",
        "source_file": None,
        "track_length": STEPS,
        "current_time_index": np.int64(10),
        "sdc_track_index": np.int32(1),
        "objects_of_interest": [],
        "tracks_to_predict": tracks_to_predict,
        "number_summary": {
            "num_objects": 2,
            "object_types": {"VEHICLE", "CYCLIST", "PEDESTRIAN"},
            "num_traffic_lights": 0,
        },
        "precision_check": np.float32(1.23456),
        "pair": (np.float64(0.0001), 7),
    }
    return {
        "id": "synthetic0002",
        "version": "v1.2",
        "length": STEPS,
        "tracks": {"7": track(40.0, 8.0, "7"), "51": track(10.0, 10.0, "51")},
        "dynamic_map_states": {},
        "map_features": {
            "100": lane(2000.0, [], []),
            "101": lane(2003.6, [], []),
            "300": line(1998.2, "ROAD_EDGE_BOUNDARY"),
            "301": line(2001.8, "ROAD_LINE_BROKEN_SINGLE_WHITE"),
            "302": line(2005.4, "ROAD_EDGE_BOUNDARY"),
        },
        "metadata": metadata,
    }


class Evil:
    """Unpickling this runs os.system: the restricted unpickler must refuse it."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def run_tool(*args):
    return subprocess.run([sys.executable, TOOL, *args], capture_output=True, text=True, timeout=120)


class ConverterTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="sn-pkl-test-")

    def tearDown(self):
        shutil.rmtree(self.dir, ignore_errors=True)

    def write_pickle(self, name, obj, protocol=4):
        path = os.path.join(self.dir, name)
        with open(path, "wb") as f:
            pickle.dump(obj, f, protocol=protocol)
        return path

    def convert(self, obj, protocol=4):
        src = self.write_pickle(f"scene_p{protocol}.pkl", obj, protocol)
        out = os.path.join(self.dir, "out")
        r = run_tool(src, "--out", out)
        self.assertEqual(r.returncode, 0, r.stderr)
        path = os.path.join(out, f"scene_p{protocol}.json")
        with open(path, encoding="utf-8") as f:
            return f.read()

    def test_layout_matches_the_readme(self):
        for protocol in (3, 4, 5):
            with self.subTest(protocol=protocol):
                text = self.convert(synthetic_scene(), protocol)
                self.assertNotIn(" ", text)  # compact
                self.assertNotIn("\n", text)
                doc = json.loads(text)
                # Same keys, same order.
                self.assertEqual(list(doc), ["id", "version", "length", "tracks", "dynamic_map_states",
                                             "map_features", "metadata"])
                self.assertEqual(list(doc["metadata"])[:3], ["id", "coordinate", "ts"])
                self.assertEqual(list(doc["tracks"]["51"]["state"]),
                                 ["position", "length", "width", "height", "heading", "velocity", "valid"])
                st = doc["tracks"]["51"]["state"]
                # Arrays -> nested lists; floats rounded to 3 decimals.
                self.assertEqual(len(st["position"]), STEPS)
                self.assertEqual(st["position"][1], [1011.0, 2000.0, 0.0])
                self.assertEqual(st["heading"][0], 6.283)
                self.assertEqual(st["height"][0], 1.6)  # float32 1.6 rounds back to 1.6
                self.assertEqual(st["valid"][:2], [True, True])
                meta = doc["metadata"]
                self.assertEqual(meta["ts"][3], 0.3)
                # numpy scalars -> numbers; None -> null; sets -> sorted; defaultdict -> object.
                self.assertEqual(meta["current_time_index"], 10)
                self.assertIsInstance(meta["current_time_index"], int)
                self.assertEqual(meta["sdc_track_index"], 1)
                self.assertEqual(meta["precision_check"], 1.235)
                self.assertEqual(meta["pair"], [0.0, 7])
                self.assertIsNone(meta["source_file"])
                self.assertEqual(meta["number_summary"]["object_types"], ["CYCLIST", "PEDESTRIAN", "VEHICLE"])
                self.assertEqual(meta["tracks_to_predict"], {})
                self.assertEqual(doc["tracks"]["51"]["metadata"]["track_length"], STEPS)
                lane = doc["map_features"]["100"]
                self.assertEqual(lane["speed_limit_kmh"], 64.374)
                self.assertEqual(lane["entry_lanes"], [])
                self.assertEqual(lane["width"][0], [1.8, 1.8])
                self.assertIn('"valid":[true,true', text)

    def test_defaultdict_with_items_becomes_a_plain_object(self):
        d = collections.defaultdict(list)
        d["b"].append(np.int64(2))
        d["a"].append(np.float64(1.23456))
        text = self.convert({"id": "x", "metadata": {"dd": d}})
        self.assertEqual(text, '{"id":"x","metadata":{"dd":{"b":[2],"a":[1.235]}}}')

    def test_malicious_pickle_is_refused(self):
        marker = os.path.join(self.dir, "pwned")
        out = os.path.join(self.dir, "out")
        for name, payload in [
            ("evil.pkl", {"id": "x", "tracks": Evil(marker)}),
            ("evil_top.pkl", Evil(marker)),
        ]:
            with self.subTest(name=name):
                src = self.write_pickle(name, payload)
                r = run_tool(src, "--out", out)
                self.assertNotEqual(r.returncode, 0)
                self.assertIn("refused to load global", r.stderr)
                self.assertTrue("posix.system" in r.stderr or "os.system" in r.stderr, r.stderr)
                self.assertFalse(os.path.exists(marker), "the payload ran")
                self.assertFalse(os.path.exists(os.path.join(out, name.replace(".pkl", ".json"))))
                self.assertEqual([f for f in os.listdir(out) if f.endswith(".tmp")], [])
        # The unpickler itself raises pickle.UnpicklingError.
        with self.assertRaises(pickle.UnpicklingError):
            tool.load_pickle(pickle.dumps(Evil(marker)))
        with self.assertRaises(pickle.UnpicklingError):
            tool.load_pickle(pickle.dumps(eval))  # builtins.eval
        # A factory stand-in may not be used as a function.
        with self.assertRaises(pickle.UnpicklingError):
            tool.load_pickle(b"\x80\x04\x8c\x08builtins\x8c\x04list\x93)R.")  # list()
        self.assertFalse(os.path.exists(marker))

    def test_bad_inputs_fail_cleanly(self):
        out = os.path.join(self.dir, "out")
        good = self.write_pickle("good.pkl", {"id": "x"})
        truncated = os.path.join(self.dir, "truncated.pkl")
        with open(good, "rb") as f, open(truncated, "wb") as g:
            g.write(f.read()[:-3])
        garbage = os.path.join(self.dir, "garbage.pkl")
        with open(garbage, "wb") as g:
            g.write(b"not a pickle at all")
        nan = self.write_pickle("nan.pkl", {"id": "x", "ts": np.array([0.0, np.nan])})
        not_dict = self.write_pickle("list.pkl", [1, 2, 3])
        for src, message in [
            (os.path.join(self.dir, "missing.pkl"), "cannot read"),
            (truncated, "not a readable pickle"),
            (garbage, "pickle"),
            (nan, "$.ts[1]: non-finite value nan"),
            (not_dict, "expected a ScenarioDescription"),
        ]:
            with self.subTest(src=os.path.basename(src)):
                r = run_tool(src, "--out", out)
                self.assertEqual(r.returncode, 1, r.stderr)
                self.assertIn(os.path.basename(src), r.stderr)
                self.assertIn(message, r.stderr)
        self.assertEqual(os.listdir(out), [])
        # NaN as null on request.
        r = run_tool(nan, "-o", os.path.join(self.dir, "nan.json"), "--nan-as-null")
        self.assertEqual(r.returncode, 0, r.stderr)
        with open(os.path.join(self.dir, "nan.json")) as f:
            self.assertEqual(f.read(), '{"id":"x","ts":[0.0,null]}')
        # One failing input among good ones: the good ones are written, the exit status is 1.
        r = run_tool(good, garbage, "--out", out)
        self.assertEqual(r.returncode, 1)
        self.assertEqual(os.listdir(out), ["good.json"])
        # Command-line errors.
        self.assertEqual(run_tool(good, garbage, "-o", os.path.join(self.dir, "x.json")).returncode, 2)
        self.assertEqual(run_tool(good).returncode, 2)
        self.assertEqual(run_tool(good, "--out", good).returncode, 2)

    def test_existing_output_is_replaced_atomically(self):
        src = self.write_pickle("scene.pkl", {"id": "new"})
        dst = os.path.join(self.dir, "scene.json")
        with open(dst, "w") as f:
            f.write("old")
        self.assertEqual(run_tool(src, "-o", dst).returncode, 0)
        with open(dst) as f:
            self.assertEqual(f.read(), '{"id":"new"}')
        bad = self.write_pickle("bad.pkl", Evil(os.path.join(self.dir, "m")))
        self.assertEqual(run_tool(bad, "-o", dst).returncode, 1)
        with open(dst) as f:
            self.assertEqual(f.read(), '{"id":"new"}')  # untouched
        self.assertEqual(sorted(os.listdir(self.dir)), ["bad.pkl", "scene.json", "scene.pkl"])

    def test_converted_scene_imports_with_dplan(self):
        binary_dir = os.environ.get("DPLAN_BINARY_DIR")
        dplan = os.path.join(binary_dir, "bin", "dplan") if binary_dir else None
        if not dplan or not os.path.exists(dplan):
            self.skipTest("dplan binary not found ($DPLAN_BINARY_DIR/bin/dplan)")
        json_path = os.path.join(self.dir, "synthetic.json")
        src = self.write_pickle("synthetic.pkl", synthetic_scene())
        r = run_tool(src, "-o", json_path)
        self.assertEqual(r.returncode, 0, r.stderr)
        store = os.path.join(self.dir, "store.db")
        r = subprocess.run([dplan, "import", "scenarionet", json_path, "--out", store, "-q"],
                           capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        r = subprocess.run([dplan, "info", store, "--json"], capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        info = json.loads(r.stdout)
        self.assertEqual(info["num_scenarios"], 1)
        sc = info["scenarios"][0]
        self.assertEqual(sc["id"], "synthetic0002")
        self.assertEqual(sc["source"], "scenarionet")
        self.assertEqual(sc["dataset"], "waymo")
        self.assertEqual(sc["steps"], STEPS)
        self.assertEqual(sc["num_agents"], 2)

    def test_round_trip_of_a_real_scene_is_byte_identical(self):
        # Rebuild a pickle from a shared real scene (numeric lists as numpy arrays), convert
        # it, and compare with the original bytes: the layout is exactly the README's.
        shared = os.environ.get("DPLAN_SHARED_DATA")
        path = os.path.join(shared, "scenarionet", "0.json") if shared else None
        if not path or not os.path.exists(path):
            self.skipTest("shared data scenarionet/0.json not found")
        with open(path, encoding="utf-8") as f:
            original = f.read()

        def numeric(v):
            return isinstance(v, (int, float)) and not isinstance(v, bool)

        def to_numpy(v):
            if isinstance(v, dict):
                return {k: to_numpy(x) for k, x in v.items()}
            if isinstance(v, list) and v:
                try:
                    arr = np.array(v)
                except ValueError:  # ragged
                    return [to_numpy(x) for x in v]
                if arr.dtype.kind == "f" and all(isinstance(x, float) or isinstance(x, list) for x in v):
                    return arr
                if arr.dtype.kind == "b":
                    return arr
                return [to_numpy(x) for x in v]
            if isinstance(v, float):
                return np.float64(v)
            return v

        scene = to_numpy(json.loads(original))
        self.assertIsInstance(scene["tracks"]["ego"]["state"]["position"], np.ndarray)
        self.assertEqual(self.convert(scene), original)


if __name__ == "__main__":
    unittest.main()
