#!/usr/bin/env python3
"""Convert ScenarioNet "ScenarioDescription" pickles (.pkl) to the JSON layout that
`dplan import scenarionet` reads.

    scenarionet_pkl_to_json.py sd_waymo_v1.2_xxx.pkl sd_nuscenes_v1.0-mini_scene-0103.pkl --out json/
    scenarionet_pkl_to_json.py scene.pkl -o scene.json

The JSON keeps the pickle's nested keys in their order; numpy arrays become nested arrays,
floats are rounded to 3 decimals (mm / mrad), numpy scalars become plain numbers, sets become
sorted arrays, None becomes null and a collections.defaultdict becomes a plain object. The JSON
is compact (no whitespace).

Pickles can run arbitrary code when loaded, so this tool never uses pickle.load: its
unpickler resolves only the numpy globals that rebuild arrays, dtypes and scalars. Any other
global (os.system, a class, a function) is refused with pickle.UnpicklingError before anything
runs. collections.defaultdict is not imported either: it is built as a plain dict.

Needs numpy (Debian: python3-numpy). Exit status: 0 when every input converted, 1 when one
failed (each output is written to a temporary file and renamed, so a failure leaves no
partial output), 2 for command-line errors.
"""

import argparse
import importlib
import io
import json
import math
import os
import pickle
import sys
import tempfile

try:
    import numpy as np
except ImportError:  # pragma: no cover - depends on the interpreter
    sys.exit(
        "scenarionet_pkl_to_json.py: numpy is required (Debian: apt install python3-numpy; "
        "or run it with a python3 that has numpy)"
    )

DECIMALS = 3

# (module, name) pairs the unpickler may resolve: numpy's array, dtype and scalar rebuilders.
# numpy >= 2 writes "numpy._core", older numpy "numpy.core"; either spelling is accepted and
# resolved in whichever the installed numpy has. _frombuffer is what protocol-5 pickles use.
_NUMPY_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
}

# Types a pickled defaultdict names as its default factory. They stand in as inert markers that
# only the defaultdict replacement accepts (and ignores). The one exception: protocol-3 pickles
# (Python <= 3.7's default) write a set as builtins.set([items]), so set and frozenset may be
# called with one list of already-unpickled values.
_FACTORY_NAMES = {"list", "dict", "set", "frozenset", "tuple", "int", "float", "str", "bool"}
_SET_TYPES = {"set": set, "frozenset": frozenset}


class ConversionError(Exception):
    """A pickle that cannot be converted (refused, corrupt or holding unsupported values)."""


class RefusedError(pickle.UnpicklingError):
    """The pickle names a global (a function or class) this tool does not load."""


class _Factory:
    """Stand-in for a defaultdict's default factory (builtins.list, ...); calling it is refused."""

    def __init__(self, name):
        self.name = name

    def __call__(self, *args, **kwargs):
        if self.name in _SET_TYPES and not kwargs and len(args) <= 1:
            if not args:
                return _SET_TYPES[self.name]()
            if isinstance(args[0], list):
                return _SET_TYPES[self.name](args[0])
        raise RefusedError(
            f"refused: builtins.{self.name} may only appear as a defaultdict's default factory"
        )

    def __repr__(self):
        return f"<factory builtins.{self.name}>"


def _plain_dict(*args):
    """collections.defaultdict replacement: a plain dict (the items follow as SETITEMS)."""
    if len(args) > 1 or (args and not (args[0] is None or isinstance(args[0], _Factory))):
        raise RefusedError("refused: a defaultdict with an unsupported default factory")
    return {}


def _numpy_global(module, name):
    canonical = module.replace("numpy._core", "numpy.core", 1)
    if (canonical, name) not in _NUMPY_GLOBALS:
        return None
    candidates = [canonical, canonical.replace("numpy.core", "numpy._core", 1)]
    for mod in candidates:
        try:
            return getattr(importlib.import_module(mod), name)
        except (ImportError, AttributeError):
            continue
    raise pickle.UnpicklingError(f"numpy has no {module}.{name} (numpy {np.__version__})")


class RestrictedUnpickler(pickle.Unpickler):
    """Resolves only numpy's array-reconstruction globals; everything else is refused."""

    def find_class(self, module, name):
        found = _numpy_global(module, name)
        if found is not None:
            return found
        if module == "collections" and name == "defaultdict":
            return _plain_dict
        if module in ("builtins", "__builtin__") and name in _FACTORY_NAMES:
            return _Factory(name)
        raise RefusedError(
            f"refused to load global '{module}.{name}': only numpy arrays, dtypes and scalars "
            "(and collections.defaultdict, read as a plain dict) may appear in a ScenarioNet pickle"
        )

    def persistent_load(self, pid):
        raise RefusedError("refused: the pickle uses persistent ids")


def load_pickle(data):
    """Unpickles bytes with the restricted unpickler."""
    return RestrictedUnpickler(io.BytesIO(data)).load()


def _number(x, where, nan_as_null):
    if isinstance(x, bool):
        return x
    if isinstance(x, int):
        return x
    if not math.isfinite(x):
        if nan_as_null:
            return None
        raise ConversionError(f"{where}: non-finite value {x} (JSON has no NaN/inf; see --nan-as-null)")
    return round(x, DECIMALS)


def to_json_value(value, where="$", nan_as_null=False):
    """Converts an unpickled ScenarioNet value into JSON-ready Python values."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float)):
        return _number(value, where, nan_as_null)
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            if value.dtype.kind in "OUS":
                return [to_json_value(v, f"{where}[{i}]", nan_as_null) for i, v in enumerate(value.tolist())]
            raise ConversionError(f"{where}: unsupported numpy array dtype {value.dtype}")
        return to_json_value(value.tolist(), where, nan_as_null)
    if isinstance(value, np.generic):
        return to_json_value(value.item(), where, nan_as_null)
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            key = _key(k, where)
            out[key] = to_json_value(v, f"{where}.{key}", nan_as_null)
        return out
    if isinstance(value, (list, tuple)):
        return [to_json_value(v, f"{where}[{i}]", nan_as_null) for i, v in enumerate(value)]
    if isinstance(value, (set, frozenset)):
        items = [to_json_value(v, f"{where}{{}}", nan_as_null) for v in value]
        try:
            return sorted(items)
        except TypeError:
            return sorted(items, key=lambda v: (type(v).__name__, json.dumps(v, sort_keys=True)))
    if isinstance(value, bytes):
        try:
            return value.decode("utf-8")
        except UnicodeDecodeError:
            raise ConversionError(f"{where}: bytes that are not UTF-8 text") from None
    raise ConversionError(f"{where}: unsupported value of type {type(value).__name__}")


def _key(k, where):
    if isinstance(k, np.generic):
        k = k.item()
    if isinstance(k, str):
        return k
    if isinstance(k, bool) or k is None:
        return json.dumps(k)
    if isinstance(k, (int, float)):
        return str(k)
    raise ConversionError(f"{where}: unsupported key of type {type(k).__name__}")


def convert_bytes(data, nan_as_null=False):
    """Pickle bytes -> compact JSON text."""
    try:
        scene = load_pickle(data)
    except RefusedError as e:
        raise ConversionError(f"unsafe pickle: {e}") from None
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError,
            MemoryError) as e:
        raise ConversionError(f"not a readable pickle ({type(e).__name__}: {e})") from None
    if not isinstance(scene, dict):
        raise ConversionError(f"expected a ScenarioDescription (a dict), got {type(scene).__name__}")
    value = to_json_value(scene, "$", nan_as_null)
    return json.dumps(value, separators=(",", ":"), allow_nan=False)


def write_atomic(path, text):
    """Writes `text` to a temporary file beside `path`, then renames it into place."""
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=directory, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def convert_file(src, dst, nan_as_null=False):
    try:
        with open(src, "rb") as f:
            data = f.read()
    except OSError as e:
        raise ConversionError(f"cannot read: {e.strerror}") from None
    text = convert_bytes(data, nan_as_null)
    try:
        write_atomic(dst, text)
    except OSError as e:
        raise ConversionError(f"cannot write {dst}: {e.strerror}") from None


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="scenarionet_pkl_to_json.py",
        description="Convert ScenarioNet ScenarioDescription pickles to JSON for `dplan import scenarionet`.",
    )
    parser.add_argument("inputs", nargs="+", metavar="INPUT.pkl", help="ScenarioNet .pkl files")
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--out", metavar="DIR", help="output directory: DIR/<stem>.json per input")
    target.add_argument("-o", dest="output", metavar="FILE", help="output file (one input only)")
    parser.add_argument(
        "--nan-as-null", action="store_true", help="write NaN/inf as null instead of failing"
    )
    args = parser.parse_args(argv)

    if args.output is not None and len(args.inputs) != 1:
        parser.error("-o FILE takes exactly one input; use --out DIR for several")
    if args.out is not None:
        if os.path.exists(args.out) and not os.path.isdir(args.out):
            parser.error(f"--out {args.out}: exists and is not a directory")
        os.makedirs(args.out, exist_ok=True)
        targets = [
            os.path.join(args.out, os.path.splitext(os.path.basename(src))[0] + ".json") for src in args.inputs
        ]
        if len(set(targets)) != len(targets):
            parser.error("two inputs have the same file name; they would write the same output")
    else:
        targets = [args.output]

    failed = 0
    for src, dst in zip(args.inputs, targets):
        try:
            convert_file(src, dst, args.nan_as_null)
        except ConversionError as e:
            failed += 1
            print(f"scenarionet_pkl_to_json.py: {src}: {e}", file=sys.stderr)
    if failed:
        print(
            f"scenarionet_pkl_to_json.py: {failed} of {len(args.inputs)} inputs failed",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
