// The 10 Hz closed loop of nuPlan: planner -> LQR tracker -> bicycle model, with log-replay or
// IDM-agent observations, recording the history that the metrics score.
//
//   SimulationConfig cfg;  cfg.mode = ObservationMode::kReactive;
//   SimulationHistory h = simulate(scenario, planner, cfg);
//   // h.ego[i], h.observations[i]: iteration i = 0 .. N-2, as nuPlan's history
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "dplan/sim/controller.hpp"
#include "dplan/sim/planner.hpp"

namespace dplan::sim {

struct SimulationConfig {
  ObservationMode mode = ObservationMode::kNonReactive;
  /// Scenario step of iteration 0 (default: the scenario's current_step).
  std::optional<std::size_t> start_step;
  /// Stop after this many simulated seconds (default: at the scenario's last simulation step).
  std::optional<double> max_duration_s;
  /// Replace the scenario's ego vehicle (e.g. the paper's delivery vehicle).
  std::optional<scenario::VehicleParameters> vehicle;
  IdmAgentsConfig idm;
  LqrTrackerConfig tracker;
  BicycleModelConfig motion_model;
  std::size_t history_length = 22;  ///< states in the planner's buffer (2.1 s at 10 Hz)
  bool record_plans = false;        ///< keep every planner output in the history
  void validate() const;
};

struct SimulationHistory {
  std::string scenario_id;
  scenario::VehicleParameters vehicle;
  ObservationMode mode = ObservationMode::kNonReactive;
  std::size_t start_step = 0;
  /// Simulated ego and what was observed, per iteration 0 .. N-2 (nuPlan's history: the state
  /// at the last scenario iteration is never simulated).
  std::vector<EgoDynamicState> ego;
  std::vector<Detections> observations;
  std::vector<std::vector<TrafficLightStatus>> traffic_lights;
  /// The logged ego at iterations 0 .. N-1 (the expert, for progress and open-loop metrics).
  std::vector<EgoDynamicState> expert;
  std::vector<PlanStatus> plan_status;
  std::vector<std::string> plan_messages;
  std::vector<double> plan_seconds;  ///< wall time of each planner call
  std::vector<PlannerOutput> plans;  ///< only with record_plans

  std::size_t num_iterations() const { return ego.size(); }
};

/// A logged ego state the simulation and log replay take: valid, and its pose, velocity,
/// acceleration, steering and yaw rate finite (a state marked valid may still be broken data).
bool usable_log_state(const scenario::EgoState& s);

/// Runs one scenario. Throws dplan::DataError for a scenario the simulation cannot start
/// (too short, no valid or a non-finite ego at the start) and propagates planner exceptions.
SimulationHistory simulate(const scenario::Scenario& scenario, Planner& planner,
                           const SimulationConfig& cfg);

}  // namespace dplan::sim
