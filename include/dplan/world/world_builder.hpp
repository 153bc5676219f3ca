// Builds the embedded world: simulates every (network, run) task of a preset with SUMO (libsumo,
// in-process, one simulation per worker process), cuts closed-loop scenarios and training
// recordings, tags them, and writes them into a scenario store in one transaction.
//
//   auto store = ScenarioStore::open("world.db", ScenarioStore::Mode::kReadWrite);
//   BuildOptions opt;
//   opt.seed = 7; opt.jobs = 2; opt.splits = {"bench14"};
//   BuildReport r = build_world(world_preset("tiny"), opt, store);
//   std::cout << r.scenarios_by_split["bench14"] << " scenarios\n";
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "dplan/scenario/store.hpp"
#include "dplan/world/world_config.hpp"

namespace dplan::world {

struct BuildOptions {
  std::uint64_t seed = 0;
  int jobs = 1;  ///< worker processes; the content does not depend on it
  /// Splits to build ("train", "val", "test", "bench14"); empty: all. A split's content is the
  /// same as in a full build.
  std::vector<std::string> splits;
  std::string sumo_home;           ///< default: /usr/share/sumo (the CLI passes $SUMO_HOME)
  std::filesystem::path temp_dir;  ///< default: the system temporary directory
  bool replace = false;            ///< overwrite scenarios already in the store
  bool quiet = false;              ///< no progress line
  bool keep_temp = false;          ///< keep the per-task work directories (debugging)

  void validate() const;
};

/// What one (network, run) task produced.
struct TaskSummary {
  std::string network;
  std::string split;
  int run = 0;
  std::uint64_t seed = 0;
  std::size_t scenarios = 0;
  std::size_t training_samples = 0;
  std::size_t vehicles = 0;  ///< SUMO vehicles that drove during the recording
  std::size_t persons = 0;
  std::size_t dropped_windows = 0;  ///< candidate windows refused (overlap at start, teleport...)
  double sim_s = 0.0;               ///< CPU seconds in SUMO
  double cut_s = 0.0;               ///< CPU seconds cutting and writing scenarios
  double cpu_s = 0.0;               ///< the worker's total CPU seconds
};

struct BuildReport {
  std::string preset;
  std::uint64_t seed = 0;
  int jobs = 1;
  std::map<std::string, std::size_t> scenarios_by_split;
  /// Planning steps with the full history before and future after them (train / val / test).
  std::map<std::string, std::size_t> training_samples_by_split;
  std::map<std::string, std::size_t> bench_by_type;
  std::map<std::string, std::size_t> test_by_type;
  std::vector<std::string> skipped_networks;  ///< "name: reason"
  std::vector<TaskSummary> tasks;
  double wall_s = 0.0;
  double worker_cpu_s = 0.0;  ///< CPU seconds of all workers
  double merge_s = 0.0;       ///< wall seconds writing the store

  /// Training samples (train split) per minute per CPU core of the workers.
  double train_samples_per_cpu_minute() const;
};

/// Builds the preset into `store` (opened read-write) in one transaction: on any error (a SUMO
/// failure names the network and SUMO's message) nothing is written. Throws dplan::ConfigError
/// for bad options, dplan::DataError when SUMO or a network fails, dplan::StoreError when an id
/// is already in the store and `replace` is off.
BuildReport build_world(const WorldPreset& preset, const BuildOptions& options,
                        scenario::ScenarioStore& store);

/// The SUMO home used: options.sumo_home, else /usr/share/sumo (Debian's).
std::string resolve_sumo_home(const std::string& configured);

}  // namespace dplan::world
