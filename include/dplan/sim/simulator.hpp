// The 10 Hz closed loop of nuPlan: planner -> LQR tracker -> bicycle model, with log-replay or
// IDM-agent observations, recording the history that the metrics score.
//
//   SimulationConfig cfg;  cfg.mode = ObservationMode::kReactive;
//   SimulationHistory h = simulate(scenario, planner, cfg);
//   // h.ego[i], h.observations[i]: iteration i = 0 .. N-2, as nuPlan's history
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "dplan/sim/controller.hpp"
#include "dplan/sim/planner.hpp"

namespace dplan::sim {

/// What a per-step observer sees: the simulation state at one iteration, the planner's input
/// and initialisation (what it was given) and its output (what it returned), before the
/// controller moves the ego.
struct StepView {
  const scenario::Scenario& scenario;
  ObservationMode mode;
  std::size_t iteration;  ///< 0 .. N-2
  std::size_t step;       ///< scenario step of this iteration
  const PlannerInitialization& init;
  const PlannerInput& input;
  const PlannerOutput& output;
};
using StepObserver = std::function<void(const StepView&)>;

/// A change of the ego's starting state (rollouts from states the log never shows): a shift
/// along the ego's left normal, a heading change and a speed change (clamped at 0).
struct StartPerturbation {
  double lateral_m = 0.0;
  double heading_rad = 0.0;
  double speed_mps = 0.0;
};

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
  /// Called after every planner call (not copied into the history); may throw to abort.
  StepObserver observer;
  std::optional<StartPerturbation> start_perturbation;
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
