#!/usr/bin/env python3
"""Writes an index.json that repeats the turning samples of a training mix.

    tools/weight_turning_samples.py RUN/round_2 OUT_DIR [--factor 3] [--degrees 30]

Reads the mix's index.json (a list of .npz paths, relative to its folder or absolute, with the
repetitions the rounds already put in), finds the samples whose ego future turns by more than
--degrees within the 8 s (|heading| of ego_agent_future at any step), and writes
OUT_DIR/index.json with those entries repeated --factor times and the rest once; absolute
paths, so `dplan train --data OUT_DIR` trains on it. Standard library only (the .npy header
is parsed here). docs/training.md, "Measured", has the experiment it served.
"""
import argparse
import ast
import json
import math
import os
import struct
import sys
import zipfile


def ego_headings(path):
    with zipfile.ZipFile(path) as z:
        raw = z.read("ego_agent_future.npy")
    if raw[:6] != b"\x93NUMPY":
        raise ValueError(f"{path}: ego_agent_future.npy is not an .npy array")
    major = raw[6]
    if major == 1:
        (hl,), start = struct.unpack("<H", raw[8:10]), 10
    else:
        (hl,), start = struct.unpack("<I", raw[8:12]), 12
    header = ast.literal_eval(raw[start:start + hl].decode("latin1"))
    if header["descr"] != "<f4" or header.get("fortran_order") or header["shape"][-1] != 3:
        raise ValueError(f"{path}: ego_agent_future must be little-endian float32 [80, 3], "
                         f"got {header}")
    data = raw[start + hl:]
    values = struct.unpack(f"<{len(data) // 4}f", data)
    return values[2::3]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mix", help="a folder with index.json (e.g. RUN/round_2)")
    ap.add_argument("out", help="folder for the new index.json")
    ap.add_argument("--factor", type=int, default=3)
    ap.add_argument("--degrees", type=float, default=30.0)
    a = ap.parse_args()
    if a.factor < 1:
        sys.exit("weight_turning_samples.py: --factor must be >= 1")
    index_path = os.path.join(a.mix, "index.json")
    try:
        index = json.load(open(index_path))
    except (OSError, ValueError) as e:
        sys.exit(f"weight_turning_samples.py: {index_path}: {e}")
    limit = math.radians(a.degrees)
    turning = {}
    out = []
    for p in index:
        path = p if os.path.isabs(p) else os.path.normpath(os.path.join(a.mix, p))
        if path not in turning:
            try:
                turning[path] = max(abs(h) for h in ego_headings(path)) > limit
            except (OSError, KeyError, ValueError, zipfile.BadZipFile) as e:
                sys.exit(f"weight_turning_samples.py: {path}: {e}")
        out += [path] * (a.factor if turning[path] else 1)
    os.makedirs(a.out, exist_ok=True)
    tmp = os.path.join(a.out, "index.json.partial")
    json.dump(out, open(tmp, "w"))
    os.replace(tmp, os.path.join(a.out, "index.json"))
    print(f"{len(turning)} samples, {sum(turning.values())} turning by more than "
          f"{a.degrees:g} deg; {len(index)} entries -> {len(out)}")


if __name__ == "__main__":
    main()
