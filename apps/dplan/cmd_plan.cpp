// dplan plan: one plan of the Diffusion Planner for a scenario step, as JSON.
#include <fmt/format.h>

#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "commands.hpp"
#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "dplan/planners/diffusion_planner.hpp"
#include "dplan/planners/plan_json.hpp"
#include "dplan/scenario/store.hpp"

namespace dplan::cli {

namespace {

using nlohmann::json;

struct PlanCmdOptions {
  std::string checkpoint;
  std::string store;
  std::string scenario;
  int step = -1;
  std::int64_t samples = 1;
  double temperature = 0.5;
  std::uint64_t seed = 0;
  int threads = 1;
  bool no_route = false;
  bool no_speed_limits = false;
  std::vector<std::string> guide;
  double guide_scale = 1.0;
  std::string guide_mode = "network";
  std::string out;
};

int run_plan(const PlanCmdOptions& o) {
  const auto store = scenario::ScenarioStore::open(o.store);
  const scenario::Scenario sc = store.load(o.scenario);
  const int step = o.step >= 0 ? o.step : sc.current_step;
  planners::DiffusionPlannerConfig cfg;
  cfg.checkpoint = o.checkpoint;
  cfg.samples = o.samples;
  cfg.temperature = o.temperature;
  cfg.seed = o.seed;
  cfg.threads = o.threads;
  cfg.use_route = !o.no_route;
  cfg.use_speed_limits = !o.no_speed_limits;
  cfg.guide = o.guide;
  cfg.guide_scale = o.guide_scale;
  cfg.guide_mode = o.guide_mode;
  planners::DiffusionPlanner planner(cfg);

  const json out = planners::plan_scenario_step(planner, sc, static_cast<std::size_t>(step));
  const std::string text = out.dump(1);
  if (o.out.empty() || o.out == "-") {
    std::cout << text << "\n";
  } else {
    write_file_atomic(o.out, text);
    std::cerr << fmt::format("{}: {} plan for {} at step {} ({} neighbours predicted)\n", o.out,
                             out["status"].get<std::string>(), sc.id, step,
                             out.value("neighbors", json::array()).size());
  }
  return out["status"] == sim::to_string(sim::PlanStatus::kOk) ? kOk : kFailure;
}

void register_plan(CLI::App& app, Action& action) {
  auto opt = std::make_shared<PlanCmdOptions>();
  auto* cmd = app.add_subcommand("plan", "One Diffusion Planner plan for a scenario step (JSON)");
  cmd->add_option("--checkpoint", opt->checkpoint,
                  "Weights (.dpt or official .npz); default: $DPLAN_MODEL, else the shipped model")
      ->envname("DPLAN_MODEL");
  cmd->add_option("--store", opt->store, "Scenario store")->required();
  cmd->add_option("--scenario", opt->scenario, "Scenario id")->required();
  cmd->add_option("--step", opt->step, "Scenario step (default: the scenario's current step)");
  cmd->add_option("--samples", opt->samples, "K samples (plan.json gets `samples` when K > 1)")
      ->check(CLI::Range(1, 256));
  cmd->add_option("--temperature", opt->temperature, "x_T = temperature * noise (0.5)");
  cmd->add_option("--seed", opt->seed, "Noise seed");
  cmd->add_option("--threads", opt->threads, "Intra-op threads")->check(CLI::PositiveNumber);
  cmd->add_flag("--no-route", opt->no_route, "Hide the route lanes from the model");
  cmd->add_flag("--no-speed-limits", opt->no_speed_limits,
                "Mask the lane speed limits from the model");
  cmd->add_option("--guide", opt->guide,
                  "Guidance energy NAME[:WEIGHT][,KEY=VALUE...], repeatable (collision, "
                  "collision-official, speed, comfort, drivable; docs/guidance.md)")
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);  // repeatable
  cmd->add_option("--guide-scale", opt->guide_scale, "Guidance scale (multiplies every weight)");
  cmd->add_option("--guide-mode", opt->guide_mode, "Guidance gradient: network or x0")
      ->check(CLI::IsMember({"network", "x0"}));
  cmd->add_option("--out", opt->out, "plan.json to write (default: standard output)");
  cmd->callback([opt, &action] { action = [opt] { return run_plan(*opt); }; });
}

const CommandRegistrar kRegisterPlan(47, register_plan);

}  // namespace

}  // namespace dplan::cli
