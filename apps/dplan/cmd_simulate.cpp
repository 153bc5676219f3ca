// dplan simulate: nuPlan-style closed-loop simulation of a planner on scenarios from a store,
// scored with nuPlan's closed-loop metrics. Results do not depend on --jobs.
#include <fmt/format.h>

#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "commands.hpp"
#include "dplan/core/error.hpp"
#include "dplan/planners/registry.hpp"
#include "dplan/runner/runner.hpp"
#include "dplan/scenario/store.hpp"
#include "dplan/sim/simulator.hpp"

namespace dplan::cli {

namespace {

using nlohmann::json;

struct SimulateOptions {
  std::string store;
  std::string split;
  std::string scenarios;  // comma-separated ids
  std::string tag;
  std::size_t limit = 0;
  std::string planner;
  planners::PlannerOptions planner_options;
  std::string mode = "non-reactive";
  int jobs = 1;
  std::string out;
  bool record_plans = false;
  double max_duration_s = 0.0;
  std::string vehicle = "log";
  bool quiet = false;
  std::string shard;               // "K/N"
  std::vector<std::string> merge;  // shard run directories
};

int run_simulate(const SimulateOptions& opt) {
  if (!opt.merge.empty()) {
    if (!opt.store.empty() || !opt.planner.empty())
      throw ConfigError("command line", "--merge", "takes run directories, not --store/--planner");
    const json summary = runner::merge({opt.merge.begin(), opt.merge.end()}, opt.out);
    if (!opt.quiet) runner::print_result(summary, opt.out);
    return summary["num_scenarios"].get<std::size_t>() > 0 ? kOk : kFailure;
  }
  if (opt.store.empty()) throw ConfigError("command line", "--store", "is required");
  if (opt.planner.empty()) throw ConfigError("command line", "--planner", "is required");
  runner::RunSpec spec;
  spec.sim.mode = sim::parse_observation_mode(opt.mode);
  spec.planner = opt.planner;
  spec.planner_options = opt.planner_options;
  runner::Selection sel;
  sel.split = opt.split;
  sel.tag = opt.tag;
  sel.ids = split_commas(opt.scenarios);
  sel.limit = opt.limit;
  if (!opt.shard.empty()) {
    sel.shard = runner::parse_shard(opt.shard, "--shard");
    spec.shard = sel.shard;
  }
  spec.store = opt.store;
  spec.entries = runner::select(opt.store, sel);
  spec.sim.record_plans = opt.record_plans;
  if (opt.max_duration_s > 0.0) spec.sim.max_duration_s = opt.max_duration_s;
  if (opt.vehicle == "pacifica") spec.sim.vehicle = scenario::VehicleParameters::pacifica();
  if (opt.vehicle == "delivery") spec.sim.vehicle = scenario::VehicleParameters::delivery_vehicle();
  spec.jobs = opt.jobs;
  spec.out = opt.out;
  spec.quiet = opt.quiet;
  const runner::RunResult r = runner::run(spec);
  if (!opt.quiet) runner::print_result(r.summary, opt.out);
  return r.summary["failed"].empty() || r.summary["num_scenarios"].get<std::size_t>() > 0
             ? kOk
             : kFailure;
}

}  // namespace

namespace {

void register_simulate(CLI::App& app, Action& action) {
  auto opt = std::make_shared<SimulateOptions>();
  auto* cmd = app.add_subcommand("simulate", "Closed-loop simulation with nuPlan's metrics (CLS)");
  cmd->add_option("--store", opt->store, "Scenario store (required unless --merge)");
  cmd->add_option("--split", opt->split, "Only scenarios of this split");
  cmd->add_option("--tag", opt->tag, "Only scenarios with this tag");
  cmd->add_option("--scenarios", opt->scenarios, "Comma-separated scenario ids");
  cmd->add_option("--limit", opt->limit, "At most this many scenarios");
  cmd->add_option("--planner", opt->planner, "Planner (required unless --merge)")
      ->check(CLI::IsMember(planners::planner_names()));
  cmd->add_option("--checkpoint", opt->planner_options.checkpoint,
                  "Learned planners: the checkpoint (default: $DPLAN_MODEL, else the shipped one)")
      ->envname("DPLAN_MODEL");
  cmd->add_option("--device", opt->planner_options.device, "cpu or cuda")->default_val("cpu");
  cmd->add_option("--threads", opt->planner_options.threads,
                  "Learned planners: intra-op threads per simulation")
      ->default_val(1);
  cmd->add_option("--samples", opt->planner_options.samples,
                  "Learned planners: samples per plan (diffusion: 1, the first is driven; "
                  "diffusion-refine: 8, the best by PDM's scorer is driven)")
      ->check(CLI::NonNegativeNumber)
      ->default_val(0);
  cmd->add_option("--seed", opt->planner_options.seed, "Learned planners: noise seed")
      ->default_val(0);
  cmd->add_option("--temperature", opt->planner_options.temperature,
                  "Diffusion planner: x_T = temperature * noise (official 0.5)")
      ->check(CLI::Range(0.0, 10.0))
      ->default_val(0.5);
  cmd->add_option("--solver-steps", opt->planner_options.solver_steps,
                  "Diffusion planner: DPM-Solver++ steps (official 10)")
      ->check(CLI::Range(1, 100))
      ->default_val(10);
  cmd->add_option("--guide", opt->planner_options.guide,
                  "Diffusion planner: a guidance energy NAME[:WEIGHT][,KEY=VALUE...], repeatable "
                  "(collision, collision-official, speed, comfort, drivable; docs/guidance.md)")
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);  // repeatable
  cmd->add_option("--guide-scale", opt->planner_options.guide_scale,
                  "Diffusion planner: guidance scale (multiplies every weight)")
      ->default_val(1.0);
  cmd->add_option("--guide-mode", opt->planner_options.guide_mode,
                  "Diffusion planner: guidance gradient through the network or straight through x0")
      ->check(CLI::IsMember({"network", "x0"}))
      ->default_val("network");
  cmd->add_flag(
      "--no-speed-limits", [opt](std::int64_t) { opt->planner_options.use_speed_limits = false; },
      "Diffusion planner: mask the lane speed limits from the model");
  cmd->add_option("--mode", opt->mode, "Observation model")
      ->check(CLI::IsMember({"non-reactive", "reactive"}))
      ->default_val("non-reactive");
  cmd->add_option("--jobs,-j", opt->jobs, "Scenarios simulated in parallel")->default_val(1);
  cmd->add_option("--out", opt->out, "Output directory (summary.json, scenarios/<id>.json)")
      ->required();
  cmd->add_option("--shard", opt->shard,
                  "Only shard K of N of the selection (K/N: every Nth scenario from the Kth), "
                  "for spreading a benchmark over machines; merge the runs with --merge");
  cmd->add_option("--merge", opt->merge,
                  "Merge these shard run directories into --out (summary recomputed)")
      ->expected(1, -1);
  cmd->add_flag("--record-plans", opt->record_plans,
                "Keep every plan in scenarios/<id>.json and report open-loop errors");
  cmd->add_option("--max-duration", opt->max_duration_s,
                  "Simulate at most this many seconds per scenario");
  cmd->add_flag("-q,--quiet", opt->quiet, "No progress or summary");
  cmd->callback([opt, &action] { action = [opt] { return run_simulate(*opt); }; });
}

const CommandRegistrar kRegisterSimulate(40, register_simulate);

}  // namespace

}  // namespace dplan::cli
