// The planner interface of the closed loop (nuPlan's AbstractPlanner): one-time initialisation
// per scenario, then one call per 0.1 s step with the history buffer.
//
//   class MyPlanner final : public sim::Planner {
//     std::string name() const override { return "mine"; }
//     void initialize_impl(const PlannerInitialization& init) override { ... }
//     PlannerOutput compute_impl(const PlannerInput& in) override { ... }
//   };
#pragma once

#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dplan/scenario/scenario.hpp"
#include "dplan/sim/ego_state.hpp"
#include "dplan/sim/observation.hpp"

namespace dplan::sim {

struct PlannerInitialization {
  const scenario::Map* map = nullptr;
  scenario::Route route;
  std::optional<geometry::Pose2> mission_goal;
  scenario::VehicleParameters vehicle;
  double dt_s = 0.1;
  /// The whole logged scenario; only set for planners that replay the log (needs_log()).
  const scenario::Scenario* log = nullptr;
  std::size_t start_step = 0;  ///< scenario step of iteration 0
};

struct PlannerInput {
  std::size_t iteration = 0;
  std::int64_t time_us = 0;
  /// Current state last; up to 22 states 0.1 s apart (2.1 s), fewer where the log is shorter.
  const std::deque<EgoDynamicState>* ego_history = nullptr;
  const std::deque<Detections>* observation_history = nullptr;  ///< aligned with ego_history
  std::vector<TrafficLightStatus> traffic_lights;               ///< now

  const EgoDynamicState& ego() const { return ego_history->back(); }
  const Detections& detections() const { return observation_history->back(); }
};

enum class PlanStatus {
  kOk,        ///< a normal plan
  kFallback,  ///< the planner could not plan normally and returns a safe fallback
  kFailed,    ///< no usable plan (the simulator keeps the previous one or brakes)
};
const char* to_string(PlanStatus s);

/// A predicted neighbour trajectory (world frame).
struct Prediction {
  std::int64_t track_id = 0;
  std::vector<std::int64_t> times_us;
  std::vector<geometry::Pose2> poses;
};

struct PlannerOutput {
  Trajectory trajectory;  ///< world frame, rear axle; starts at the current time, >= 8 s
  std::vector<Prediction> predictions;
  PlanStatus status = PlanStatus::kOk;
  std::string message;  ///< why, when the status is not ok
};

class Planner {
 public:
  Planner() = default;
  Planner(const Planner&) = delete;
  Planner& operator=(const Planner&) = delete;
  Planner(Planner&&) = delete;
  Planner& operator=(Planner&&) = delete;
  virtual ~Planner() = default;

  virtual std::string name() const = 0;
  /// True for the log-replay expert, which reads the logged future.
  virtual bool needs_log() const { return false; }

  /// Checks the initialisation (a map, a vehicle) and forwards it.
  void initialize(const PlannerInitialization& init);
  /// Checks the input and the output (finite, times increasing, starting now).
  PlannerOutput compute_trajectory(const PlannerInput& input);

 private:
  virtual void initialize_impl(const PlannerInitialization& init) = 0;
  virtual PlannerOutput compute_impl(const PlannerInput& input) = 0;
};

}  // namespace dplan::sim
