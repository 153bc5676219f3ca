#include "dplan/planners/plan_json.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "dplan/core/error.hpp"
#include "dplan/features/feature_builder.hpp"
#include "dplan/features/feature_input.hpp"

namespace dplan::planners {

namespace {

using nlohmann::json;

// Seconds from now, rounded to the millisecond (0.1 s steps print as 0.1, not 0.09999...).
double seconds_from(std::int64_t t_us, std::int64_t now_us) {
  return std::round(static_cast<double>(t_us - now_us) * 1e-3) * 1e-3;
}

json poses_json(const std::vector<geometry::Pose2>& poses,
                const std::vector<std::int64_t>& times_us, std::int64_t now_us) {
  json a = json::array();
  for (std::size_t i = 0; i < poses.size(); ++i) {
    a.push_back({{"t", seconds_from(times_us[i], now_us)},
                 {"x", poses[i].x},
                 {"y", poses[i].y},
                 {"heading", poses[i].heading}});
  }
  return a;
}

// The ego plan as the closed loop drives it: world poses with Savitzky-Golay velocities over
// the logged history (2.1 s) and the plan.
json ego_json(const DiffusionPlan& plan, const scenario::Scenario& sc, std::size_t step,
              std::int64_t now_us) {
  std::vector<sim::EgoDynamicState> history;
  for (std::size_t k = step >= 21 ? step - 21 : 0; k <= step; ++k) {
    const auto& s = sc.ego.states[k];
    if (s.valid) history.push_back(sim::EgoDynamicState::from_log(s, sc.timestamps_us[k]));
  }
  const sim::Trajectory traj = trajectory_from_poses(plan.ego, history, sc.dt_s);
  json ego = json::array();
  for (std::size_t i = 1; i < traj.size(); ++i) {
    const auto& s = traj.states()[i];
    ego.push_back({{"t", seconds_from(s.time_us, now_us)},
                   {"x", s.rear_axle.x},
                   {"y", s.rear_axle.y},
                   {"heading", s.rear_axle.heading},
                   {"v", s.v_lon},
                   {"a", s.a_lon}});
  }
  return ego;
}

}  // namespace

json plan_scenario_step(DiffusionPlanner& planner, const scenario::Scenario& sc, std::size_t step) {
  if (step >= sc.num_steps()) {
    throw ConfigError(
        "command line", "--step",
        fmt::format("step {} is outside the scenario's {} steps", step, sc.num_steps()));
  }
  const DiffusionPlannerConfig& cfg = planner.config();
  const features::FeatureSample sample = features::build_features(
      features::from_scenario(sc, step, false, cfg.features), cfg.features);
  const std::int64_t now_us = sc.timestamps_us[step];
  const DiffusionPlan plan = planner.plan_sample(sample, now_us, &sc.map);

  json out = {
      {"scenario", sc.id},
      {"step", step},
      {"time_us", now_us},
      {"checkpoint", cfg.checkpoint},
      {"status", sim::to_string(plan.status)},
      {"message", plan.message},
      {"ego_pose",
       {{"x", sample.ego_pose.x}, {"y", sample.ego_pose.y}, {"heading", sample.ego_pose.heading}}}};
  if (!cfg.guide.empty()) {
    json energies = json::object();
    for (const auto& [name, value] : plan.energies) energies[name] = value;
    out["guidance"] = {{"guide", cfg.guide},
                       {"scale", cfg.guide_scale},
                       {"mode", cfg.guide_mode},
                       {"energies", energies}};
  }
  if (plan.status != sim::PlanStatus::kOk) return out;
  out["ego"] = ego_json(plan, sc, step, now_us);
  json nb = json::array();
  for (const auto& p : plan.predictions)
    nb.push_back(
        {{"track_id", p.track_id}, {"trajectory", poses_json(p.poses, p.times_us, now_us)}});
  out["neighbors"] = nb;
  if (plan.samples.size() > 1) {
    json samples = json::array();
    for (const auto& s : plan.samples) samples.push_back(poses_json(s, plan.times_us, now_us));
    out["samples"] = samples;
  }
  return out;
}

}  // namespace dplan::planners
