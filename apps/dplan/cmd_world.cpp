// dplan world build|presets|check: the embedded SUMO world (docs/world.md).
//   dplan world build --preset NAME [--seed N] [--jobs N] [--splits LIST] --out STORE [--json]
//   dplan world presets
//   dplan world check STORE [--split NAME] [--limit N] [--json]
#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "commands.hpp"
#include "dplan/core/error.hpp"
#include "dplan/core/progress.hpp"
#include "dplan/scenario/store.hpp"
#include "dplan/world/consistency.hpp"
#include "dplan/world/world_builder.hpp"

namespace dplan::cli {

namespace {

namespace fs = std::filesystem;

struct WorldBuildOptions {
  std::string preset = "tiny";
  std::uint64_t seed = 0;
  int jobs = 1;
  std::string splits;
  std::string out;
  std::string temp_dir;
  bool replace = false;
  bool json = false;
  bool quiet = false;
  bool keep_temp = false;
};

struct WorldCheckOptions {
  std::string store;
  std::string split;
  std::size_t limit = 0;
  bool json = false;
};

int run_build(const WorldBuildOptions& opt) {
  world::BuildOptions b;
  b.seed = opt.seed;
  b.jobs = opt.jobs;
  b.splits = split_commas(opt.splits);
  b.temp_dir = opt.temp_dir;
  b.replace = opt.replace;
  b.quiet = opt.quiet || opt.json;
  b.keep_temp = opt.keep_temp;
  b.sumo_home = env_or("SUMO_HOME");
  b.validate();
  const world::WorldPreset preset = world::world_preset(opt.preset);
  std::error_code ec;
  const bool existed = fs::exists(opt.out, ec);
  world::BuildReport r;
  try {
    auto store = scenario::ScenarioStore::open(opt.out, scenario::ScenarioStore::Mode::kReadWrite);
    r = world::build_world(preset, b, store);
  } catch (...) {
    // The store was closed (and its transaction rolled back) when the try block unwound.
    if (!existed) {
      fs::remove(opt.out, ec);
      fs::remove(opt.out + "-journal", ec);
    }
    std::cerr << "dplan world: nothing was written; " << opt.out
              << (existed ? " is unchanged\n" : " was not created\n");
    throw;
  }
  std::size_t samples = 0;
  for (const auto& [s, n] : r.training_samples_by_split) samples += n;
  if (opt.json) {
    nlohmann::json j;
    j["preset"] = r.preset;
    j["seed"] = r.seed;
    j["jobs"] = r.jobs;
    j["splits"] = b.splits;
    j["scenarios"] = r.scenarios_by_split;
    j["training_samples"] = r.training_samples_by_split;
    j["bench14_by_type"] = r.bench_by_type;
    j["test_by_type"] = r.test_by_type;
    j["skipped_networks"] = r.skipped_networks;
    j["wall_s"] = r.wall_s;
    j["worker_cpu_s"] = r.worker_cpu_s;
    j["merge_s"] = r.merge_s;
    j["train_samples_per_cpu_minute"] = r.train_samples_per_cpu_minute();
    std::uintmax_t bytes = fs::file_size(opt.out, ec);
    j["store_bytes"] = ec ? 0 : bytes;
    nlohmann::json tasks = nlohmann::json::array();
    for (const auto& t : r.tasks) {
      tasks.push_back({{"network", t.network},
                       {"split", t.split},
                       {"run", t.run},
                       {"scenarios", t.scenarios},
                       {"training_samples", t.training_samples},
                       {"vehicles", t.vehicles},
                       {"persons", t.persons},
                       {"dropped_windows", t.dropped_windows},
                       {"sim_cpu_s", t.sim_s},
                       {"cut_cpu_s", t.cut_s},
                       {"cpu_s", t.cpu_s}});
    }
    j["tasks"] = std::move(tasks);
    std::cout << j.dump() << '\n';
    return kOk;
  }
  if (!opt.quiet) {
    std::string counts;
    for (const auto& [s, n] : r.scenarios_by_split) counts += fmt::format(" {} {},", s, n);
    if (!counts.empty()) counts.pop_back();
    std::cerr << fmt::format(
        "world {} (seed {}): {} tasks, scenarios:{}; {} planning steps with 2 s history and 8 s "
        "future (train {}); {} wall, {:.0f} train samples per CPU minute\n",
        r.preset, r.seed, r.tasks.size(), counts, samples, r.training_samples_by_split["train"],
        format_duration(r.wall_s), r.train_samples_per_cpu_minute());
  }
  return kOk;
}

int run_presets() {
  for (const auto& name : world::world_preset_names()) {
    std::cout << world::world_preset(name).to_string() << '\n';
  }
  return kOk;
}

int run_check(const WorldCheckOptions& opt) {
  const auto store =
      scenario::ScenarioStore::open(opt.store, scenario::ScenarioStore::Mode::kReadOnly);
  scenario::StoreFilter f;
  if (!opt.split.empty()) f.split = opt.split;
  if (opt.limit > 0) f.limit = opt.limit;
  const auto entries = store.list(f);
  world::ConsistencyReport total;
  ProgressLine progress("world check", entries.size());
  progress.set_quiet(opt.json);
  for (const auto& e : entries) {
    total.merge(world::check_scenario(store.load(e.id)));
    progress.advance();
  }
  progress.finish();
  if (opt.json) {
    nlohmann::json j;
    j["scenarios"] = total.scenarios;
    j["connector_join_fraction"] = total.connector_join_fraction();
    j["ego_in_lane_fraction"] = total.ego_in_lane_fraction();
    j["ego_heading_mismatches"] = total.ego_heading_mismatches;
    j["start_overlaps"] = total.start_overlaps;
    j["signal_entries"] = total.signal_entries;
    j["red_entries"] = total.red_entries;
    j["signal_gaps"] = total.signal_gaps;
    j["problems"] = total.problems;
    std::cout << j.dump(2) << '\n';
  } else {
    std::cout << total.to_string() << '\n';
    for (const auto& p : total.problems) std::cout << "  " << p << '\n';
  }
  const bool ok = total.connector_join_fraction() >= 0.99 && total.ego_in_lane_fraction() >= 0.99 &&
                  total.start_overlaps == 0 && total.ego_heading_mismatches == 0 &&
                  total.red_entry_fraction() <= 0.01 && total.signal_gaps == 0;
  return ok ? kOk : kFailure;
}

void register_world(CLI::App& app, Action& action) {
  auto* cmd = app.add_subcommand(
      "world", "The embedded SUMO world: build a scenario store from SUMO traffic, check one");
  cmd->require_subcommand(1);

  auto b = std::make_shared<WorldBuildOptions>();
  auto* build = cmd->add_subcommand(
      "build", "Simulate a preset's networks with SUMO and write its scenarios (one transaction)");
  build->add_option("--preset", b->preset, "tiny, default or delivery")->default_val("tiny");
  build->add_option("--seed", b->seed, "Traffic seed (networks are fixed)")->default_val(0);
  build->add_option("--jobs,-j", b->jobs, "Worker processes (results do not depend on it)")
      ->default_val(1);
  build->add_option("--splits", b->splits,
                    "Comma-separated splits to build (train,val,test,bench14); default all");
  build->add_option("--out", b->out, "Scenario store to create or extend")->required();
  build->add_option("--temp-dir", b->temp_dir, "Where the workers write (default: system temp)");
  build->add_flag("--replace", b->replace, "Overwrite scenarios already in the store");
  build->add_flag("--json", b->json, "Print one JSON line: counts, timing, per-task details");
  build->add_flag("--keep-temp", b->keep_temp, "Keep the work directory (SUMO logs, networks)");
  build->add_flag("-q,--quiet", b->quiet, "No progress or summary");
  build->callback([b, &action] { action = [b] { return run_build(*b); }; });

  auto* presets = cmd->add_subcommand("presets", "List the presets: networks, runs and sizes");
  presets->callback([&action] { action = [] { return run_presets(); }; });

  auto c = std::make_shared<WorldCheckOptions>();
  auto* check = cmd->add_subcommand(
      "check",
      "Consistency checks: connectors join lanes, ego on lanes, no overlap at the start, "
      "signals consistent with the traffic");
  check->add_option("store", c->store, "Scenario store")->required();
  check->add_option("--split", c->split, "Only this split");
  check->add_option("--limit", c->limit, "At most this many scenarios");
  check->add_flag("--json", c->json, "Print JSON");
  check->callback([c, &action] { action = [c] { return run_check(*c); }; });
}

const CommandRegistrar kRegisterWorld(30, register_world);

}  // namespace

}  // namespace dplan::cli
