#!/usr/bin/env bash
# make_corpus.sh BUILD_DIR [CORPUS_DIR]: fills CORPUS_DIR/<target>/ (default BUILD_DIR/fuzz/corpus)
# with seed inputs for the fuzz targets, at run time:
#   - shrunk copies of the shared WOMD / ScenarioNet scenes ($DPLAN_SHARED_DATA, default
#     <repo>/../shared/data). That data is licensed for non-commercial testing only: it is copied
#     into the build dir, never into the repository;
#   - small .npz / .npy files cut from the repository's golden files (tests/golden);
#   - stores, payloads, .npz / .npy and the nuPlan fixture from dplan_fuzz_seeds (tests/support);
#   - the committed SQL seeds (tests/fuzz/seeds/<target>/) and regression inputs
#     (tests/fuzz/regressions/<target>/).
# Without the shared data the JSON targets are seeded from the regressions only.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
build="$(cd "${1:?usage: make_corpus.sh BUILD_DIR [CORPUS_DIR]}" && pwd)"
corpus="${2:-$build/fuzz/corpus}"
data="${DPLAN_SHARED_DATA:-$repo/../shared/data}"
targets=(womd_json scenarionet_json nuplan_db nuplan_map nuplan_sql npz npy codec store store_sql config)

for t in "${targets[@]}"; do mkdir -p "$corpus/$t"; done

shrunk_womd=()
if [[ -d "$data/womd" ]]; then
  for f in "$data"/womd/*.json; do
    out="$corpus/womd_json/$(basename "$f")"
    python3 "$here/shrink_scene.py" womd "$f" "$out"
    shrunk_womd+=("$out")
  done
fi
if [[ -d "$data/scenarionet" ]]; then
  for f in "$data"/scenarionet/*.json; do
    python3 "$here/shrink_scene.py" scenarionet "$f" "$corpus/scenarionet_json/$(basename "$f")"
  done
fi

# The smallest members of the golden .npz files, alone (.npy) and together (.npz, both methods).
python3 - "$repo/tests/golden" "$corpus" <<'PY'
import pathlib, sys, zipfile
golden, corpus = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
members = []
for npz in sorted(golden.glob("*.npz")):
    with zipfile.ZipFile(npz) as z:
        for info in sorted(z.infolist(), key=lambda i: i.file_size)[:6]:
            members.append((npz.stem + "_" + info.filename, z.read(info)))
for name, data in members:
    (corpus / "npy" / name).write_bytes(data)
for method, tag in ((zipfile.ZIP_STORED, "stored"), (zipfile.ZIP_DEFLATED, "deflated")):
    with zipfile.ZipFile(corpus / "npz" / f"golden_{tag}.npz", "w", method) as z:
        for name, data in members[:8]:
            z.writestr(name, data)
PY

# The shipped training config (the hand-written official args.json is in seeds/config).
cp -f "$repo/models/train_world.json" "$corpus/config/"

# Two small WOMD scenes are enough scenarios for the store and payload seeds.
"$build/fuzz/dplan_fuzz_seeds" "$corpus" "${shrunk_womd[@]:0:2}"
# The checkpoint target exists when the build has the model module (libtorch).
if [[ -x "$build/fuzz/dplan_fuzz_checkpoint_seeds" ]]; then
  targets+=(checkpoint)
  "$build/fuzz/dplan_fuzz_checkpoint_seeds" "$corpus/checkpoint"
fi

for t in "${targets[@]}"; do
  for src in "$here/seeds/$t" "$here/regressions/$t"; do
    if [[ -d "$src" ]]; then cp -f "$src"/* "$corpus/$t/"; fi
  done
  echo "$t: $(ls "$corpus/$t" | wc -l) seeds, $(du -sh "$corpus/$t" | cut -f1)"
done
