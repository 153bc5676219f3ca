// dplan info STORE [--json]: what a scenario store holds.
#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "dplan/scenario/store.hpp"

namespace dplan::cli {

namespace {

struct InfoOptions {
  std::string store;
  bool json = false;
  bool list = false;
};

int run_info(const InfoOptions& opt) {
  const auto store =
      scenario::ScenarioStore::open(opt.store, scenario::ScenarioStore::Mode::kReadOnly);
  const auto summary = store.summary();
  const auto entries = store.list();
  if (opt.json) {
    nlohmann::json j;
    j["store"] = opt.store;
    j["schema_version"] = scenario::kStoreSchemaVersion;
    j["num_scenarios"] = summary.num_scenarios;
    j["by_source"] = summary.by_source;
    j["by_split"] = summary.by_split;
    j["by_tag"] = summary.by_tag;
    j["total_duration_s"] = summary.total_duration_s;
    nlohmann::json list = nlohmann::json::array();
    for (const auto& e : entries) {
      list.push_back({{"id", e.id},
                      {"source", e.source},
                      {"dataset", e.dataset},
                      {"split", e.split},
                      {"city", e.city},
                      {"tags", e.tags},
                      {"steps", e.num_steps},
                      {"dt", e.dt_s},
                      {"duration_s", e.duration_s},
                      {"num_agents", e.num_agents}});
    }
    j["scenarios"] = std::move(list);
    std::cout << j.dump(2) << '\n';
    return kOk;
  }
  std::error_code ec;
  const auto bytes = std::filesystem::file_size(opt.store, ec);
  std::cout << fmt::format("store:      {} ({:.1f} MB, schema v{})\n", opt.store,
                           ec ? 0.0 : static_cast<double>(bytes) / 1e6,
                           scenario::kStoreSchemaVersion);
  std::cout << fmt::format("scenarios:  {}\n", summary.num_scenarios);
  auto print_counts = [](const char* title, const std::map<std::string, std::size_t>& m) {
    std::cout << fmt::format("{:<12}", title);
    if (m.empty()) std::cout << "-";
    bool first = true;
    for (const auto& [k, v] : m) {
      std::cout << (first ? "" : ", ") << (k.empty() ? "(none)" : k) << " " << v;
      first = false;
    }
    std::cout << '\n';
  };
  print_counts("sources:", summary.by_source);
  print_counts("splits:", summary.by_split);
  print_counts("tags:", summary.by_tag);
  if (summary.num_scenarios > 0) {
    std::cout << fmt::format("durations:  total {:.1f} s, min {:.1f} s, max {:.1f} s\n",
                             summary.total_duration_s, summary.min_duration_s,
                             summary.max_duration_s);
    std::cout << fmt::format(
        "agents:     mean {:.1f}, min {}, max {} per scenario (ego included)\n",
        summary.mean_agents, summary.min_agents, summary.max_agents);
  }
  if (opt.list) {
    std::cout << fmt::format("\n{:<24} {:<12} {:<8} {:>6} {:>6} {:>7}  {}\n", "id", "source",
                             "split", "steps", "dt", "agents", "tags");
    for (const auto& e : entries) {
      std::string tags;
      for (const auto& t : e.tags) tags += (tags.empty() ? "" : ",") + t;
      std::cout << fmt::format("{:<24} {:<12} {:<8} {:>6} {:>6.3f} {:>7}  {}\n", e.id, e.source,
                               e.split.empty() ? "-" : e.split, e.num_steps, e.dt_s, e.num_agents,
                               tags);
    }
  }
  return kOk;
}

}  // namespace

namespace {

void register_info(CLI::App& app, Action& action) {
  auto opt = std::make_shared<InfoOptions>();
  auto* cmd = app.add_subcommand("info",
                                 "Summarise a scenario store: counts by source, split and "
                                 "tag, durations, agents per scenario");
  cmd->add_option("store", opt->store, "Scenario store (.db)")->required();
  cmd->add_flag("--json", opt->json,
                "Print one JSON object (num_scenarios, by_source, by_split, "
                "by_tag, scenarios[...])");
  cmd->add_flag("--list", opt->list, "Also list every scenario (text output)");
  cmd->callback([opt, &action] { action = [opt] { return run_info(*opt); }; });
}

const CommandRegistrar kRegisterInfo(10, register_info);

}  // namespace

}  // namespace dplan::cli
