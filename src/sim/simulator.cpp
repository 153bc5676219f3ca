#include "dplan/sim/simulator.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "dplan/core/error.hpp"

namespace dplan::sim {

void SimulationConfig::validate() const {
  tracker.validate();
  motion_model.validate();
  idm.validate();
  if (history_length < 1) throw ConfigError("simulation", "history_length", "must be >= 1");
  if (max_duration_s && !(*max_duration_s > 0.0))
    throw ConfigError("simulation", "max_duration_s", "must be > 0");
  if (vehicle) vehicle->validate();
  if (start_perturbation) {
    const auto& q = *start_perturbation;
    if (!std::isfinite(q.lateral_m) || !std::isfinite(q.heading_rad) || !std::isfinite(q.speed_mps))
      throw ConfigError("simulation", "start_perturbation", "must be finite");
  }
}

bool usable_log_state(const scenario::EgoState& s) {
  return s.valid && std::isfinite(s.x) && std::isfinite(s.y) && std::isfinite(s.heading) &&
         std::isfinite(s.v_lon) && std::isfinite(s.v_lat) && std::isfinite(s.a_lon) &&
         std::isfinite(s.a_lat) && std::isfinite(s.steering_angle) && std::isfinite(s.yaw_rate);
}

SimulationHistory simulate(const scenario::Scenario& sc, Planner& planner,
                           const SimulationConfig& cfg) {
  cfg.validate();
  const std::size_t start = cfg.start_step.value_or(static_cast<std::size_t>(sc.current_step));
  std::size_t last = sc.last_simulation_step();
  if (start >= sc.num_steps())
    throw DataError(sc.id, "start_step", "beyond the end of the scenario");
  if (cfg.max_duration_s) {
    const auto steps = static_cast<std::size_t>(std::llround(*cfg.max_duration_s / sc.dt_s));
    last = std::min(last, start + steps);
  }
  if (last < start + 1) {
    throw DataError(sc.id, "num_steps",
                    fmt::format("too short to simulate from step {} (last step {})", start, last));
  }
  if (!sc.ego.states[start].valid)
    throw DataError(sc.id, "ego.states", "the ego is not valid at the start step");
  if (!usable_log_state(sc.ego.states[start]))
    throw DataError(sc.id, "ego.states",
                    fmt::format("the ego state at the start step {} is not finite", start));
  const std::size_t n = last - start + 1;  // scenario iterations

  SimulationHistory h;
  h.scenario_id = sc.id;
  h.vehicle = cfg.vehicle.value_or(sc.ego.vehicle);
  h.mode = cfg.mode;
  h.start_step = start;
  // The expert: the logged ego at every iteration (holding the last usable state over gaps and
  // over broken, non-finite states).
  h.expert.reserve(n);
  for (std::size_t k = start; k <= last; ++k) {
    const auto& s = sc.ego.states[k];
    if (usable_log_state(s) || h.expert.empty()) {
      h.expert.push_back(EgoDynamicState::from_log(s, sc.timestamps_us[k]));
    } else {
      auto held = h.expert.back();
      held.time_us = sc.timestamps_us[k];
      h.expert.push_back(held);
    }
  }

  // The planner's buffer starts with the logged past.
  std::deque<EgoDynamicState> ego_history;
  std::deque<Detections> obs_history;
  const std::size_t first = start + 1 >= cfg.history_length ? start + 1 - cfg.history_length : 0;
  for (std::size_t k = first; k < start; ++k) {
    if (!usable_log_state(sc.ego.states[k])) continue;
    ego_history.push_back(EgoDynamicState::from_log(sc.ego.states[k], sc.timestamps_us[k]));
    obs_history.push_back(log_detections(sc, k));
  }

  auto observation = make_observation(cfg.mode, sc, start, cfg.idm);
  const TwoStageController controller(h.vehicle, cfg.tracker, cfg.motion_model);

  PlannerInitialization init;
  init.map = &sc.map;
  init.route = sc.route;
  init.mission_goal = sc.mission_goal;
  init.vehicle = h.vehicle;
  init.dt_s = sc.dt_s;
  init.start_step = start;
  if (planner.needs_log()) init.log = &sc;
  planner.initialize(init);

  EgoDynamicState ego = EgoDynamicState::from_log(sc.ego.states[start], sc.timestamps_us[start]);
  if (cfg.start_perturbation) {
    const StartPerturbation& q = *cfg.start_perturbation;
    const double h0 = ego.rear_axle.heading;
    ego.rear_axle.x -= q.lateral_m * std::sin(h0);
    ego.rear_axle.y += q.lateral_m * std::cos(h0);
    ego.rear_axle.heading = h0 + q.heading_rad;
    ego.v_lon = std::max(0.0, ego.v_lon + q.speed_mps);
  }
  std::optional<Trajectory> previous;
  const std::size_t iterations = n - 1;
  h.ego.reserve(iterations);
  h.observations.reserve(iterations);
  for (std::size_t i = 0; i < iterations; ++i) {
    const std::size_t step = start + i;
    ego_history.push_back(ego);
    obs_history.push_back(observation->detections());
    while (ego_history.size() > cfg.history_length) {
      ego_history.pop_front();
      obs_history.pop_front();
    }
    PlannerInput input;
    input.iteration = i;
    input.time_us = sc.timestamps_us[step];
    input.ego_history = &ego_history;
    input.observation_history = &obs_history;
    input.traffic_lights = log_traffic_lights(sc, step);

    const auto t0 = std::chrono::steady_clock::now();
    PlannerOutput out = planner.compute_trajectory(input);
    h.plan_seconds.push_back(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    if (cfg.observer) cfg.observer(StepView{sc, cfg.mode, i, step, init, input, out});
    h.plan_status.push_back(out.status);
    h.plan_messages.push_back(out.message);
    h.ego.push_back(ego);
    h.observations.push_back(obs_history.back());
    h.traffic_lights.push_back(input.traffic_lights);

    // A failed plan falls back on the previous one, or on braking in a straight line.
    const Trajectory* follow = nullptr;
    if (out.status != PlanStatus::kFailed) {
      previous = out.trajectory;
    } else if (!previous) {
      previous = braking_trajectory(ego);
    }
    follow = &*previous;
    if (cfg.record_plans) h.plans.push_back(std::move(out));
    if (i + 1 < iterations) {
      const EgoDynamicState next = controller.step(ego, *follow, sc.timestamps_us[step + 1]);
      observation->update(ego, step + 1);
      ego = next;
    }
  }
  return h;
}

}  // namespace dplan::sim
