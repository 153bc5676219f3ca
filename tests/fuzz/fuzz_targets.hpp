// The fuzz entry points, shared by the libFuzzer targets (<name>_fuzz.cpp, DPLAN_FUZZ builds) and
// by the regression test (tests/unit/io/fuzz_regressions_test.cpp, every build), so that each
// input the fuzzers ever crashed on is replayed through exactly the same calls.
//
//   for (const FuzzTarget& t : fuzz_targets()) t.run(bytes.data(), bytes.size());
//
// A run either returns or throws dplan::Error (the contract for bad data); any other exception,
// a crash or a sanitizer report is a bug in the reader.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace dplan::fuzz {

struct FuzzTarget {
  const char* name;  ///< also the folder of its regression inputs: tests/fuzz/regressions/<name>/
  void (*run)(const std::uint8_t* data, std::size_t size);
};

/// Every target: womd_json, scenarionet_json, nuplan_db, nuplan_map, npz, npy, codec, store, and
/// nuplan_sql / store_sql (the input is SQL run on a copy of a valid log / store).
const std::vector<FuzzTarget>& fuzz_targets();
const FuzzTarget& fuzz_target(const std::string& name);

/// Runs `target` on one input; dplan::Error is swallowed, anything else escapes.
void run_input(const FuzzTarget& target, const std::uint8_t* data, std::size_t size);

/// A per-process scratch directory, `<tmp>/dplan_fuzz.<pid>.XXXXXX`, removed at exit; making it
/// first removes the ones of processes that are gone (see remove_dead_scratch_dirs).
const std::filesystem::path& scratch_dir();

/// Removes `dir/dplan_fuzz.<pid>.*` directories whose process no longer exists: libFuzzer leaves
/// through _Exit on a crash, timeout or out-of-memory input, so the atexit cleanup never runs.
void remove_dead_scratch_dirs(const std::filesystem::path& dir);

}  // namespace dplan::fuzz
