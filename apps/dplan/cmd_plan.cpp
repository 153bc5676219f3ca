// dplan plan: one plan of the Diffusion Planner for a scenario step, as JSON.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "commands.hpp"
#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "dplan/features/feature_builder.hpp"
#include "dplan/features/feature_input.hpp"
#include "dplan/planners/diffusion_planner.hpp"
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

json poses_json(const std::vector<geometry::Pose2>& poses,
                const std::vector<std::int64_t>& times_us, std::int64_t now_us) {
  json a = json::array();
  for (std::size_t i = 0; i < poses.size(); ++i) {
    a.push_back({{"t", std::round(static_cast<double>(times_us[i] - now_us) * 1e-3) * 1e-3},
                 {"x", poses[i].x},
                 {"y", poses[i].y},
                 {"heading", poses[i].heading}});
  }
  return a;
}

int run_plan(const PlanCmdOptions& o) {
  const auto store = scenario::ScenarioStore::open(o.store);
  const scenario::Scenario sc = store.load(o.scenario);
  const int step = o.step >= 0 ? o.step : sc.current_step;
  if (step < 0 || static_cast<std::size_t>(step) >= sc.num_steps()) {
    throw ConfigError(
        "command line", "--step",
        fmt::format("step {} is outside the scenario's {} steps", step, sc.num_steps()));
  }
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

  const features::FeatureSample sample = features::build_features(
      features::from_scenario(sc, static_cast<std::size_t>(step), false, cfg.features),
      cfg.features);
  const std::int64_t now_us = sc.timestamps_us[static_cast<std::size_t>(step)];
  const planners::DiffusionPlan plan = planner.plan_sample(sample, now_us, &sc.map);

  json out = {
      {"scenario", sc.id},
      {"step", step},
      {"time_us", now_us},
      {"checkpoint", planner.config().checkpoint},
      {"status", sim::to_string(plan.status)},
      {"message", plan.message},
      {"ego_pose",
       {{"x", sample.ego_pose.x}, {"y", sample.ego_pose.y}, {"heading", sample.ego_pose.heading}}}};
  if (!o.guide.empty()) {
    json energies = json::object();
    for (const auto& [name, value] : plan.energies) energies[name] = value;
    out["guidance"] = {{"guide", o.guide},
                       {"scale", o.guide_scale},
                       {"mode", o.guide_mode},
                       {"energies", energies}};
  }
  if (plan.status == sim::PlanStatus::kOk) {
    // The logged ego history (2.1 s) for the Savitzky-Golay velocities, as in the closed loop.
    std::vector<sim::EgoDynamicState> history;
    for (int k = std::max(0, step - 21); k <= step; ++k) {
      const auto& s = sc.ego.states[static_cast<std::size_t>(k)];
      if (s.valid)
        history.push_back(
            sim::EgoDynamicState::from_log(s, sc.timestamps_us[static_cast<std::size_t>(k)]));
    }
    const sim::Trajectory traj = planners::trajectory_from_poses(plan.ego, history, sc.dt_s);
    json ego = json::array();
    for (std::size_t i = 1; i < traj.size(); ++i) {
      const auto& s = traj.states()[i];
      ego.push_back({{"t", std::round(static_cast<double>(s.time_us - now_us) * 1e-3) * 1e-3},
                     {"x", s.rear_axle.x},
                     {"y", s.rear_axle.y},
                     {"heading", s.rear_axle.heading},
                     {"v", s.v_lon},
                     {"a", s.a_lon}});
    }
    out["ego"] = ego;
    json nb = json::array();
    for (const auto& p : plan.predictions) {
      nb.push_back(
          {{"track_id", p.track_id}, {"trajectory", poses_json(p.poses, p.times_us, now_us)}});
    }
    out["neighbors"] = nb;
    if (plan.samples.size() > 1) {
      json samples = json::array();
      for (const auto& s : plan.samples) samples.push_back(poses_json(s, plan.times_us, now_us));
      out["samples"] = samples;
    }
  }
  const std::string text = out.dump(1);
  if (o.out.empty() || o.out == "-") {
    std::cout << text << "\n";
  } else {
    write_file_atomic(o.out, text);
    std::cerr << fmt::format("{}: {} plan for {} at step {} ({} neighbours predicted)\n", o.out,
                             sim::to_string(plan.status), sc.id, step, plan.predictions.size());
  }
  return plan.status == sim::PlanStatus::kOk ? kOk : kFailure;
}

void register_plan(CLI::App& app, Action& action) {
  auto opt = std::make_shared<PlanCmdOptions>();
  auto* cmd = app.add_subcommand("plan", "One Diffusion Planner plan for a scenario step (JSON)");
  cmd->add_option("--checkpoint", opt->checkpoint,
                  "Weights (.dpt or official .npz); default: the shipped model");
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
