// What the planner and the metrics see of the other road users at one step, and the two
// observation models of nuPlan's closed loop: log replay (non-reactive) and IDM agents
// (reactive).
//
//   auto obs = make_observation(ObservationMode::kReactive, scenario, start_step);
//   Detections now = obs->detections();            // at the current iteration
//   obs->update(ego_now, next_iteration);          // advance one step
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "dplan/geometry/box.hpp"
#include "dplan/scenario/scenario.hpp"

namespace dplan::sim {

struct EgoDynamicState;

struct TrackedObject {
  std::int64_t track_id = 0;
  scenario::AgentCategory category = scenario::AgentCategory::kVehicle;
  geometry::OrientedBox box;  ///< centre pose, length, width
  geometry::Vec2 velocity;    ///< world frame, m/s (0 for static objects)
  double height = 0.0;

  bool is_agent() const { return !scenario::is_static(category); }
  double speed() const { return velocity.norm(); }
};

/// All objects at one time.
struct Detections {
  std::int64_t time_us = 0;
  std::vector<TrackedObject> objects;
};

struct TrafficLightStatus {
  scenario::ElementId lane_connector_id = scenario::kNoId;
  scenario::TrafficLightState state = scenario::TrafficLightState::kUnknown;
};

/// The log's objects at a scenario step (the non-reactive observation).
Detections log_detections(const scenario::Scenario& scenario, std::size_t step);
/// The log's traffic lights at a scenario step.
std::vector<TrafficLightStatus> log_traffic_lights(const scenario::Scenario& scenario,
                                                   std::size_t step);

enum class ObservationMode { kNonReactive, kReactive };
const char* to_string(ObservationMode m);
ObservationMode parse_observation_mode(const std::string& name);

/// An observation model. `iteration` counts simulation steps from the start step.
class Observation {
 public:
  Observation() = default;
  Observation(const Observation&) = delete;
  Observation& operator=(const Observation&) = delete;
  Observation(Observation&&) = delete;
  Observation& operator=(Observation&&) = delete;
  virtual ~Observation() = default;

  /// Objects at the current iteration.
  virtual const Detections& detections() const = 0;
  /// Advances to the next iteration; `ego` is the ego state at the current one (before its
  /// update), as nuPlan passes it.
  virtual void update(const EgoDynamicState& ego, std::size_t next_step) = 0;
};

struct IdmAgentsConfig {
  double target_velocity_mps = 10.0;
  double min_gap_to_lead_agent_m = 1.0;
  double headway_time_s = 1.5;
  double accel_max_mps2 = 1.0;
  double decel_max_mps2 = 2.0;
  double minimum_path_length_m = 20.0;
  double radius_m = 100.0;
  void validate() const;
};

/// kNonReactive: log replay of every object. kReactive: nuPlan's IDM agents.
std::unique_ptr<Observation> make_observation(ObservationMode mode,
                                              const scenario::Scenario& scenario,
                                              std::size_t start_step,
                                              const IdmAgentsConfig& idm = {});

}  // namespace dplan::sim
