#!/usr/bin/env python3
"""shrink_scene.py FORMAT IN OUT: a small copy of a scene JSON (WOMD "womd" or ScenarioNet
"scenarionet") for a fuzz seed: a few agents (the ego kept), a few map features with every
second point, coordinates rounded. The layout and the quirks of the source file are kept, so the
importer's paths stay reachable while each mutation stays cheap. Writes into the build dir only
(the shared data is licensed for testing, never for the repository)."""
import json
import sys


def rounded(v):
    if isinstance(v, float):
        return round(v, 3)
    if isinstance(v, list):
        return [rounded(x) for x in v]
    if isinstance(v, dict):
        return {k: rounded(x) for k, x in v.items()}
    return v


def shrink_womd(d, keep_agents=4, keep_roads=8):
    objects = d.get("objects", [])
    meta = d.get("metadata") or {}
    sdc = meta.get("sdc_track_index")
    keep = list(range(min(keep_agents, len(objects))))
    if isinstance(sdc, int) and 0 <= sdc < len(objects) and sdc not in keep:
        keep[-1] = sdc
    d["objects"] = [objects[i] for i in keep]
    if isinstance(sdc, int) and sdc in keep:
        meta["sdc_track_index"] = keep.index(sdc)
    for key in ("objects_of_interest", "tracks_to_predict"):
        meta.pop(key, None)
    roads = d.get("roads", [])[:keep_roads]
    for r in roads:
        g = r.get("geometry")
        if isinstance(g, list) and len(g) > 4:
            r["geometry"] = g[::2] + ([g[-1]] if len(g) % 2 == 0 else [])
    d["roads"] = roads
    return d


def shrink_scenarionet(d, keep_agents=4, keep_features=12):
    tracks = d.get("tracks", {})
    meta = d.get("metadata", {})
    sdc = str(meta.get("sdc_id", ""))
    names = [k for k in tracks if k == sdc] + [k for k in tracks if k != sdc]
    d["tracks"] = {k: tracks[k] for k in names[:keep_agents]}
    for key in ("objects_of_interest", "tracks_to_predict", "object_summary"):
        meta.pop(key, None)
    feats = list(d.get("map_features", {}).items())[:keep_features]
    for _, f in feats:
        for key in ("polyline", "polygon"):
            p = f.get(key)
            if isinstance(p, list) and len(p) > 4:
                f[key] = p[::2] + ([p[-1]] if len(p) % 2 == 0 else [])
    d["map_features"] = dict(feats)
    dyn = d.get("dynamic_map_states") or {}
    d["dynamic_map_states"] = dict(list(dyn.items())[:2])
    return d


def main():
    fmt, src, dst = sys.argv[1:4]
    with open(src) as f:
        d = json.load(f)
    d = shrink_womd(d) if fmt == "womd" else shrink_scenarionet(d)
    with open(dst, "w") as f:
        json.dump(rounded(d), f, separators=(",", ":"))


if __name__ == "__main__":
    main()
