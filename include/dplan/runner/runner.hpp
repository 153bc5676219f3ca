// Runs a planner over a set of scenarios in the closed loop, on a pool of threads, scores every
// run with nuPlan's metrics and writes the run directory (DIR/summary.json,
// DIR/scenarios/<id>.json, docs/simulation.md). `dplan simulate`, `dplan demo`, `dplan aggregate`
// and the benchmarks go through it. Results do not depend on the number of jobs.
//
//   runner::Selection sel;  sel.split = "bench14";  sel.shard = {2, 4};   // shard 2 of 4
//   runner::RunSpec spec;   spec.store = "world.db";  spec.planner = "pdm-closed";
//   spec.entries = runner::select(spec.store, sel);  spec.jobs = 2;  spec.out = "runs/pdm";
//   runner::RunResult r = runner::run(spec);          // r.summary is summary.json
//   runner::merge({"runs/pdm-1", "runs/pdm-2"}, "runs/pdm");   // shards into one run
#pragma once

#include <cstddef>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "dplan/metrics/open_loop.hpp"
#include "dplan/metrics/score.hpp"
#include "dplan/planners/registry.hpp"
#include "dplan/scenario/store.hpp"
#include "dplan/sim/simulator.hpp"

namespace dplan::runner {

/// Which scenarios of a store: a filter, then shard `shard.first` of `shard.second` (1-based):
/// the entries at positions k, k + N, k + 2N, ... of the filtered list in the store's order, so
/// the N shards partition the selection deterministically.
struct Selection {
  std::string split;
  std::string tag;
  std::vector<std::string> ids;  ///< empty: all
  std::size_t limit = 0;         ///< 0: no limit (applied before sharding)
  std::pair<std::size_t, std::size_t> shard{1, 1};
};

/// Parses "K/N" (1 <= K <= N). Throws dplan::ConfigError naming `field` otherwise.
std::pair<std::size_t, std::size_t> parse_shard(const std::string& text, const std::string& field);

/// The selected entries. Throws dplan::DataError naming the store when none match.
std::vector<scenario::StoreEntry> select(const std::string& store, const Selection& selection);

/// Makes the planner for one scenario (default: planners::make_planner(spec.planner, options)).
using PlannerFactory = std::function<std::unique_ptr<sim::Planner>(const scenario::StoreEntry&)>;

struct RunSpec {
  std::string store;
  std::vector<scenario::StoreEntry> entries;
  std::string planner;  ///< a registry name; also what summary.json calls the planner
  planners::PlannerOptions planner_options;
  PlannerFactory make_planner;  ///< overrides the registry when set
  /// The closed loop. Its observer (if any) is called from the worker threads, one scenario per
  /// thread at a time: it must be thread-safe across scenarios.
  sim::SimulationConfig sim;
  int jobs = 1;
  std::filesystem::path out;  ///< empty: write nothing
  bool quiet = true;          ///< no progress line
  /// The selection's shard (K, N) when it is one of N: recorded in summary.json with the order of
  /// the entries, for merge().
  std::optional<std::pair<std::size_t, std::size_t>> shard;
  /// Called (under a lock) with each finished scenario's history and score, e.g. to keep it.
  std::function<void(const scenario::Scenario&, const sim::SimulationHistory&,
                     const metrics::ScenarioScore&)>
      on_scenario;
};

struct ScenarioResult {
  std::string id;
  std::vector<std::string> tags;
  bool ok = false;
  std::string error;
  metrics::ScenarioScore score;
  metrics::OpenLoopResult open_loop;
  double simulated_s = 0.0;
  double cpu_s = 0.0;
  double metrics_cpu_s = 0.0;
  double planner_s = 0.0;
  std::size_t fallback_plans = 0;
  std::size_t failed_plans = 0;
};

struct RunResult {  // NOLINT(bugprone-exception-escape): nlohmann::json may throw on copy
  std::vector<ScenarioResult> scenarios;  ///< in the order of spec.entries
  nlohmann::json summary;                 ///< what summary.json holds ("score": the CLS)
};

/// Runs every entry; a scenario that throws is listed under "failed" with its reason. Throws
/// dplan::ConfigError for jobs < 1 or a bad planner name, dplan::DataError for no entries.
RunResult run(const RunSpec& spec);

/// Merges run directories of disjoint shards of one selection into `out` (scenario files copied,
/// summary recomputed from the rows): the summary equals the unsharded run's except in timing.
/// Throws dplan::DataError naming the file for a missing or malformed summary, runs of
/// different planners or modes, or a scenario in two shards.
nlohmann::json merge(const std::vector<std::filesystem::path>& shards,
                     const std::filesystem::path& out);

/// A JSON file of a run directory. Throws dplan::DataError naming the file when it cannot be
/// read or parsed.
nlohmann::json read_json(const std::filesystem::path& path);

/// A run's failure onsets as scenarios/<id>.json holds them (iterations, null: never).
nlohmann::json to_json(const metrics::FailureOnsets& onsets);

/// Prints the one-paragraph result of a run (CLS, failures, where the summary is).
void print_result(const nlohmann::json& summary, const std::filesystem::path& out);

}  // namespace dplan::runner
