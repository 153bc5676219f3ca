#include "dplan/planners/log_replay_planner.hpp"

#include <cmath>

#include "dplan/sim/simulator.hpp"

namespace dplan::planners {

void LogReplayPlanner::initialize_impl(const sim::PlannerInitialization& init) {
  log_ = init.log;
  start_step_ = init.start_step;
}

sim::PlannerOutput LogReplayPlanner::compute_impl(const sim::PlannerInput& input) {
  // The logged states from now on, up to 8 s (as long as the log lasts; at least two states, so
  // that the tracker has something to follow at the very end).
  const std::size_t now = start_step_ + input.iteration;
  const auto& sc = *log_;
  const std::int64_t t0 = sc.timestamps_us[now];
  std::vector<sim::EgoDynamicState> states;
  for (std::size_t k = now; k < sc.num_steps(); ++k) {
    if (static_cast<double>(sc.timestamps_us[k] - t0) * 1e-6 > horizon_s_ + 1e-6) break;
    if (!sim::usable_log_state(sc.ego.states[k])) continue;  // gaps and broken (non-finite) states
    states.push_back(sim::EgoDynamicState::from_log(sc.ego.states[k], sc.timestamps_us[k]));
  }
  sim::PlannerOutput out;
  if (states.empty() || states.front().time_us != t0) {
    states.insert(states.begin(), input.ego());
    states.front().time_us = t0;
  }
  if (states.size() < 3) {
    // Extrapolate at the last logged velocity so the trajectory spans at least 0.2 s.
    out.status = sim::PlanStatus::kFallback;
    out.message = "log ends; extrapolating the last logged state";
    while (states.size() < 3) {
      sim::EgoDynamicState s = states.back();
      s.rear_axle = s.rear_axle.advanced(s.v_lon * 0.1);
      s.time_us += 100000;
      states.push_back(s);
    }
  }
  out.trajectory = sim::Trajectory(std::move(states));
  return out;
}

sim::PlannerOutput ConstantVelocityPlanner::compute_impl(const sim::PlannerInput& input) {
  const sim::EgoDynamicState& ego = input.ego();
  std::vector<sim::EgoDynamicState> states;
  const double v = ego.v_lon;
  for (int k = 0; k <= 80; ++k) {
    sim::EgoDynamicState s;
    s.time_us = input.time_us + static_cast<std::int64_t>(k) * 100000;
    s.rear_axle = ego.rear_axle.advanced(v * 0.1 * k);
    s.v_lon = v;
    states.push_back(s);
  }
  sim::PlannerOutput out;
  out.trajectory = sim::Trajectory(std::move(states));
  return out;
}

}  // namespace dplan::planners
